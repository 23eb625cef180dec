"""How long a move takes on the rig: the time model the sequencer minimises.

The model is the firmware's own planner (firmware/src/core/planner.cpp), so a plan's
estimate is what the board's clock will say:

- All axes start and arrive together: they share one progress s from 0 to 1, whose
  speed and acceleration limits are the tightest of the moving axes' own
  (`joints.*.max_speed_deg_s / |d_i|`, `max_accel_deg_s2 / |d_i|`), of the default feed
  rate (100 °/s along the move's vector in joint-degree space, as G1 without F) and of
  the step interrupt's 40 kHz tick (on the major axis, the one with most steps).
- s(t) is a trapezoid (or a triangle) that starts and ends at 100 steps/s of the major
  axis rather than at rest: the firmware starts and ends every block at
  `MIN_STEP_RATE` (firmware/facts.yaml). Ignoring that made plans ~2 % slow.
- Axes with backlash approach every target from the same side, from below (the last
  motion is positive): a move that ends going negative overshoots by `backlash_deg`
  (rounded up to whole microsteps: `joint_steps.overshoot_steps`) and comes back up.
  That costs a longer first leg plus a second, short leg (the return of every
  overshooting axis, again one block).
- After the move the rig waits `timing.settle_s` for vibration to die down.

What it leaves out: the firmware's integer rounding of the ramp (a step or two) and the
step interrupt outlasting its tick above ~20k steps/s on four axes (docs/simulator.md).

Positions are joint degrees in S1..S4 order; every function broadcasts over leading
dimensions, so the sequencer can price thousands of moves at once.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from btfrig import firmware_facts as facts
from btfrig.planning import joint_steps
from btfrig.rig import JOINT_NAMES, Rig


# The firmware's fixed rates (firmware/facts.yaml).
MIN_STEP_RATE = float(facts.MIN_STEP_RATE)             # steps/s where every block starts and ends
STEP_TICK_HZ = float(facts.STEP_TICK_HZ)               # the step interrupt's highest rate
DEFAULT_FEED_DEG_S = facts.DEFAULT_FEED_DEG_MIN / 60   # G1 without F


def trapezoid_time(distance: np.ndarray, v_max: np.ndarray, a_max: np.ndarray, v_start: np.ndarray | float = 0.0) -> np.ndarray:
    """Time (s) to travel |distance| from speed `v_start` up to at most `v_max` and back
    down to `v_start`, accelerating at `a_max` (v_start = 0: from rest to rest)."""
    d = np.abs(np.asarray(distance, float))
    v0 = np.minimum(v_start, v_max)
    full = d * a_max >= v_max * v_max - v0 * v0
    with np.errstate(invalid="ignore", divide="ignore"):
        peak = np.sqrt(v0 * v0 + a_max * d)
        t_triangle = 2.0 * (peak - v0) / a_max
        t_ramp = (v_max - v0) / a_max
        t_full = 2.0 * t_ramp + (d - (v_max * v_max - v0 * v0) / a_max) / v_max
        return np.where(d > 0, np.where(full, t_full, t_triangle), 0.0)


@dataclass(frozen=True)
class MoveModel:
    """Per-axis limits of one rig, as arrays in S1..S4 order."""

    speed: np.ndarray
    accel: np.ndarray
    overshoot: np.ndarray  # degrees a downward move first goes below its target (joint_steps.overshoot_steps)
    settle_s: float
    steps_per_degree: np.ndarray

    @classmethod
    def from_rig(cls, rig: Rig) -> "MoveModel":
        j = [rig.joints[n] for n in JOINT_NAMES]
        return cls(
            speed=np.array([x.max_speed_deg_s for x in j]),
            accel=np.array([x.max_accel_deg_s2 for x in j]),
            overshoot=np.array([joint_steps.overshoot_steps(x) / float(x.steps_per_degree) for x in j]),
            settle_s=rig.timing.settle_s,
            steps_per_degree=np.array([float(x.steps_per_degree) for x in j]),
        )

    def block_time(self, delta: np.ndarray) -> np.ndarray:
        """Time (s) of one firmware block moving every axis by `delta` degrees (..., 4)."""
        d = np.abs(np.asarray(delta, float))
        # In units of the shared progress s: 1 / speed and 1 / acceleration limits.
        inv_v = np.max(d * (1.0 / self.speed), axis=-1)
        inv_a = np.max(d * (1.0 / self.accel), axis=-1)
        major = np.max(d * self.steps_per_degree, axis=-1)
        inv_v = np.maximum(inv_v, np.sqrt(np.sum(d * d, axis=-1)) * (1.0 / DEFAULT_FEED_DEG_S))
        inv_v = np.maximum(inv_v, major * (1.0 / STEP_TICK_HZ))
        with np.errstate(divide="ignore", invalid="ignore"):
            v, a = 1.0 / inv_v, 1.0 / inv_a
            v0 = np.minimum(MIN_STEP_RATE / major, v)
            ramp = v * v - v0 * v0
            t = np.where(a >= ramp, 2.0 * (v - v0) / a + (1.0 - ramp / a) / v,
                         2.0 * (np.sqrt(v0 * v0 + a) - v0) / a)
        return np.where(major > 0, t, 0.0)

    @cached_property
    def _return_times(self) -> np.ndarray:
        """The backlash return block's time for each set of overshooting axes (bit i: S(i+1))."""
        masks = np.array([[(m >> i) & 1 for i in range(len(self.overshoot))] for m in range(1 << len(self.overshoot))], bool)
        return self.block_time(np.where(masks, self.overshoot, 0.0))

    def travel_time(self, delta: np.ndarray) -> np.ndarray:
        """Motion time (s, no settle) of moves by `delta` degrees (..., 4)."""
        delta = np.asarray(delta, float)
        going_down = (delta < 0) & (self.overshoot > 0)
        first_leg = np.where(going_down, delta - self.overshoot, delta)
        which = going_down @ (1 << np.arange(len(self.overshoot)))
        return self.block_time(first_leg) + self._return_times[which]

    def move_time(self, delta: np.ndarray) -> np.ndarray:
        """Time (s) of moves by `delta` degrees (..., 4), settle included.

        A zero move costs nothing: there is nothing to settle.
        """
        delta = np.asarray(delta, float)
        moving = np.any(delta != 0, axis=-1)
        return np.where(moving, self.travel_time(delta) + self.settle_s, 0.0)

    @cached_property
    def _axes(self) -> list[tuple[float, float, float, float]]:
        return list(zip(self.speed.tolist(), self.accel.tolist(), self.overshoot.tolist(),
                        self.steps_per_degree.tolist()))

    def _block_one(self, d: Sequence[float]) -> float:
        v = a = math.inf
        length2 = major = 0.0
        for (speed, accel, _, spd), x in zip(self._axes, d):
            if x == 0.0:
                continue
            x = abs(x)
            v = min(v, speed / x)
            a = min(a, accel / x)
            length2 += x * x
            major = max(major, x * spd)
        if major == 0.0:
            return 0.0
        v = min(v, DEFAULT_FEED_DEG_S / math.sqrt(length2), STEP_TICK_HZ / major)
        v0 = min(MIN_STEP_RATE / major, v)
        if a >= v * v - v0 * v0:
            return 2.0 * (v - v0) / a + (1.0 - (v * v - v0 * v0) / a) / v
        return 2.0 * (math.sqrt(v0 * v0 + a) - v0) / a

    def move_time_one(self, delta: Sequence[float]) -> float:
        """`move_time` of a single move in plain Python floats (fast for one move)."""
        if not any(x != 0.0 for x in delta):
            return 0.0
        first = []
        second = []
        for (_, _, back, _), x in zip(self._axes, delta):
            down = x < 0.0 and back > 0.0
            first.append(x - back if down else x)
            second.append(back if down else 0.0)
        return self._block_one(first) + self._block_one(second) + self.settle_s

    def path_times(self, joint_deg: np.ndarray, start: np.ndarray) -> np.ndarray:
        """Time of each move along a path of absolute poses (N, 4), from `start` (4,)."""
        poses = np.vstack([np.asarray(start, float)[None, :], np.asarray(joint_deg, float)])
        return self.move_time(np.diff(poses, axis=0))
