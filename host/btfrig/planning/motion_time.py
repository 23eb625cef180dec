"""How long a move takes on the rig: the time model the sequencer minimises.

- Each axis follows a trapezoidal velocity profile with its own maximum speed v and
  acceleration a (`joints.*.max_speed_deg_s`, `max_accel_deg_s2`): a distance d takes
  d/v + v/a when it reaches full speed (d ≥ v²/a), else 2·sqrt(d/a).
- All axes start and arrive together, so the slowest axis sets the move's time.
- Axes with backlash approach every target from the same side, from below (the last
  motion is positive): a move that ends going negative overshoots by `backlash_deg`
  (rounded up to whole microsteps: `joint_steps.overshoot_steps`) and comes back up. That costs a longer first leg plus a second, short leg (the
  return of every overshooting axis, again synchronised).
- After the move the rig waits `timing.settle_s` for vibration to die down.

Positions are joint degrees in S1..S4 order; every function broadcasts over leading
dimensions, so the sequencer can price thousands of moves at once.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from btfrig.planning import joint_steps
from btfrig.rig import JOINT_NAMES, Rig


def trapezoid_time(distance: np.ndarray, v_max: np.ndarray, a_max: np.ndarray) -> np.ndarray:
    """Time (s) to travel |distance| from rest to rest under speed and acceleration caps."""
    d = np.abs(distance)
    full = d >= v_max * v_max / a_max
    with np.errstate(invalid="ignore"):
        return np.where(full, d / v_max + v_max / a_max, 2.0 * np.sqrt(d / a_max))


@dataclass(frozen=True)
class MoveModel:
    """Per-axis limits of one rig, as arrays in S1..S4 order."""

    speed: np.ndarray
    accel: np.ndarray
    overshoot: np.ndarray  # degrees a downward move first goes below its target (joint_steps.overshoot_steps)
    settle_s: float

    @classmethod
    def from_rig(cls, rig: Rig) -> "MoveModel":
        j = [rig.joints[n] for n in JOINT_NAMES]
        return cls(
            speed=np.array([x.max_speed_deg_s for x in j]),
            accel=np.array([x.max_accel_deg_s2 for x in j]),
            overshoot=np.array([joint_steps.overshoot_steps(x) / float(x.steps_per_degree) for x in j]),
            settle_s=rig.timing.settle_s,
        )

    def travel_time(self, delta: np.ndarray) -> np.ndarray:
        """Motion time (s, no settle) of moves by `delta` degrees (..., 4)."""
        delta = np.asarray(delta, float)
        going_down = (delta < 0) & (self.overshoot > 0)
        first_leg = np.where(going_down, delta - self.overshoot, delta)
        t1 = np.max(trapezoid_time(first_leg, self.speed, self.accel), axis=-1)
        t_return = trapezoid_time(self.overshoot, self.speed, self.accel)
        t2 = np.max(np.where(going_down, t_return, 0.0), axis=-1)
        return t1 + t2

    def move_time(self, delta: np.ndarray) -> np.ndarray:
        """Time (s) of moves by `delta` degrees (..., 4), settle included.

        A zero move costs nothing: there is nothing to settle.
        """
        delta = np.asarray(delta, float)
        moving = np.any(delta != 0, axis=-1)
        return np.where(moving, self.travel_time(delta) + self.settle_s, 0.0)

    @cached_property
    def _axes(self) -> list[tuple[float, float, float, float, float, float]]:
        out = []
        for v, a, b in zip(self.speed.tolist(), self.accel.tolist(), self.overshoot.tolist()):
            t_back = b / v + v / a if b >= v * v / a else 2.0 * math.sqrt(b / a)
            out.append((v, a, v * v / a, v / a, b, t_back))
        return out

    def move_time_one(self, delta: Sequence[float]) -> float:
        """`move_time` of a single move in plain Python floats (fast for one move)."""
        first = second = 0.0
        moving = False
        for (v, a, full_speed_from, v_over_a, back, t_back), d in zip(self._axes, delta):
            if d == 0.0:
                continue
            moving = True
            if d < 0.0 and back > 0.0:
                d -= back
                second = max(second, t_back)
            d = abs(d)
            first = max(first, d / v + v_over_a if d >= full_speed_from else 2.0 * math.sqrt(d / a))
        return first + second + self.settle_s if moving else 0.0

    def path_times(self, joint_deg: np.ndarray, start: np.ndarray) -> np.ndarray:
        """Time of each move along a path of absolute poses (N, 4), from `start` (4,)."""
        poses = np.vstack([np.asarray(start, float)[None, :], np.asarray(joint_deg, float)])
        return self.move_time(np.diff(poses, axis=0))
