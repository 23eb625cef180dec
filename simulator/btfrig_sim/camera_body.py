"""The camera body's timing in simulated time: exposure window, RAW buffer, card writes.

A DSLR fired by its IR remote exposes from the moment it decodes the frame for
`camera.exposure_s`; the frame then waits in the body's buffer until the card has
written it (`camera.write_s` each, one after another, overlapping later exposures). A
trigger while the shutter is still open is ignored (`camera_busy`); so is one that finds
`camera.buffer_frames` frames in the buffer (`camera_buffer_full`): no frame is taken.

Both simulators run this model and emit the same events (docs/simulator.md): the twin
through `CameraBody`, the simavr harness through its C copy (simulator/simavr/src/camera.c).

- `exposure` {frame, k, of}: sample k of `of` evenly spaced over the window (k = 0 at
  the start, of - 1 at the end), each with the motors' positions then; the last also
  carries `steps_during` (step pulses per axis while the shutter was open) and
  `write_done_t` (when the frame will be on the card);
- `frame_written` {frame}: the card has the frame (a tethered camera's file appears);
- `camera_busy` {frame}, `camera_buffer_full` {buffered, capacity}: a trigger ignored.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable

SAMPLES = 9  # poses sampled across each exposure (the synthetic camera averages them)


class CameraBody:
    """The timeline of one camera; `emit(kind, **members)` logs an event at the
    simulator's current time, `steps_seen()` gives each axis's step pulses so far."""

    def __init__(self, *, exposure_s: float, write_s: float, buffer_frames: int, samples: int = SAMPLES,
                 emit: Callable[..., None], steps_seen: Callable[[], dict[str, int]]) -> None:
        if not (exposure_s >= 0 and write_s >= 0 and buffer_frames >= 1 and samples >= 2):
            raise ValueError("camera body: need exposure_s >= 0, write_s >= 0, buffer_frames >= 1, samples >= 2")
        self.exposure_s, self.write_s = float(exposure_s), float(write_s)
        self.buffer_frames, self.samples = int(buffer_frames), int(samples)
        self._emit, self._steps_seen = emit, steps_seen
        self.frames = 0                          # frames exposed so far
        self._window: tuple[float, float] | None = None  # the open shutter's start and end
        self._next_sample = 0
        self._seen_at_start: dict[str, int] = {}
        self._write_done = 0.0
        self._buffer: deque[tuple[float, int]] = deque()  # (written at, frame), oldest first
        self._card_free = 0.0

    def _sample_time(self, k: int) -> float:
        start, end = self._window  # type: ignore[misc]
        return start + (end - start) * k / (self.samples - 1)

    def next_due(self) -> float:
        """The simulated time of the next event this body will emit (inf: none)."""
        due = math.inf
        if self._window is not None:
            due = self._sample_time(self._next_sample)
        if self._buffer:
            due = min(due, self._buffer[0][0])
        return due

    def poll(self, now: float) -> None:
        """Emits what is due by `now`; the caller has set the clock and positions to it."""
        while self._window is not None and self._sample_time(self._next_sample) <= now:
            k = self._next_sample
            self._next_sample += 1
            if k < self.samples - 1:
                self._emit("exposure", frame=self.frames, k=k, of=self.samples)
                continue
            seen = self._steps_seen()
            during = {axis: seen[axis] - self._seen_at_start[axis] for axis in seen}
            self._emit("exposure", frame=self.frames, k=k, of=self.samples, steps_during=during,
                       write_done_t=round(self._write_done, 7))
            self._window = None
        while self._buffer and self._buffer[0][0] <= now:
            self._emit("frame_written", frame=self._buffer.popleft()[1])

    def trigger(self, now: float) -> None:
        """The camera decoded a remote's frame at `now`."""
        self.poll(now)
        if self._window is not None:
            self._emit("camera_busy", frame=self.frames)
            return
        if len(self._buffer) >= self.buffer_frames:
            self._emit("camera_buffer_full", buffered=len(self._buffer), capacity=self.buffer_frames)
            return
        self.frames += 1
        self._window = (now, now + self.exposure_s)
        self._write_done = max(now + self.exposure_s, self._card_free) + self.write_s
        self._card_free = self._write_done
        self._buffer.append((self._write_done, self.frames))
        self._seen_at_start = self._steps_seen()
        self._next_sample = 0
        self.poll(now)  # sample 0 is now
