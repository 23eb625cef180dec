"""One session through the corrupting relay: the filipA x filipA plan's G-code, driven by
the verified rig client over a link whose host bytes are damaged, then every shutter
event of the simulator checked against the plan (shared by the test and the bench)."""

from __future__ import annotations

import time
from dataclasses import dataclass

from btfrig.errors import BtfrigError
from btfrig.planning.plan_file import Plan
from btfrig.link.plan_gcode import session_gcode
from btfrig.rig import Rig
from btfrig.link.rigclient import RigClient
from btfrig.link.riglink import RigLink
from btfrig_sim.noisy_relay import NoisyRelay


@dataclass
class NoisyRun:
    kind: str
    corrupt: float
    drop: float
    seed: int
    finished: bool
    error: str
    shots: list[dict[str, int]]  # the simulator's shutter events, as joint steps
    lines: int
    resends: int
    removes: int
    reshoots: int
    flipped_bytes: int
    dropped_lines: int
    wall_s: float
    damaged: list[tuple[str, str]]
    link_stats: dict[str, int]
    sim_s: float | None = None  # the simulator's clock at the end, when the caller asks it

    @property
    def resends_per_line(self) -> float:
        return self.resends / self.lines


def run_noisy(sim, rig: Rig, plan: Plan, *, corrupt: float, drop: float, seed: int,
              resend_after_s: float | None = None, max_resends: int = 12, settle_s: float | None = None,
              trace: list[str] | None = None) -> NoisyRun:
    """Runs the plan on `sim` (a TwinRig or SimavrRig) through a NoisyRelay."""
    lines = session_gcode(plan, rig)
    t0 = time.monotonic()
    finished, error = False, ""
    with NoisyRelay(sim.path, corrupt_rate=corrupt, drop_rate=drop, seed=seed) as relay:
        # The twin answers at once (its waits take no wall time); the firmware in a loaded
        # simavr can be slower than real time, so its busy keepalives come further apart.
        quiet_s = resend_after_s or (1.0 if sim.kind == "twin" else 6.0)
        link = RigLink(relay.path, resend_after_s=quiet_s, timeout_s=60.0, max_resends=max_resends,
                       resend_settle_s=settle_s or (0.01 if sim.kind == "twin" else 0.03))
        link.trace = trace
        client = RigClient(link, rig)
        try:
            with link:
                client.run_gcode(lines)
            finished = True
        except BtfrigError as e:
            error = str(e)
        stats = relay.stats
    wall = time.monotonic() - t0
    letters = {joint.gcode_axis: j for j, joint in rig.joints.items()}
    shots = [{letters[a]: v for a, v in ev["steps"].items()} for ev in sim.log.of("shutter")]
    r = client.report
    return NoisyRun(sim.kind, corrupt, drop, seed, finished, error, shots, len(lines), r.resends, r.removes,
                    r.reshoots, stats.flipped_bytes, stats.dropped_lines, wall, stats.damaged, dict(link.stats))


def wrong_shots(run: NoisyRun, plan: Plan) -> list[str]:
    """Every shutter event that is not the next capture of the plan, at its pose."""
    wrong = []
    for k, shot in enumerate(run.shots):
        if k >= len(plan.captures):
            wrong.append(f"shot {k + 1}: beyond the plan's {len(plan.captures)} captures, at {shot}")
        elif shot != plan.captures[k].steps:
            wrong.append(f"shot {k + 1}: at {shot}, capture {plan.captures[k].index} is at {plan.captures[k].steps}")
    return wrong
