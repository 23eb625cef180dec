"""The daemon with 20 event-stream followers: none misses an event, and the session's host
overhead per capture (the engine's wall time less its waits on the board and on frames)
stays under 20 ms, beside the same session with no follower, measured in the same run.

Rerun: .venv/bin/python -m pytest -q tests/bench/bench_daemon.py -s
"""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import pytest

from btfrig.daemon.client import DaemonClient
from tests.bench.report import write_section
from tests.daemon_proc import TOKEN, ServedDaemon
from tests.simrun import quick_rig

pytestmark = pytest.mark.bench


def run_session(url: str, name: str, followers: int, since: int) -> tuple[dict, list[list[dict]], float]:
    """Runs one session; every client follows from event `since` (after the previous
    session's events: the stream stops at the first `session_ended`, whoever's it is)."""
    with DaemonClient(url, token=TOKEN, timeout_s=300) as c:
        plan = c.create_plan("btf-a")
        c.create_session(plan["id"], name=name)
        seen: list[list[dict]] = [[] for _ in range(followers)]

        def follow(k: int) -> None:
            with DaemonClient(url, timeout_s=300) as f:
                for ev in f.events(last_event_id=since, until=("session_ended",), timeout_s=1800):
                    if ev.get("session") == name:
                        seen[k].append(ev)

        threads = [threading.Thread(target=follow, args=(k,), daemon=True) for k in range(followers)]
        for t in threads:
            t.start()
        t0 = time.perf_counter()
        c.start(name)
        mine = [ev for ev in c.events(last_event_id=since, until=("session_ended",), timeout_s=1800)
                if ev.get("session") == name]
        wall = time.perf_counter() - t0
        for t in threads:
            t.join(timeout=300)
        return mine[-1], [mine, *seen], wall


def test_twenty_followers_miss_nothing_and_cost_the_session_little(tmp_path: Path, rig_path: Path) -> None:
    served = ServedDaemon(tmp_path / "data", rig=quick_rig(rig_path, tmp_path))
    try:
        rows = []
        since = 0
        for followers in (0, 20):
            ended, streams, wall = run_session(served.url, f"bench-{followers}", followers, since)
            since = streams[0][-1]["id"]
            assert ended["state"] == "complete"
            assert all(s == streams[0] for s in streams), "a follower missed or reordered an event"
            t = ended["timing"]
            overhead_ms = (t["run_s"] - t["link_s"] - t["frame_wait_s"]) / ended["captures"] * 1000
            cpu_ms = t.get("cpu_s", float("nan")) / ended["captures"] * 1000
            rows.append((followers, len(streams[0]), wall, overhead_ms, cpu_ms))
    finally:
        served.stop()
    base, loaded = rows[0][3], rows[1][3]
    load = os.getloadavg()[0]
    table = "\n".join(f"| {f} | {n} | {w:.1f} s | {o:.2f} ms | {c:.2f} ms |" for f, n, w, o, c in rows)
    write_section("daemon", f"""## Daemon: 20 event-stream followers (bench_daemon.py)

filipA × filipA (121 captures) through `btfrig serve --device sim` (the twin at full
speed, quick rig file), once with no follower and once with 20 clients following
`/api/events` from the session's first event. Host overhead per capture = the run
engine's wall time less its waits on the board's replies and on frames, over the
captures. The daemon's CPU time per capture (every thread of the daemon process: the
engine, the frame checks, the event hub and the 20 streams) is beside it; unlike the
wall figure it does not grow with other jobs on the machine.

| followers | events each follower got | session wall time | host overhead per capture | daemon CPU per capture |
|---|---|---|---|---|
{table}

Every follower received the identical event list (same ids, same order, none missing).
Ratio of overhead with 20 followers to none: {loaded / base if base else float('nan'):.2f}
(target: under 20 ms per capture).

Load average (1 min) at the end of the run: {load:.1f} on 2 cores.

Rerun: `.venv/bin/python -m pytest -q tests/bench/bench_daemon.py -s`
""")
    print(f"daemon bench: overhead {base:.2f} ms (0 followers), {loaded:.2f} ms (20 followers), load {load:.1f}")
    assert loaded < 20.0, f"host overhead per capture with 20 followers: {loaded:.1f} ms"
