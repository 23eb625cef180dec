"""The rig's mechanics around the twin firmware: motors, switches and the faults.

Physical motor positions are kept apart from the firmware's step counts, as on the real
rig: a stalled motor drops steps, so the counts and the joint disagree, and only the
switches tell the truth. The switch thresholds come from btfrig_sim.rigmodel, the same
integers the simavr harness gets, so both simulators close a switch on the same step.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from btfrig_sim.rigmodel import AxisModel

STUCK_NONE, STUCK_OPEN, STUCK_CLOSED = 0, 1, 2


@dataclass
class Motor:
    model: AxisModel
    position: int = 0          # physical microsteps from joint zero
    stall_fraction: float = 0.0
    stall_accumulator: float = 0.0
    steps_seen: int = 0
    steps_dropped: int = 0
    stuck: dict[str, int] = field(default_factory=lambda: {"min": STUCK_NONE, "max": STUCK_NONE})

    def switch_closed(self, side: str) -> bool:
        """The switch as its pin would read it (stuck faults included)."""
        threshold = self.model.min_steps if side == "min" else self.model.max_steps
        if threshold is None:
            return False
        stuck = self.stuck[side]
        if stuck == STUCK_OPEN:
            return False
        if stuck == STUCK_CLOSED:
            return True
        return self.position <= threshold if side == "min" else self.position >= threshold

    def _physical_step(self) -> int:
        """0 if the stall fault swallows this step, else 1 (same arithmetic as the harness)."""
        self.steps_seen += 1
        if self.stall_fraction > 0:
            self.stall_accumulator += self.stall_fraction
            if self.stall_accumulator >= 1.0:
                self.stall_accumulator -= 1.0
                self.steps_dropped += 1
                return 0
        return 1

    def step(self, n: int) -> None:
        """Commands n steps (signed); the motor follows, minus stalled ones."""
        if n == 0:
            return
        sign = 1 if n > 0 else -1
        if self.stall_fraction <= 0:
            self.steps_seen += abs(n)
            self.position += n
            return
        for _ in range(abs(n)):
            self.position += sign * self._physical_step()

    def steps_until_closed(self, direction: int, limit: int) -> int | None:
        """How many commanded steps (at most `limit`) in `direction` are taken before
        the switch on that side reads closed; 0 if it already does; None if it never
        closes within limit. Does not move the motor."""
        side = "max" if direction > 0 else "min"
        if self.switch_closed(side):
            return 0
        threshold = self.model.max_steps if side == "max" else self.model.min_steps
        if threshold is None or self.stuck[side] == STUCK_OPEN:
            return None
        distance = abs(threshold - self.position)
        if self.stall_fraction <= 0:
            return distance if distance <= limit else None
        # With a stall, replay the accumulator without touching the real one.
        acc, moved = self.stall_accumulator, 0
        for m in range(1, limit + 1):
            acc += self.stall_fraction
            if acc >= 1.0:
                acc -= 1.0
            else:
                moved += 1
            if moved >= distance:
                return m
        return None
