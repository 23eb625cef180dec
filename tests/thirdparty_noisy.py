"""Third-party hosts (Printrun's printcore, OctoPrint) through the corrupting relay: a job
of relative moves, so that every move lost, garbled or run twice shows in the final
position, and what the rig said about its receive ring (shared by tests/test_printcore.py,
tests/test_octoprint.py and tests/bench/bench_noisy_link.py).

Such hosts keep Marlin's XOR checksum. A line that two flips of one bit turned into other
text which still parses (`X1.25` into `X1.65`) runs as it arrived, and no XOR host can
see it; `undetectable()` names those, so a wrong final position is either explained by
them or is a fault."""

from __future__ import annotations

import random
import re
import threading
import time
from dataclasses import dataclass, field

from btfrig_sim.noisy_relay import NoisyRelay
from btfrig_sim.rigmodel import AXIS_ORDER
from btfrig_sim.twin import FirmwareTwin
from btfrig_sim.twin.lineproto import LineReader, LineState, LineStatus, frame_line
from btfrig_sim.twin.machine import understood
from btfrig_sim.twin.stepmath import udeg_to_steps

# Where the relative moves stay (degrees), inside every axis's travel.
BOX = {"X": (-30.0, 30.0), "Y": (-30.0, 30.0), "Z": (-30.0, 30.0), "A": (20.0, 60.0)}


@dataclass
class Job:
    lines: list[str]
    final_steps: dict[str, int]  # the counts the job ends at (from where it started)


def relative_job(n_lines: int = 300, *, seed: int = 0) -> Job:
    """`G1 A40` (absolute), then relative moves of all four axes, then `G90` and `M400`:
    n_lines in all. The end is worked out in exact micro-degrees, as the firmware adds."""
    rng = random.Random(seed)
    pos = {"X": 0, "Y": 0, "Z": 0, "A": 40_000_000}
    lines = ["G90", "G1 A40 F6000", "G91"]
    while len(lines) < n_lines - 2:
        words = []
        for letter in AXIS_ORDER:
            lo, hi = BOX[letter]
            delta = rng.randint(-2_000, 2_000) * 1_000  # +-2 degrees in steps of 0.001
            if not lo * 1e6 <= pos[letter] + delta <= hi * 1e6:
                delta = -delta
            pos[letter] += delta
            words.append(f"{letter}{delta / 1e6:.3f}")
        lines.append("G1 " + " ".join(words))
    lines += ["G90", "M400"]
    twin = FirmwareTwin()
    return Job(lines, {letter: udeg_to_steps(pos[letter], twin.ratio(i)) for i, letter in enumerate(AXIS_ORDER)})


def undetectable(damaged: list[tuple[str, str]]) -> list[str]:
    """The delivered lines an XOR host cannot know were damaged: their checksum holds, they
    are numbered, and they parse into a command the firmware runs, other than the one sent."""
    out = []
    for sent, got in damaged:
        if not got or got == sent:
            continue
        reader = LineReader()
        for c in got:
            done = reader.feed(c)
            if done is None:
                continue
            # The firmware expects the number that was sent: a garbled number is a line error.
            n = sent.lstrip(" \t")[1:].split(" ", 1)[0]
            if not re.fullmatch(r"-?[0-9]+", n):
                break
            state = LineState(last_n=int(n) - 1)
            status, cmd = frame_line(*done, state)
            sent_cmd = sent.split(" ", 1)[1].rsplit("*", 1)[0] if " " in sent else ""
            if status is LineStatus.COMMAND and cmd and cmd != sent_cmd and understood(cmd):
                out.append(f"{sent.strip()!r} arrived as {got.strip()!r}")
            break
    return out


@dataclass
class HostRun:
    host: str
    corrupt: float
    seed: int
    finished: bool
    hang: bool
    final_steps: dict[str, int]
    want_steps: dict[str, int]
    overflows: int
    resend_requests: int
    wall_s: float
    undetectable: list[str] = field(default_factory=list)
    note: str = ""

    @property
    def right_position(self) -> bool:
        return self.final_steps == self.want_steps


def _moved(sim, start: dict[str, int]) -> dict[str, int]:
    now = sim.motor_steps()
    return {k: now[k] - start[k] for k in start}


def _settle(sim, relay: NoisyRelay, quiet_s: float) -> None:
    """Waits until the rig has printed nothing for quiet_s (its last oks are out)."""
    last, since = relay.stats.rig_lines, time.monotonic()
    while time.monotonic() - since < quiet_s:
        time.sleep(0.1)
        if relay.stats.rig_lines != last:
            last, since = relay.stats.rig_lines, time.monotonic()


def run_printcore(sim, job: Job, *, corrupt: float, drop: float, seed: int, hang_s: float = 30.0) -> HostRun:
    """The job through printcore (it has no reply timeout: a hang is hang_s of silence from
    the rig with the job unfinished)."""
    from printrun import gcoder
    from printrun.printcore import printcore

    start = sim.motor_steps()
    t0 = time.monotonic()
    with NoisyRelay(sim.path, corrupt_rate=corrupt, drop_rate=drop, seed=seed) as relay:
        done = threading.Event()
        core = printcore()
        core.endcb = done.set
        core.connect(relay.path, 115200)
        try:
            deadline = time.monotonic() + 60
            while not core.online and time.monotonic() < deadline:
                time.sleep(0.05)
            core.startprint(gcoder.LightGCode(job.lines))
            heard, since = relay.stats.rig_lines, time.monotonic()
            hang = False
            while not done.wait(0.2):
                if relay.stats.rig_lines != heard:
                    heard, since = relay.stats.rig_lines, time.monotonic()
                elif time.monotonic() - since > hang_s:
                    hang = True
                    break
            if not hang:
                _settle(sim, relay, 2.0)
        finally:
            core.disconnect()
        stats = relay.stats
    return HostRun("printcore", corrupt, seed, done.is_set() and not hang, hang, _moved(sim, start), job.final_steps,
                   stats.overflows, stats.resend_requests, time.monotonic() - t0, undetectable(stats.damaged))


def run_octoprint(server, sim, job: Job, *, corrupt: float, drop: float, seed: int, budget_s: float = 300.0) -> HostRun:
    """The job through OctoPrint's REST API (tests/octoprint_server.py); a hang is a print
    still not over after budget_s."""
    start = sim.motor_steps()
    t0 = time.monotonic()
    note = ""
    with NoisyRelay(sim.path, corrupt_rate=corrupt, drop_rate=drop, seed=seed) as relay:
        assert server.post("/api/connection", {"command": "connect", "port": relay.path, "baudrate": 115200}) == 204
        deadline = time.monotonic() + 120
        while server.state() != "Operational" and time.monotonic() < deadline:
            time.sleep(0.2)
        assert server.upload(f"noisy-{seed}.gcode", "\n".join(job.lines), print_it=True) == 201
        started = time.monotonic()
        while server.state() not in ("Printing", "Starting") and time.monotonic() - started < 30:
            if server.get("/api/job")["progress"].get("completion") == 100.0:
                break
            time.sleep(0.1)
        hang = True
        while time.monotonic() - started < budget_s:
            state = server.state()
            if state == "Operational":
                hang = False
                break
            if state.startswith(("Offline", "Error", "Closed")):
                hang, note = False, f"OctoPrint went {state!r}"
                break
            time.sleep(0.2)
        completion = server.get("/api/job")["progress"].get("completion")
        finished = not hang and not note and completion == 100.0
        if not hang:
            _settle(sim, relay, 2.0)
        server.post("/api/connection", {"command": "disconnect"})
        stats = relay.stats
    return HostRun("OctoPrint", corrupt, seed, finished, hang, _moved(sim, start), job.final_steps, stats.overflows,
                   stats.resend_requests, time.monotonic() - t0, undetectable(stats.damaged), note)
