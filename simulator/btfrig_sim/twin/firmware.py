"""The firmware twin: docs/firmware-protocol.md spoken byte for byte, on simulated time.

`FirmwareTwin` takes the bytes a host writes (`feed`) and returns what the firmware would
print (`read`). It mirrors firmware/src/core (machine, commands_*, homing, settings): the
same replies and errors, the same integer arithmetic, the same G-code position
(`position_udeg`) and plan (`planned_steps`) kept apart from the live step counts.
Waiting (M400, G4, G28, M240, a full planner) moves the simulated clock forward in
closed form instead of sleeping, so a whole session's motion is computed in a blink
while busy messages, end-stop stops and shutter events land at their simulated times.

The event log uses the simavr harness's schema ({"t", "ev", "steps", ...}).
"""

from __future__ import annotations

import copy
import re
from collections import deque
from dataclasses import dataclass, field, replace
from fractions import Fraction
from typing import Callable

from btfrig_sim.rigmodel import AXIS_ORDER, ML_L3_US, SWITCH_LABELS, RigModel, power_up_steps, rig_model

from .emergency import KILL, QUICK_STOP, EmergencyParser, caught_on_arrival
from .gcode import Command, ParseStatus, parse_gcode
from .lineproto import LineReader, LineState, LineStatus, frame_line
from .machine import STUCK_CLOSED, STUCK_NONE, STUCK_OPEN, Motor
from .motion import Block, plan_block
from .stepmath import (
    MICRO,
    StepRatio,
    format_fixed,
    format_micro,
    ratio_micro,
    steps_to_deg_e4,
    steps_to_udeg,
    udeg_to_steps,
)

FIRMWARE_VERSION = "0.1.0"
PLANNER_BLOCKS = 16
BUSY_INTERVAL_S = 2.0
STEP_TICK_HZ = 40000
MIN_STEP_RATE = 100.0
DEFAULT_FEED_UDEG_MIN = 6000 * MICRO
HOMING_BACKOFF_UDEG = 2 * MICRO
SHUTTER_MAX_ENTRIES = 16
ALLOWED_WHEN_STOPPED = {105, 110, 114, 115, 119, 503, 999}
RX_RING_BYTES = 127       # the firmware's 128-byte receive ring holds one byte less
# A byte's time on the wire as the simavr harness paces it: 11 bits at UBRR 16 with U2X
# (16 MHz / 8 / 17 per bit).
BYTE_TIME_S = 11 * 17 * 8 / 16e6
COMMAND_QUEUE = 4         # commands read ahead (Marlin's BUFSIZE)
_DUPLICATE_NUMBER = re.compile(r"[-0-9]{0,10}")
RESET_CAUSES = {"power-up": "Power-up", "external": "External Reset", "dtr": "External Reset",
                "watchdog": "Watchdog Reset", "brown-out": "Brown-out Reset"}


@dataclass
class AxisSettings:
    full_steps: int
    microsteps: int
    driven: int
    pinion: int
    ratio: StepRatio
    max_speed_udeg_s: int
    max_accel_udeg_s2: int
    soft_min_udeg: int
    soft_max_udeg: int
    home_udeg: int

    def gear_ratio(self) -> StepRatio:
        return StepRatio.from_gear(self.full_steps, self.microsteps, self.driven, self.pinion)


@dataclass
class Settings:
    axes: list[AxisSettings]
    soft_limits: int = 1
    carrier_hz: int = 38400
    frames: int = 2
    gap_ms: int = 63
    count: int = len(ML_L3_US)
    durations_us: list[int] = field(default_factory=lambda: list(ML_L3_US) + [0] * (SHUTTER_MAX_ENTRIES - len(ML_L3_US)))

    def copy(self) -> "Settings":
        return replace(self, axes=[replace(a) for a in self.axes], durations_us=list(self.durations_us))


def _udeg(value: float) -> int:
    return int(round(Fraction(str(value)) * MICRO))


def default_settings(model: RigModel) -> Settings:
    """The firmware's compiled-in defaults, which its generator takes from the rig file."""
    axes = []
    for a in model.axes:
        j = model.rig.joints[a.joint]
        home = 0
        if j.endstop is not None:
            home = _udeg(j.endstop.min_deg if j.endstop.home == "min" else j.endstop.max_deg)
        g = j.gear
        axes.append(AxisSettings(j.full_steps_per_rev, j.microsteps, g.driven_teeth, g.pinion_teeth,
                                 StepRatio.from_gear(j.full_steps_per_rev, j.microsteps, g.driven_teeth, g.pinion_teeth),
                                 _udeg(j.max_speed_deg_s), _udeg(j.max_accel_deg_s2),
                                 _udeg(j.travel_deg.min), _udeg(j.travel_deg.max), home))
    return Settings(axes)


class _Abort(Exception):
    """A wait was cut short (end-stop hit, M112, M410): the command gives up."""


def _c_trunc_div(a: int, b: int) -> int:
    q = abs(a) // abs(b)
    return q if (a >= 0) == (b >= 0) else -q


class FirmwareTwin:
    """The rig firmware's behaviour, driven by bytes in and bytes out."""

    def __init__(self, model: RigModel | None = None, *, start_steps: dict[str, int] | None = None,
                 event_sink: Callable[[dict], None] | None = None) -> None:
        self.model = model or rig_model()
        start = start_steps if start_steps is not None else power_up_steps(self.model)
        self.motors = [Motor(a, position=start.get(a.letter, 0)) for a in self.model.axes]
        self.has_endstop = [a.min_steps is not None for a in self.model.axes]
        self.home_dir = []
        for a in self.model.axes:
            j = self.model.rig.joints[a.joint]
            self.home_dir.append(0 if j.endstop is None else (-1 if j.endstop.home == "min" else 1))
        self.time = 0.0
        self.events: list[dict] = []
        self._event_sink = event_sink
        self._out: list[str] = []
        self.shutters_total = 0       # shutter events the camera saw (survives resets)
        self.light_on = False
        self.eeprom: Settings | None = None  # blank EEPROM: the firmware boots on defaults
        self.corrupt_rate = 0.0
        self.drop_rate = 0.0
        self.rx_bytes = 0
        self.set_uart_seed(1)
        self.blocks: list[Block] = []
        self.counts = [0, 0, 0, 0]
        # Called inside a waiting command with the time it would run to; returns the time
        # it may run to now (TwinPty: the host's bytes arrive meanwhile, and the clock stays
        # near the wall clock, so a 49-day G4 neither floods the host nor delays an M112).
        self.wait_hook: Callable[[float], float] | None = None
        # Bytes on the wire with their arrival times: the main loop takes them as they
        # come while it is idle; during a command that waits they arrive into the ring.
        self._wire: deque[tuple[float, int]] = deque()
        self._wire_t = 0.0
        self._boot("power-up")

    # ------------------------------------------------------------------ plumbing
    def _emit(self, event: str, **extra: object) -> None:
        ev = {"t": round(self.time, 7), "ev": event, **extra,
              "steps": {m.model.letter: m.position for m in self.motors}}
        self.events.append(ev)
        if self._event_sink:
            self._event_sink(ev)

    def _println(self, text: str) -> None:
        self._out.append(text + "\n")

    def read(self) -> bytes:
        """Everything printed since the last read."""
        data = "".join(self._out).encode("latin-1")
        self._out.clear()
        return data

    # ------------------------------------------------------------------ boot and reset
    def _boot(self, cause: str) -> None:
        self.settings = (self.eeprom or default_settings(self.model)).copy()
        self.position_udeg = [0, 0, 0, 0]
        self.planned_steps = [0, 0, 0, 0]
        self.counts = [0, 0, 0, 0]
        self.blocks = []
        self.relative = False
        self.feed_udeg_min = DEFAULT_FEED_UDEG_MIN
        self.stopped = False
        self.homed = 0
        self.shutter_count = 0
        self.light = False
        self.line_state = LineState()
        self.reader = LineReader()
        self.emergency = EmergencyParser()
        # The receive side as the firmware has it: the ring the interrupt fills (only
        # while a command runs: otherwise the main loop keeps up with the wire), the
        # queue of read-ahead commands, and the M410 bookkeeping (machine.cpp).
        self._wire.clear()  # bytes in flight when the board resets are lost
        self._rx = bytearray()
        self._rx_overflow = False
        self._queue: list[str] = []
        self._executing = False
        self.m410_pending = 0
        self.lines_taken = 0
        self.stopped_line = 0
        self.stopped_ahead = False
        self.abort_epoch = 0
        self._pending_hit: tuple[float, int, list[int], Block] | None = None
        self._homing = False
        self._homing_hit = False
        self._busy_last = 0.0
        self._waiting = False
        if self.light_on:
            self.light_on = False
            self._emit("light", on=False)
        self._emit("reset", cause=cause)
        self._println("start")
        self._println("echo:" + RESET_CAUSES.get(cause, "External Reset"))
        self._println(f"echo:btfrig firmware {FIRMWARE_VERSION}; rig defaults {self.model.rig.name}")

    def reset(self, cause: str = "external") -> None:
        """A board reset: motion stops where it is, RAM is lost, the EEPROM stays."""
        self._settle_motion(self.time)
        self.blocks = []
        self._out.clear()
        self._boot(cause)

    # ------------------------------------------------------------------ faults
    def set_uart_seed(self, seed: int) -> None:
        self._prng = (seed * 0x9E3779B97F4A7C15 + 1) & (2**64 - 1)

    def _prng_unit(self) -> float:
        """xorshift64*, the same sequence as the harness's, so a fault run repeats exactly."""
        x = self._prng
        x ^= x >> 12
        x ^= (x << 25) & (2**64 - 1)
        x ^= x >> 27
        self._prng = x
        return (((x * 2685821657736338717) & (2**64 - 1)) >> 11) / 9007199254740992.0

    def set_stall(self, letter: str, fraction: float) -> None:
        self._settle_motion(self.time)
        m = self._motor(letter)
        m.stall_fraction = min(1.0, max(0.0, fraction))
        m.stall_accumulator = 0.0
        self._replan_hit()

    def set_endstop(self, label: str, state: str) -> None:
        """label as in M119 (x_min, a_max); state open | closed | normal."""
        stuck = {"normal": STUCK_NONE, "open": STUCK_OPEN, "closed": STUCK_CLOSED}[state]
        for m in self.motors:
            for side in ("min", "max"):
                if (f"{SWITCH_LABELS[m.model.letter]}_{side}" == label
                        and getattr(m.model, f"{side}_steps") is not None):
                    self._settle_motion(self.time)
                    m.stuck[side] = stuck
                    self._replan_hit()
                    return
        raise KeyError(f"no end-stop switch {label!r} on this rig")

    def _motor(self, letter: str) -> Motor:
        for m in self.motors:
            if m.model.letter == letter:
                return m
        raise KeyError(f"no axis {letter!r}")

    # ------------------------------------------------------------------ bytes in
    def feed(self, data: bytes) -> None:
        t = max(self._wire_t, self.time)
        for b in data:
            self._wire.append((t, b))
            t += BYTE_TIME_S
        self._wire_t = t
        if self._executing:
            return  # from a wait hook: they arrive as the waiting command's clock runs
        while self._wire:
            self._receive(self._wire.popleft()[1])
            self._poll()

    def _receive(self, b: int) -> None:
        """The receive interrupt: wire faults, the emergency parser, the ring."""
        self.rx_bytes += 1
        if self.drop_rate > 0 and self._prng_unit() < self.drop_rate:
            self._emit("uart_fault", kind="drop", byte=b, index=self.rx_bytes - 1)
            return
        if self.corrupt_rate > 0 and self._prng_unit() < self.corrupt_rate:
            flipped = b ^ (1 << int(self._prng_unit() * 7))
            self._emit("uart_fault", kind="corrupt", byte=b, to=flipped, index=self.rx_bytes - 1)
            b = flipped
        caught = self.emergency.feed(chr(b))
        if caught & KILL:
            self._kill()
        if caught & QUICK_STOP:
            self.m410_pending += 1  # acted on once its line has verified
        if len(self._rx) >= RX_RING_BYTES:
            self._rx_overflow = True
            return
        self._rx.append(b)
        if self._executing and self.m410_pending:
            self._verify_quick_stops()

    def _poll(self) -> None:
        """The main loop while no command runs: lines in, one queued command at a time."""
        while True:
            self._handle_events()
            if self.m410_pending:
                self._verify_quick_stops()
            while len(self._queue) < COMMAND_QUEUE and self._rx:
                done = self.reader.feed(chr(self._rx.pop(0)))
                if done is not None:
                    self._take_line(*done)
            if self._rx_overflow:
                self._rx_overflow = False
                self.m410_pending = 0
                self._println("echo:Serial receive overflow, bytes lost")
            if not self._queue:
                return
            self._executing = True
            try:
                self._execute(self._queue.pop(0))
            finally:
                self._executing = False

    def _verify_quick_stops(self) -> None:
        """An M410 acts only once its line verifies: the lines waiting in the ring are
        framed on copies of the reader and line state, as _take_line will frame them."""
        reader = copy.deepcopy(self.reader)
        state = copy.deepcopy(self.line_state)
        index = self.lines_taken
        for b in bytes(self._rx):
            done = reader.feed(chr(b))
            if done is None:
                continue
            status, cmd = frame_line(*done, state)
            if (status is LineStatus.COMMAND and _is_code(cmd, "M410")
                    and not (self.stopped_ahead and index <= self.stopped_line)):
                self._quick_stop()
                self.stopped_line = index
                self.stopped_ahead = True
            index += 1

    def idle_until(self, t: float) -> None:
        """Lets simulated time pass with no command running (motion goes on)."""
        if t > self.time:
            try:
                self._advance(t)
            except _Abort:
                pass

    # ------------------------------------------------------------------ lines
    def _take_line(self, line: str, too_long: bool) -> None:
        self._handle_events()
        caught = caught_on_arrival(line)
        if caught & QUICK_STOP and self.m410_pending:
            self.m410_pending -= 1
        to_stop = self.lines_taken - self.stopped_line
        self.lines_taken += 1
        if self.stopped_ahead and to_stop < 0:
            # Received before an M410 that has acted: dropped unanswered, its number counts.
            frame_line(line, too_long, self.line_state)
            return
        stopped_early = self.stopped_ahead and to_stop == 0
        if stopped_early:
            self.stopped_ahead = False
        status, cmd = frame_line(line, too_long, self.line_state)
        if status is LineStatus.EMPTY:
            return
        if status is LineStatus.TOO_LONG:
            self._println("echo:Refused: Line too long")
            self._println("ok")
            return
        if status is LineStatus.DUPLICATE:
            # Answered in its turn, never run again (the number as the line wrote it).
            number = _DUPLICATE_NUMBER.match(line.lstrip(" \t")[1:]).group()  # type: ignore[union-attr]
            self._enqueue("\x01" + number)
            return
        if status is not LineStatus.COMMAND:
            self._println(f"Error:{status.value}, Last Line: {self.line_state.last_n}")
            self._println(f"Resend: {self.line_state.last_n + 1}")
            self._println("ok")
            return
        if _is_code(cmd, "M112"):
            if not caught & KILL:
                self._kill()  # hidden from the byte parser, e.g. behind a ( ) comment
            self._println("ok")
            return
        if _is_code(cmd, "M410"):
            if not stopped_early:
                self._quick_stop()
            self._println("ok")
            return
        self._enqueue(cmd)

    def _enqueue(self, cmd: str) -> None:
        self._queue.append(cmd[:96])

    def _execute(self, cmd: str) -> None:
        if cmd.startswith("\x01"):
            self._println(f"ok duplicate N{cmd[1:]}")
            return
        if not cmd:  # a numbered empty line
            self._println("ok")
            return
        result, c = parse_gcode(cmd)
        if result.status is ParseStatus.BAD_NUMBER:
            self._println(f'echo:Refused: Bad number for {result.bad_letter}: "{result.bad_text}"')
            self._println("ok")
            return
        if result.status is ParseStatus.BAD_WORD:
            self._println(f'echo:Refused: Bad word: "{result.bad_text}"')
            self._println("ok")
            return
        ok = result.status is ParseStatus.OK
        if ok and self.stopped and not (c.letter == "M" and c.code in ALLOWED_WHEN_STOPPED):
            self._println("Error:Printer stopped due to errors. Fix the error and use M999 to restart.")
            self._println("ok")
            return
        if ok and c.letter == "M" and c.code == 105:
            self._println("ok T:0")
            return
        self._busy_last = self.time
        handler = _HANDLERS.get((c.letter, c.code)) if ok else None
        if handler is None:
            self._println(f'echo:Unknown command: "{cmd}"')
        else:
            try:
                handler(self, c)
            except _Abort:
                pass
        self._println("ok")

    # ------------------------------------------------------------------ events
    def _handle_events(self) -> None:
        """An end-stop hit whose time has come is reported (as the main loop does)."""
        hit = self._pending_hit
        if hit is not None and hit[0] <= self.time:
            self._take_hit()

    def _kill(self) -> None:
        self._stop_motion()
        self._println("Error:Printer halted. kill() called!")
        self._enter_stopped()

    def _quick_stop(self) -> None:
        self._stop_motion()
        self._queue = []
        self.abort_epoch += 1

    def _stop_motion(self) -> None:
        self._settle_motion(self.time)
        self.blocks = []
        self._pending_hit = None
        self._sync_to_steppers()

    def _enter_stopped(self) -> None:
        self.stopped = True
        self.homed = 0
        self.abort_epoch += 1

    def _sync_to_steppers(self) -> None:
        for i in range(4):
            if self.counts[i] != self.planned_steps[i]:
                self.planned_steps[i] = self.counts[i]
                self.position_udeg[i] = steps_to_udeg(self.counts[i], self._ratio(i))

    def _ratio_changed(self, mask: int) -> None:
        for i in range(4):
            if mask & (1 << i):
                self.position_udeg[i] = steps_to_udeg(self.planned_steps[i], self._ratio(i))
                self.homed &= ~(1 << i)

    # ------------------------------------------------------------------ time and motion
    def _advance(self, t: float, *, until_idle: bool = False) -> None:
        """Moves the clock to t: blocks run, a switch may stop everything, busy ticks.
        With until_idle, a homing block cut short by its switch brings t forward to the
        new end of motion (the wait is for the motion, not for the old estimate)."""
        epoch = self.abort_epoch
        while True:
            hit = self._pending_hit
            next_busy = self._busy_last + BUSY_INTERVAL_S if self._waiting else None
            if self._wire and self._executing:
                arrives = self._wire[0][0]
                if arrives <= t and (hit is None or arrives <= hit[0]) and (next_busy is None or arrives <= next_busy):
                    if arrives > self.time:
                        self._settle_motion(arrives)
                        self.time = arrives
                    self._receive(self._wire.popleft()[1])
                    if self.abort_epoch != epoch:
                        raise _Abort  # M112 or a verified M410 arrived meanwhile
                    continue
            if self.wait_hook is not None and self._executing:
                step_to = min([t] + [x for x in (hit[0] if hit else None, next_busy) if x is not None])
                if step_to > self.time:
                    allowed = self.wait_hook(step_to)
                    if self.abort_epoch != epoch:
                        raise _Abort  # M112 or a verified M410 arrived meanwhile
                    if allowed < step_to:
                        self._settle_motion(allowed)
                        self.time = max(self.time, allowed)
                        continue
            if hit is not None and hit[0] <= t and (next_busy is None or hit[0] <= next_busy):
                self.time = max(self.time, hit[0])
                homing_stop = self._take_hit()
                if not homing_stop:
                    raise _Abort
                if until_idle:
                    t = max(self.time, self._motion_end())
                continue
            if next_busy is not None and next_busy <= t:
                self._settle_motion(next_busy)
                self.time = max(self.time, next_busy)
                self._busy_last = next_busy
                self._println("echo:busy: processing")
                continue
            break
        self._settle_motion(t)
        self.time = max(self.time, t)

    def _settle_motion(self, t: float) -> None:
        """Applies every step taken up to t to the counts and the motors."""
        while self.blocks and self.blocks[0].t_end <= t:
            self._apply_counts(self.blocks.pop(0).target)
        if self.blocks and self.blocks[0].t_start < t:
            self._apply_counts(self.blocks[0].counts_at(t))

    def _apply_counts(self, new: list[int]) -> None:
        for i, (old, c) in enumerate(zip(self.counts, new)):
            if c != old:
                self.motors[i].step(c - old)
        self.counts = list(new)

    def _motion_end(self) -> float:
        return self.blocks[-1].t_end if self.blocks else self.time

    def _wait_until(self, t: float, *, until_idle: bool = False) -> None:
        """wait_for(): the clock runs to t with busy keepalives; an abort raises."""
        self._waiting = True
        try:
            self._advance(t, until_idle=until_idle)
        finally:
            self._waiting = False
        self._handle_events()

    def _wait_motion(self) -> None:
        while self.blocks:
            self._wait_until(self._motion_end(), until_idle=True)
        self._wait_until(self.time)

    def _queue_move(self, delta: list[int], feed_deg_s: float, homing: bool = False) -> None:
        if len(self.blocks) >= PLANNER_BLOCKS:
            self._wait_until(self.blocks[0].t_end)
        if not any(delta):
            return
        s = self.settings.axes
        start = list(self.blocks[-1].target if self.blocks else self.counts)
        target = [a + d for a, d in zip(start, delta)]
        t0 = max(self.time, self._motion_end())
        spd = [float(Fraction(a.ratio.num, a.ratio.den)) for a in s]
        block = plan_block(start, target, t0, spd, [a.max_speed_udeg_s / MICRO for a in s],
                           [a.max_accel_udeg_s2 / MICRO for a in s], feed_deg_s,
                           max_step_rate=STEP_TICK_HZ, min_step_rate=MIN_STEP_RATE)
        block.homing = homing
        self.blocks.append(block)
        for i in range(4):
            self.planned_steps[i] += delta[i]
        if self._pending_hit is None:
            self._replan_hit()

    def _replan_hit(self) -> None:
        """Finds the first step event at which a watched switch reads closed.

        The firmware watches, for each moving axis, the switch it is heading for and
        checks it after every step event; a homing block stops there quietly, any other
        block stops everything with an end-stop error."""
        self._settle_motion(self.time)
        self._pending_hit = None
        positions = [m.position for m in self.motors]
        saved = [(m.position, m.stall_accumulator) for m in self.motors]
        try:
            for b in self.blocks:
                k0 = b.steps_at(self.time) if b.t_start < self.time else 0
                base = b.counts_after(k0)
                first: int | None = None
                first_axis = -1
                for i in range(4):
                    n = b.target[i] - b.start[i]
                    if n == 0 or not self.has_endstop[i]:
                        continue
                    m = self.motors[i]
                    m.position = positions[i]
                    remaining = abs(b.target[i] - base[i])
                    steps = m.steps_until_closed(1 if n > 0 else -1, remaining)
                    if steps is None:
                        continue
                    done_before = abs(base[i] - b.start[i])
                    k = b.major_step_reaching(i, done_before + steps) if steps else k0 + 1
                    k = max(k, k0 + 1)
                    if first is None or k < first:
                        first, first_axis = k, i
                if first is not None and first <= b.major:
                    self._pending_hit = (max(self.time, b.time_of_step(first)), first_axis,
                                         b.counts_after(first), b)
                    return
                for i in range(4):
                    positions[i] += b.target[i] - base[i]
        finally:
            for m, (p, acc) in zip(self.motors, saved):
                m.position, m.stall_accumulator = p, acc

    def _take_hit(self) -> bool:
        """Applies the pending hit; True if it was a homing stop (the plan goes on)."""
        t, axis, counts, block = self._pending_hit  # type: ignore[misc]
        self._pending_hit = None
        while self.blocks and self.blocks[0] is not block:
            self._apply_counts(self.blocks.pop(0).target)
        self._apply_counts(counts)
        if block.homing and self._homing:
            # The homing block ends at its switch; blocks after it run their own deltas.
            self._homing_hit = True
            self.blocks.pop(0)
            shift = block.t_end - t
            for b in self.blocks:
                offset = [c - e for c, e in zip(counts, block.target)]
                b.t_start -= shift
                b.start = [s + o for s, o in zip(b.start, offset)]
                b.target = [s + o for s, o in zip(b.target, offset)]
            self._replan_hit()
            return True
        self.blocks = []
        self._sync_to_steppers()
        self._println(f"Error:Endstop hit: {AXIS_ORDER[axis]}")
        self._enter_stopped()
        return False

    # ------------------------------------------------------------------ helpers
    def _ratio(self, i: int) -> StepRatio:
        return self.settings.axes[i].ratio

    def _feed_deg_s(self) -> float:
        return self.feed_udeg_min / MICRO / 60.0

    def _switch_triggered(self, i: int, side: str) -> bool:
        self._settle_motion(self.time)
        return self.has_endstop[i] and self.motors[i].switch_closed(side)

    def _home_move(self, i: int, udeg: int, speed_deg_s: float, homing: bool) -> bool:
        steps = udeg_to_steps(udeg, self._ratio(i)) or 0
        delta = [0, 0, 0, 0]
        delta[i] = steps
        self._homing = homing
        self._homing_hit = False
        try:
            self._queue_move(delta, speed_deg_s, homing)
            self._wait_motion()
        finally:
            hit = self._homing_hit
            self._homing = False
            self._homing_hit = False
            self._sync_to_steppers()
        return hit

    def _home_axis(self, i: int) -> str:
        a = self.settings.axes[i]
        d = self.home_dir[i]
        fast = a.max_speed_udeg_s / MICRO / 2.0
        span = a.soft_max_udeg - a.soft_min_udeg
        if not self._home_move(i, d * (span + _c_trunc_div(span, 2)), fast, True):
            return "not found"
        self._home_move(i, -d * HOMING_BACKOFF_UDEG, fast, False)
        if self._switch_triggered(i, "max" if d > 0 else "min"):
            return "stuck"
        if not self._home_move(i, d * 2 * HOMING_BACKOFF_UDEG, fast / 4.0, True):
            return "not found"
        steps = udeg_to_steps(a.home_udeg, a.ratio) or 0
        self.counts[i] = steps
        self.planned_steps[i] = steps
        self.position_udeg[i] = a.home_udeg
        self.homed |= 1 << i
        return "homed"

    def _set_zero(self, i: int) -> None:
        self.counts[i] = 0
        self.planned_steps[i] = 0
        self.position_udeg[i] = 0
        self.homed |= 1 << i

    def _shutter(self, c: Command) -> None:
        self._wait_motion()
        if c.has_value("P") and c.integer("P") > 0:
            self._wait_until(self.time + c.integer("P") / 1000.0)
        s = self.settings
        table = [d if d else 1 for d in s.durations_us[: s.count]]
        frame_s = sum(table) / 1e6
        start = self.time
        for f in range(s.frames):
            end = start + f * (frame_s + s.gap_ms / 1000.0) + frame_s
            self._wait_until(end)
            self.shutters_total += f == 0
            self._emit("ir_frame" if f else "shutter", count=self.shutters_total, repeat=f > 0,
                       durations_us=table, carrier_hz=s.carrier_hz)
        self.shutter_count += 1
        self._println(f"echo:Shutter:{self.shutter_count}")


def _is_code(cmd: str, code: str) -> bool:
    if not cmd.startswith(code):
        return False
    nxt = cmd[len(code): len(code) + 1]
    return not (nxt.isdigit() or nxt == ".")


# ---------------------------------------------------------------------- motion commands
def _out_of_travel(fw: FirmwareTwin, i: int, target: int) -> None:
    a = fw.settings.axes[i]
    fw._println(f"echo:Refused: Out of travel: {AXIS_ORDER[i]} {format_micro(target)} not in "
                f"[{format_micro(a.soft_min_udeg)}, {format_micro(a.soft_max_udeg)}]")


def _bad_value(fw: FirmwareTwin, letter: str, c: Command) -> None:
    text = c.words[letter].text if letter in c.words else ""
    fw._println(f'echo:Refused: Bad value for {letter}: "{text}"')


def g0_g1(fw: FirmwareTwin, c: Command) -> None:
    if c.has_value("F"):
        if c.micro("F") <= 0:
            return _bad_value(fw, "F", c)
        fw.feed_udeg_min = c.micro("F")
    target = list(fw.position_udeg)
    steps = list(fw.planned_steps)
    for i, letter in enumerate(AXIS_ORDER):
        if not c.has_value(letter):
            continue
        target[i] = target[i] + c.micro(letter) if fw.relative else c.micro(letter)
        a = fw.settings.axes[i]
        if fw.settings.soft_limits and not (a.soft_min_udeg <= target[i] <= a.soft_max_udeg):
            return _out_of_travel(fw, i, target[i])
        s = udeg_to_steps(target[i], a.ratio)
        if s is None:
            return _bad_value(fw, letter, c)
        steps[i] = s
    delta = [s - p for s, p in zip(steps, fw.planned_steps)]
    fw._queue_move(delta, fw._feed_deg_s())
    fw.position_udeg = target


def g4(fw: FirmwareTwin, c: Command) -> None:
    ms = c.integer("P") if c.has_value("P") else _c_trunc_div(c.micro("S"), 1000)
    if ms > 0:
        fw._wait_until(fw.time + ms / 1000.0)


def g28(fw: FirmwareTwin, c: Command) -> None:
    mask = 0
    for i, letter in enumerate(AXIS_ORDER):
        if c.has(letter):
            mask |= 1 << i
    for i, letter in enumerate(AXIS_ORDER):
        if not (mask & (1 << i)) or fw.has_endstop[i] or c.has("P"):
            continue
        fw._println(f"echo:Refused: {letter} has no endstop; use G28 {letter} P to take the present position as zero")
        return
    if not mask:
        for i, letter in enumerate(AXIS_ORDER):
            if fw.has_endstop[i]:
                mask |= 1 << i
            else:
                fw._println(f"echo:{letter} has no endstop, not homed")
    fw._wait_motion()
    for i, letter in enumerate(AXIS_ORDER):
        if not (mask & (1 << i)):
            continue
        if not fw.has_endstop[i]:
            fw._set_zero(i)
            continue
        result = fw._home_axis(i)
        if result == "homed":
            continue
        reason = " endstop still triggered after backing off" if result == "stuck" else " endstop not found"
        fw._println(f"Error:Homing failed: {letter}{reason}")
        fw._enter_stopped()
        return


def g90(fw: FirmwareTwin, c: Command) -> None:
    fw.relative = False


def g91(fw: FirmwareTwin, c: Command) -> None:
    fw.relative = True


def g92(fw: FirmwareTwin, c: Command) -> None:
    fw._wait_motion()
    any_axis = any(c.has_value(letter) for letter in AXIS_ORDER)
    for i, letter in enumerate(AXIS_ORDER):
        if any_axis and not c.has_value(letter):
            continue
        v = c.micro(letter) if any_axis else 0
        s = udeg_to_steps(v, fw._ratio(i))
        if s is None:
            return _bad_value(fw, letter, c)
        fw.position_udeg[i] = v
        fw.planned_steps[i] = fw.counts[i] = s


def _axis_mask(c: Command) -> int:
    mask = 0
    for i, letter in enumerate(AXIS_ORDER):
        if c.has(letter):
            mask |= 1 << i
    return mask or 0x0F


def m17(fw: FirmwareTwin, c: Command) -> None:
    return None


def m18(fw: FirmwareTwin, c: Command) -> None:
    fw._wait_motion()
    fw.homed &= ~_axis_mask(c)


def m114(fw: FirmwareTwin, c: Command) -> None:
    fw._settle_motion(fw.time)
    deg = " ".join(f"{letter}:{format_fixed(steps_to_deg_e4(fw.planned_steps[i], fw._ratio(i)), 4)}"
                   for i, letter in enumerate(AXIS_ORDER))
    cnt = " ".join(f"{letter}:{fw.counts[i]}" for i, letter in enumerate(AXIS_ORDER))
    fw._println(f"{deg} Count {cnt}")


def m119(fw: FirmwareTwin, c: Command) -> None:
    fw._println("Reporting endstop status")
    for i in (0, 1, 3):
        label = SWITCH_LABELS[AXIS_ORDER[i]]
        for side in ("min", "max"):
            state = "TRIGGERED" if fw._switch_triggered(i, side) else "open"
            fw._println(f"{label}_{side}: {state}")


def m400(fw: FirmwareTwin, c: Command) -> None:
    fw._wait_motion()


# ---------------------------------------------------------------------- general and I/O
def m110(fw: FirmwareTwin, c: Command) -> None:
    return None  # the line protocol has already taken the number


def m115(fw: FirmwareTwin, c: Command) -> None:
    fw._println(f"FIRMWARE_NAME:btfrig {FIRMWARE_VERSION} PROTOCOL_VERSION:1.0 MACHINE_TYPE:btfrig "
                "AXIS_COUNT:4 EXTRUDER_COUNT:0")
    for cap in ("EEPROM", "EMERGENCY_PARSER", "IR_SHUTTER", "LIGHT_GEAR", "ENDSTOP_HOMING"):
        fw._println(f"Cap:{cap}:1")


def m999(fw: FirmwareTwin, c: Command) -> None:
    fw.stopped = False
    if not (c.has_value("S") and c.integer("S") == 1):
        fw._println(f"Resend: {fw.line_state.last_n + 1}")


def _m241_check(fw: FirmwareTwin, c: Command, letter: str, lo: int, hi: int) -> bool:
    if not c.has_value(letter):
        return True
    w = c.words[letter]
    if w.micro % MICRO == 0 and lo <= _c_trunc_div(w.micro, MICRO) <= hi:
        return True
    fw._println(f"echo:Refused: M241 {letter} out of range [{lo}, {hi}]: {w.text}")
    return False


def m240(fw: FirmwareTwin, c: Command) -> None:
    fw._shutter(c)


def m241(fw: FirmwareTwin, c: Command) -> None:
    s = fw.settings
    if not any(c.has_value(letter) for letter in "CRGNID"):
        fw._println(f"echo:Shutter:{fw.shutter_count} C{s.carrier_hz} R{s.frames} G{s.gap_ms} T"
                    + ",".join(str(d) for d in s.durations_us[: s.count]))
        return
    if not (_m241_check(fw, c, "C", 1000, 500000) and _m241_check(fw, c, "R", 1, 10)
            and _m241_check(fw, c, "G", 0, 65535) and _m241_check(fw, c, "N", 1, SHUTTER_MAX_ENTRIES)
            and _m241_check(fw, c, "I", 0, SHUTTER_MAX_ENTRIES - 1) and _m241_check(fw, c, "D", 1, 65535)):
        return
    if c.has_value("I") != c.has_value("D"):
        fw._println("echo:Refused: M241: I and D go together")
        return
    if c.has_value("C"):
        s.carrier_hz = c.integer("C")
    if c.has_value("R"):
        s.frames = c.integer("R")
    if c.has_value("G"):
        s.gap_ms = c.integer("G")
    if c.has_value("N"):
        s.count = c.integer("N")
    if c.has_value("I"):
        s.durations_us[c.integer("I")] = c.integer("D")


def m355(fw: FirmwareTwin, c: Command) -> None:
    if c.has_value("S"):
        fw.light = c.integer("S") != 0
        if fw.light != fw.light_on:
            fw.light_on = fw.light
            fw._emit("light", on=fw.light)
    fw._println(f"echo:Light: {'on' if fw.light else 'off'}")


# ---------------------------------------------------------------------- settings
def _in_range(fw: FirmwareTwin, code: int, letter: str, c: Command, lo: int, hi: int, integer: bool) -> bool:
    w = c.words[letter]
    whole = not integer or w.micro % MICRO == 0
    v = _c_trunc_div(w.micro, MICRO) if integer else w.micro
    if whole and lo <= v <= hi:
        return True
    bounds = f"{lo}, {hi}" if integer else f"{format_micro(lo)}, {format_micro(hi)}"
    fw._println(f"echo:Refused: M{code} {letter} out of range [{bounds}]: {w.text}")
    return False


def _any_axis(c: Command) -> bool:
    return any(c.has_value(letter) for letter in AXIS_ORDER)


def _report_axes(fw: FirmwareTwin, code: int, attr: str, skip_z: bool = False) -> None:
    parts = [f"{letter}{format_micro(getattr(fw.settings.axes[i], attr))}"
             for i, letter in enumerate(AXIS_ORDER) if not (skip_z and i == 2)]
    fw._println(f"echo:M{code} " + " ".join(parts))


def _set_axes(fw: FirmwareTwin, c: Command, code: int, attr: str, lo: int, hi: int) -> None:
    for letter in AXIS_ORDER:
        if c.has_value(letter) and not _in_range(fw, code, letter, c, lo, hi, False):
            return
    for i, letter in enumerate(AXIS_ORDER):
        if c.has_value(letter):
            setattr(fw.settings.axes[i], attr, c.micro(letter))


def _report_m92(fw: FirmwareTwin, mask: int = 0x0F) -> None:
    parts = [f"{letter}{format_fixed(ratio_micro(fw.settings.axes[i].ratio), 6)}"
             for i, letter in enumerate(AXIS_ORDER) if mask & (1 << i)]
    fw._println("echo:M92 " + " ".join(parts))


def _report_m350(fw: FirmwareTwin) -> None:
    fw._println("echo:M350 " + " ".join(f"{letter}{fw.settings.axes[i].microsteps}"
                                        for i, letter in enumerate(AXIS_ORDER)))


def _report_m730(fw: FirmwareTwin, i: int) -> None:
    a = fw.settings.axes[i]
    fw._println(f"echo:M730 {AXIS_ORDER[i]} S{a.full_steps} T{a.driven} P{a.pinion}")


def _report_m208(fw: FirmwareTwin) -> None:
    fw._println("echo:M208 S1 " + " ".join(f"{letter}{format_micro(fw.settings.axes[i].soft_min_udeg)}"
                                           for i, letter in enumerate(AXIS_ORDER)))
    _report_axes(fw, 208, "soft_max_udeg")


def _report_m211(fw: FirmwareTwin) -> None:
    s = fw.settings.axes
    fw._println(f"echo:Soft endstops: {'On' if fw.settings.soft_limits else 'Off'} Min: "
                + " ".join(f"{letter}{format_micro(s[i].soft_min_udeg)}" for i, letter in enumerate(AXIS_ORDER))
                + " Max: "
                + " ".join(f"{letter}{format_micro(s[i].soft_max_udeg)}" for i, letter in enumerate(AXIS_ORDER)))


def m92(fw: FirmwareTwin, c: Command) -> None:
    if not _any_axis(c):
        return _report_m92(fw)
    ratios: dict[int, StepRatio] = {}
    for i, letter in enumerate(AXIS_ORDER):
        if c.has_value(letter):
            if not _in_range(fw, 92, letter, c, 1, 4_000_000_000, False):
                return
            r = StepRatio.from_micro(c.micro(letter))
            if r is None:
                return
            ratios[i] = r
    fw._wait_motion()
    mask = 0
    for i, r in ratios.items():
        fw.settings.axes[i].ratio = r
        mask |= 1 << i
    fw._ratio_changed(mask)


def m350(fw: FirmwareTwin, c: Command) -> None:
    if not _any_axis(c):
        return _report_m350(fw)
    for letter in AXIS_ORDER:
        if c.has_value(letter) and not _in_range(fw, 350, letter, c, 1, 256, True):
            return
    fw._wait_motion()
    mask = 0
    for i, letter in enumerate(AXIS_ORDER):
        if c.has_value(letter):
            a = fw.settings.axes[i]
            a.microsteps = c.integer(letter)
            a.ratio = a.gear_ratio()
            mask |= 1 << i
    fw._ratio_changed(mask)


def m730(fw: FirmwareTwin, c: Command) -> None:
    axis = -1
    for i, letter in enumerate(AXIS_ORDER):
        if not c.has(letter):
            continue
        if axis >= 0:
            fw._println("echo:Refused: M730 takes one axis letter")
            return
        axis = i
    setting = c.has_value("S") or c.has_value("T") or c.has_value("P")
    if axis < 0:
        if setting:
            fw._println("echo:Refused: M730 needs an axis letter: M730 A S200 T120 P9")
            return
        for i in range(4):
            _report_m730(fw, i)
        return
    if not setting:
        return _report_m730(fw, axis)
    for letter, hi in (("S", 10000), ("T", 1000), ("P", 1000)):
        if c.has_value(letter) and not _in_range(fw, 730, letter, c, 1, hi, True):
            return
    fw._wait_motion()
    a = fw.settings.axes[axis]
    if c.has_value("S"):
        a.full_steps = c.integer("S")
    if c.has_value("T"):
        a.driven = c.integer("T")
    if c.has_value("P"):
        a.pinion = c.integer("P")
    a.ratio = a.gear_ratio()
    fw._ratio_changed(1 << axis)


def m731(fw: FirmwareTwin, c: Command) -> None:
    if not _any_axis(c):
        _report_axes(fw, 731, "home_udeg", skip_z=True)
    elif c.has("Z"):
        fw._println("echo:Refused: M731: Z has no endstop")
    else:
        _set_axes(fw, c, 731, "home_udeg", -2_000_000_000, 2_000_000_000)


def m201(fw: FirmwareTwin, c: Command) -> None:
    if not _any_axis(c):
        _report_axes(fw, 201, "max_accel_udeg_s2")
    else:
        _set_axes(fw, c, 201, "max_accel_udeg_s2", 1, 2_000_000_000)


def m203(fw: FirmwareTwin, c: Command) -> None:
    if not _any_axis(c):
        _report_axes(fw, 203, "max_speed_udeg_s")
    else:
        _set_axes(fw, c, 203, "max_speed_udeg_s", 1, 2_000_000_000)


def m208(fw: FirmwareTwin, c: Command) -> None:
    if not _any_axis(c):
        return _report_m208(fw)
    minima = c.has_value("S") and c.integer("S") == 1
    before = fw.settings.copy()
    _set_axes(fw, c, 208, "soft_min_udeg" if minima else "soft_max_udeg", -2_000_000_000, 2_000_000_000)
    for i, a in enumerate(fw.settings.axes):
        if a.soft_min_udeg < a.soft_max_udeg:
            continue
        fw.settings = before
        fw._println(f"echo:Refused: M208: {AXIS_ORDER[i]} minimum must be below maximum")
        return


def m211(fw: FirmwareTwin, c: Command) -> None:
    if c.has_value("S"):
        fw.settings.soft_limits = 1 if c.integer("S") else 0
    _report_m211(fw)


def _apply(fw: FirmwareTwin, s: Settings) -> None:
    fw._wait_motion()
    mask = 0
    for i in range(4):
        if fw.settings.axes[i].ratio != s.axes[i].ratio:
            mask |= 1 << i
    fw.settings = s.copy()
    fw._ratio_changed(mask)


def m500(fw: FirmwareTwin, c: Command) -> None:
    fw.eeprom = fw.settings.copy()
    fw._println("echo:Settings stored")


def m501(fw: FirmwareTwin, c: Command) -> None:
    if fw.eeprom is None:
        fw._println("echo:Refused: EEPROM settings invalid (magic, version or CRC); kept the current settings")
        return
    _apply(fw, fw.eeprom)
    fw._println("echo:Settings loaded")


def m502(fw: FirmwareTwin, c: Command) -> None:
    _apply(fw, default_settings(fw.model))
    fw._println("echo:Hardcoded default settings loaded")


def m503(fw: FirmwareTwin, c: Command) -> None:
    s = fw.settings
    _report_m350(fw)
    for i in range(4):
        _report_m730(fw, i)
    overridden = 0
    for i, a in enumerate(s.axes):
        if a.gear_ratio() != a.ratio:
            overridden |= 1 << i
    if overridden:
        _report_m92(fw, overridden)
    _report_axes(fw, 731, "home_udeg", skip_z=True)
    _report_axes(fw, 201, "max_accel_udeg_s2")
    _report_axes(fw, 203, "max_speed_udeg_s")
    _report_m208(fw)
    fw._println(f"echo:M211 S{s.soft_limits}")
    fw._println(f"echo:M241 C{s.carrier_hz} R{s.frames} G{s.gap_ms} N{s.count}")
    for i in range(s.count):
        fw._println(f"echo:M241 I{i} D{s.durations_us[i]}")


_HANDLERS: dict[tuple[str, int], Callable[[FirmwareTwin, Command], None]] = {
    ("G", 0): g0_g1, ("G", 1): g0_g1, ("G", 4): g4, ("G", 28): g28, ("G", 90): g90, ("G", 91): g91,
    ("G", 92): g92, ("M", 17): m17, ("M", 18): m18, ("M", 84): m18, ("M", 92): m92, ("M", 110): m110,
    ("M", 114): m114, ("M", 115): m115, ("M", 119): m119, ("M", 201): m201, ("M", 203): m203,
    ("M", 208): m208, ("M", 211): m211, ("M", 240): m240, ("M", 241): m241, ("M", 350): m350,
    ("M", 355): m355, ("M", 400): m400, ("M", 500): m500, ("M", 501): m501, ("M", 502): m502,
    ("M", 503): m503, ("M", 730): m730, ("M", 731): m731, ("M", 999): m999,
}
