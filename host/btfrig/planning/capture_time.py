"""How long a capture takes after the move: settle, the IR trigger, the exposure and
its margin, and a wait when the camera's buffer is full. The plan's session estimate
and the G-code the host sends (`plan_gcode.shutter_lines`) both come from here.

After the joints stop (`M400`) the host sends `M240 P<settle>`: the firmware waits the
settle, then sends the ML-L3 frame `IR_FRAMES` times, `IR_GAP_MS` apart (its `M241`
table), and answers. The camera decodes the first frame, 36 ms after the settle, and
exposes from then for `camera.exposure_s`; the burst goes on for another 99 ms. The host
then sends `G4 P<hold>`, so that the next move starts no sooner than
`camera.exposure_margin_s` after the exposure ends (docs/firmware-protocol.md).

The camera writes each frame to its card in `camera.write_s`, one after another, while
later moves run; it holds at most `camera.buffer_frames` unwritten frames and ignores a
trigger when it is full. A capture therefore costs move + settle + trigger + exposure +
margin, unless the buffer is full: then the host waits before `M240` until the oldest
frame is written (plus the margin). `capture_timeline` walks a session and says when.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

from btfrig import firmware_facts as facts
from btfrig.rig import Rig

# The firmware's default shutter table (firmware/facts.yaml; `M241` prints it).
ML_L3_US = facts.ML_L3_US
IR_FRAMES = facts.IR_FRAMES
IR_GAP_MS = facts.IR_GAP_MS


@dataclass(frozen=True)
class ShutterTiming:
    """The fixed times of one shot, from the end of the move to the start of the next."""

    settle_ms: int         # M240 P: after the joints stop, before the IR frame
    frame_s: float         # one IR frame: the camera decodes it at its end
    tail_s: float          # the rest of the burst, after the camera's decode
    exposure_s: float
    margin_s: float
    hold_ms: int           # the G4 after M240: the exposure, its margin, less the tail
    write_s: float
    buffer_frames: int

    @classmethod
    def from_rig(cls, rig: Rig, *, settle_ms: int | None = None) -> "ShutterTiming":
        cam = rig.camera
        frame_s = sum(ML_L3_US) / 1e6
        tail_s = (IR_FRAMES - 1) * (IR_GAP_MS / 1000 + frame_s)
        hold_ms = max(0, math.ceil(round((cam.exposure_s + cam.exposure_margin_s - tail_s) * 1000, 6)))
        return cls(settle_ms=round(rig.timing.settle_s * 1000) if settle_ms is None else settle_ms,
                   frame_s=frame_s, tail_s=tail_s, exposure_s=cam.exposure_s, margin_s=cam.exposure_margin_s,
                   hold_ms=hold_ms, write_s=cam.write_s, buffer_frames=cam.buffer_frames)

    @property
    def to_exposure_s(self) -> float:
        """From the end of the move to the start of the exposure."""
        return self.settle_ms / 1000 + self.frame_s

    @property
    def shot_s(self) -> float:
        """From the end of the move to the start of the next one (buffer not full)."""
        return self.to_exposure_s + self.tail_s + self.hold_ms / 1000


@dataclass(frozen=True)
class CaptureTimes:
    """One capture on the session's clock (seconds from the first move's start)."""

    move_start_s: float
    buffer_wait_s: float   # before M240: the buffer was full
    exposure_start_s: float
    done_s: float          # the hold is over: the next move may start
    written_s: float       # the card has the frame


def capture_timeline(travel_s: Sequence[float], timing: ShutterTiming) -> list[CaptureTimes]:
    """The capture times of a session whose moves take `travel_s` (seconds, no settle;
    0 for a capture at the same pose: the settle still runs, `M240 P` waits it)."""
    out = []
    t = 0.0
    unwritten: deque[float] = deque()  # when each frame in the buffer reaches the card
    card_free = 0.0
    for travel in travel_s:
        start = t
        trigger = t + travel + timing.to_exposure_s
        # A frame counts as gone from the buffer once written `margin_s` before the
        # trigger: a shot never depends on a write ending just in time.
        while unwritten and unwritten[0] + timing.margin_s <= trigger:
            unwritten.popleft()
        wait = 0.0
        if len(unwritten) >= timing.buffer_frames:
            # whole milliseconds, as the G4 that waits is written
            wait = math.ceil(round((unwritten[0] + timing.margin_s - trigger) * 1000, 6)) / 1000
            trigger += wait
            while unwritten and unwritten[0] + timing.margin_s <= trigger:
                unwritten.popleft()
        written = max(trigger + timing.exposure_s, card_free) + timing.write_s
        card_free = written
        unwritten.append(written)
        t = trigger + timing.tail_s + timing.hold_ms / 1000
        out.append(CaptureTimes(start, wait, trigger, t, written))
    return out
