"""The firmware twin: docs/firmware-protocol.md spoken byte for byte, on simulated time.

`FirmwareTwin` takes the bytes a host writes (`feed`) and returns what the firmware would
print (`read`). It mirrors firmware/src/core/machine.cpp (lines in, queue, dispatch, the
waits, the planner queue), with the command groups in their own modules as in the
firmware (commands_motion, commands_io, commands_settings, homing): the same replies and
errors, the same integer arithmetic, the same G-code position (`position_udeg`) and plan
(`planned_steps`) kept apart from the live step counts. Waiting (M400, G4, G28, M240, a
full planner) moves the simulated clock forward in closed form instead of sleeping, so a
whole session's motion is computed in a blink while busy messages, end-stop stops and
shutter events land at their simulated times.

The commands use the public surface below (println, emit, wait_until, wait_motion,
queue_move, settle_motion, sync_to_steppers, ratio_changed, enter_stopped, ratio,
feed_deg_s, switch_triggered, set_homing, homing_hit) and the state the firmware keeps
in machine_detail::State (settings, position_udeg, planned_steps, counts, relative,
feed_udeg_min, stopped, homed, shutter_count, light). The event log uses the simavr
harness's schema ({"t", "ev", "steps", ...}).
"""

from __future__ import annotations

import copy
import re
from collections import deque
from fractions import Fraction
from typing import Callable

from btfrig_sim.camera_body import CameraBody
from btfrig_sim.rigmodel import AXIS_ORDER, SWITCH_LABELS, RigModel, power_up_steps, rig_model

from . import commands_io, commands_motion, commands_settings
from .config import (
    ALLOWED_WHEN_STOPPED,
    BUSY_INTERVAL_S,
    LINE_END_TIMEOUT_S,
    CAPABILITIES,
    DEFAULT_FEED_UDEG_MIN,
    FIRMWARE_VERSION,
    MIN_STEP_RATE,
    PLANNER_BLOCKS,
    STEP_TICK_HZ,
)
from .emergency import KILL, QUICK_STOP, EmergencyParser, caught_on_arrival
from .gcode import Command, ParseStatus, parse_gcode
from .lineproto import LineReader, LineState, LineStatus, crc32, frame_line, printable, take_back
from .mechanics import STUCK_CLOSED, STUCK_NONE, STUCK_OPEN, Motor
from .motion import Block, plan_block
from .settings import Settings, default_settings
from .stepmath import MICRO, StepRatio, steps_to_udeg

RX_RING_BYTES = 127       # the firmware's 128-byte receive ring holds one byte less
COMMAND_QUEUE = 4         # commands read ahead (Marlin's BUFSIZE)
# A byte's time on the wire as the simavr harness paces it: 11 bits at UBRR 16 with U2X
# (16 MHz / 8 / 17 per bit).
BYTE_TIME_S = 11 * 17 * 8 / 16e6
_DUPLICATE_NUMBER = re.compile(r"[-0-9]{0,10}")
RESET_CAUSES = {"power-up": "Power-up", "external": "External Reset", "dtr": "External Reset",
                "watchdog": "Watchdog Reset", "brown-out": "Brown-out Reset"}


class _Abort(Exception):
    """A wait was cut short (end-stop hit, M112, M410): the command gives up."""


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
        cam = self.model.rig.camera  # the camera is not the board: a reset leaves it as it is
        self.camera = CameraBody(exposure_s=cam.exposure_s, write_s=cam.write_s, buffer_frames=cam.buffer_frames,
                                 emit=self.emit,
                                 steps_seen=lambda: {m.model.letter: m.steps_seen for m in self.motors})
        self._boot("power-up")

    # ------------------------------------------------------------------ plumbing
    def emit(self, event: str, **extra: object) -> None:
        ev = {"t": round(self.time, 7), "ev": event, **extra,
              "steps": {m.model.letter: m.position for m in self.motors}}
        self.events.append(ev)
        if self._event_sink:
            self._event_sink(ev)

    def println(self, text: str) -> None:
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
        self.motors_off = 0  # switched off (M18/M84) and not homed since: untrusted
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
        self.asked_again: tuple[int, int] | None = None  # (number, CRC of the command)
        self.dwell_cancelled = False
        self._dwelling = False
        self._last_take_t = 0.0  # when the main loop last took a byte from the ring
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
            self.emit("light", on=False)
        self.emit("reset", cause=cause)
        self.println("start")
        self.println("echo:" + RESET_CAUSES.get(cause, "External Reset"))
        self.println(f"echo:btfrig firmware {FIRMWARE_VERSION}; rig defaults {self.model.rig.name}")

    def reset(self, cause: str = "external") -> None:
        """A board reset: motion stops where it is, RAM is lost, the EEPROM stays."""
        self.settle_motion(self.time)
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
        self.settle_motion(self.time)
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
                    self.settle_motion(self.time)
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
            self.emit("uart_fault", kind="drop", byte=b, index=self.rx_bytes - 1)
            return
        if self.corrupt_rate > 0 and self._prng_unit() < self.corrupt_rate:
            flipped = b ^ (1 << int(self._prng_unit() * 7))
            self.emit("uart_fault", kind="corrupt", byte=b, to=flipped, index=self.rx_bytes - 1)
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
                self._last_take_t = self.time
                done = self.reader.feed(chr(self._rx.pop(0)))
                if done is not None:
                    self._take_line(*done)
            if self._rx_overflow:
                self._rx_overflow = False
                self.m410_pending = 0
                self.println("echo:Serial receive overflow, bytes lost")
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
            if status is LineStatus.COMMAND and _is_code(cmd, "M108"):
                self.dwell_cancelled = True  # Marlin's "break out of a wait"
            if (status is LineStatus.COMMAND and _is_code(cmd, "M410")
                    and not (self.stopped_ahead and index <= self.stopped_line)):
                self._quick_stop()
                self.stopped_line = index
                self.stopped_ahead = True
            index += 1

    def idle_until(self, t: float) -> None:
        """Lets simulated time pass with no command running (motion goes on). A line
        whose end was lost is ended after LINE_END_TIMEOUT_S of quiet, as machine.cpp's
        poll() does (a host that waits for its ok would wait for ever)."""
        deadline = self._last_take_t + LINE_END_TIMEOUT_S
        if self.reader.partial and len(self._queue) < COMMAND_QUEUE and not self._rx and deadline <= t:
            if deadline > self.time:
                try:
                    self._advance(deadline)
                except _Abort:
                    pass
            done = self.reader.feed("\n")
            if done is not None:
                self._take_line(*done)
            self._poll()
        if t > self.time:
            try:
                self._advance(t)
            except _Abort:
                pass

    # ------------------------------------------------------------------ lines
    def _take_line(self, line: str, too_long: bool) -> None:
        self._handle_events()
        self.dwell_cancelled = False  # the next scan of the ring says again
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
        if status is LineStatus.BEYOND_RESEND:
            # Sent before the host saw the Resend still asked for: answered, not asked
            # again (a second Resend would make printcore send two lines for one).
            self.println(f"Error:{LineStatus.BAD_LINE_NUMBER.value}, Last Line: {self.line_state.last_n}")
            self.println("ok")
            return
        if status is LineStatus.TOO_LONG:
            self.println("echo:Refused: Line too long")
            self.println("ok")
            return
        numbered = line.lstrip(" \t").startswith("N")
        if status is LineStatus.DUPLICATE:
            # Answered in its turn, never run again (the number as the line wrote it).
            number = _DUPLICATE_NUMBER.match(line.lstrip(" \t")[1:]).group()  # type: ignore[union-attr]
            self._enqueue("\x01" + number)
            return
        if status is not LineStatus.COMMAND:
            self.println(f"Error:{status.value}, Last Line: {self.line_state.last_n}")
            self._ask_again()
            return
        if _is_code(cmd, "M112"):
            if not caught & KILL:
                self._kill()  # hidden from the byte parser, e.g. behind a ( ) comment
            self.println("ok")
            return
        if _is_code(cmd, "M410"):
            if not stopped_early:
                self._quick_stop()
            self.println("ok")
            return
        if _is_code(cmd, "M108"):  # it ended the dwell it arrived during, if any
            self.println("ok")
            return
        if numbered and not understood(cmd):
            # Checksum-valid but not a command we know: most likely garbled in transit.
            # Asked for once more; the same bytes again run (and are refused).
            asked = (self.line_state.last_n, crc32(cmd))
            if self.asked_again != asked:
                self.asked_again = asked
                take_back(self.line_state)
                self.println(f'echo:Not understood, asking again: "{printable(cmd)}"')
                self._ask_again()
                return
        self._enqueue(cmd)

    def _ask_again(self) -> None:
        """Resend: last + 1, and the whole lines waiting in the receive ring dropped (Marlin
        empties the ring; the line still arriving is kept, as its tail would be a
        fragment), so a host that sends a line on every Resend and every ok (printcore)
        is not driven past the ring's size (machine.cpp, discard_received)."""
        ends = [i for i, b in enumerate(self._rx) if b in (0x0A, 0x0D)]
        if ends:
            del self._rx[: ends[-1] + 1]
        self.line_state.resend_asked = True
        self.println(f"Resend: {self.line_state.last_n + 1}")
        self.println("ok")

    def _enqueue(self, cmd: str) -> None:
        self._queue.append(cmd[:96])

    def _execute(self, cmd: str) -> None:
        if cmd.startswith("\x01"):
            self.println(f"ok duplicate N{cmd[1:]}")
            return
        if not cmd:  # a numbered empty line
            self.println("ok")
            return
        result, c = parse_gcode(cmd)
        if result.status is ParseStatus.BAD_NUMBER:
            self.println(f'echo:Refused: Bad number for {result.bad_letter}: "{printable(result.bad_text)}"')
            self.println("ok")
            return
        if result.status is ParseStatus.BAD_WORD:
            self.println(f'echo:Refused: Bad word: "{printable(result.bad_text)}"')
            self.println("ok")
            return
        ok = result.status is ParseStatus.OK
        if ok and self.stopped and not (c.letter == "M" and c.code in ALLOWED_WHEN_STOPPED):
            self.println("Error:Printer stopped due to errors. Fix the error and use M999 to restart.")
            self.println("ok")
            return
        if ok and c.letter == "M" and c.code == 105:
            self.println("ok T:0")
            return
        self._busy_last = self.time
        handler = HANDLERS.get((c.letter, c.code)) if ok else None
        if handler is None:
            self.println(f'echo:Unknown command: "{printable(cmd)}"')
        else:
            try:
                handler(self, c)
            except _Abort:
                pass
        self.println("ok")

    # ------------------------------------------------------------------ events
    def _handle_events(self) -> None:
        """An end-stop hit whose time has come is reported (as the main loop does)."""
        hit = self._pending_hit
        if hit is not None and hit[0] <= self.time:
            self._take_hit()

    def _kill(self) -> None:
        self._stop_motion()
        self.println("Error:Printer halted. kill() called!")
        self.enter_stopped()

    def _quick_stop(self) -> None:
        self._stop_motion()
        self._queue = []
        self.abort_epoch += 1

    def _stop_motion(self) -> None:
        self.settle_motion(self.time)
        self.blocks = []
        self._pending_hit = None
        self.sync_to_steppers()

    def enter_stopped(self) -> None:
        self.stopped = True
        self.homed = 0
        self.abort_epoch += 1

    def sync_to_steppers(self) -> None:
        for i in range(4):
            if self.counts[i] != self.planned_steps[i]:
                self.planned_steps[i] = self.counts[i]
                self.position_udeg[i] = steps_to_udeg(self.counts[i], self.ratio(i))

    def ratio_changed(self, mask: int) -> None:
        for i in range(4):
            if mask & (1 << i):
                self.position_udeg[i] = steps_to_udeg(self.planned_steps[i], self.ratio(i))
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
            shot = self.camera.next_due()  # the camera's exposure samples and card writes
            if self._wire and self._executing:
                arrives = self._wire[0][0]
                if arrives <= t and (hit is None or arrives <= hit[0]) and (next_busy is None or arrives <= next_busy) \
                        and arrives <= shot:
                    if arrives > self.time:
                        self.settle_motion(arrives)
                        self.time = arrives
                    self._receive(self._wire.popleft()[1])
                    if self.abort_epoch != epoch:
                        raise _Abort  # M112 or a verified M410 arrived meanwhile
                    if self._dwelling and self.dwell_cancelled:
                        t = self.time  # a verified M108 ends the dwell here
                    continue
            if self.wait_hook is not None and self._executing:
                step_to = min([t, shot] + [x for x in (hit[0] if hit else None, next_busy) if x is not None])
                if step_to > self.time:
                    allowed = self.wait_hook(step_to)
                    if self.abort_epoch != epoch:
                        raise _Abort  # M112 or a verified M410 arrived meanwhile
                    if allowed < step_to:
                        self.settle_motion(allowed)
                        self.time = max(self.time, allowed)
                        continue
            if shot <= t and (hit is None or shot < hit[0]) and (next_busy is None or shot < next_busy):
                self.settle_motion(shot)
                self.time = max(self.time, shot)
                self.camera.poll(self.time)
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
                self.settle_motion(next_busy)
                self.time = max(self.time, next_busy)
                self._busy_last = next_busy
                self.println("echo:busy: processing")
                continue
            break
        self.settle_motion(t)
        self.time = max(self.time, t)

    def settle_motion(self, t: float | None = None) -> None:
        """Applies every step taken up to t (default: now) to the counts and the motors."""
        if t is None:
            t = self.time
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

    def wait_until(self, t: float, *, until_idle: bool = False) -> None:
        """wait_for(): the clock runs to t with busy keepalives; an abort raises."""
        self._waiting = True
        try:
            self._advance(t, until_idle=until_idle)
        finally:
            self._waiting = False
        self._handle_events()

    def dwell_until(self, t: float) -> None:
        """G4: wait_until, but a verified M108 in the receive ring ends it (one that is
        there already when the dwell starts, too: read after it, it is meant for it)."""
        if self.m410_pending:
            self._verify_quick_stops()  # as the firmware's wait loop scans at once
        if self.dwell_cancelled:
            return
        self._dwelling = True
        try:
            self.wait_until(t)
        finally:
            self._dwelling = False

    def wait_motion(self) -> None:
        while self.blocks:
            self.wait_until(self._motion_end(), until_idle=True)
        self.wait_until(self.time)

    def queue_move(self, delta: list[int], feed_deg_s: float, homing: bool = False) -> None:
        if len(self.blocks) >= PLANNER_BLOCKS:
            self.wait_until(self.blocks[0].t_end)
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
        self.settle_motion(self.time)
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
        self.sync_to_steppers()
        self.println(f"Error:Endstop hit: {AXIS_ORDER[axis]}")
        self.enter_stopped()
        return False

    # ------------------------------------------------------------------ for the commands
    def ratio(self, i: int) -> StepRatio:
        return self.settings.axes[i].ratio

    def feed_deg_s(self) -> float:
        return self.feed_udeg_min / MICRO / 60.0

    def switch_triggered(self, i: int, side: str) -> bool:
        self.settle_motion(self.time)
        return self.has_endstop[i] and self.motors[i].switch_closed(side)

    def set_homing(self, homing: bool) -> None:
        """hal::stepper_set_homing: a homing block ends quietly at its switch."""
        self._homing = homing
        self._homing_hit = False

    @property
    def homing_hit(self) -> bool:
        """hal::stepper_homing_hit: the homing block stopped at its switch."""
        return self._homing_hit


def _is_code(cmd: str, code: str) -> bool:
    if not cmd.startswith(code):
        return False
    nxt = cmd[len(code): len(code) + 1]
    return not (("0" <= nxt <= "9" and len(nxt) == 1) or nxt == ".")


# ---------------------------------------------------------------------- general (run_general)
def m110(fw: FirmwareTwin, c: Command) -> None:
    return None  # the line protocol has already taken the number


def m115(fw: FirmwareTwin, c: Command) -> None:
    fw.println(f"FIRMWARE_NAME:btfrig {FIRMWARE_VERSION} PROTOCOL_VERSION:1.0 MACHINE_TYPE:btfrig "
               "AXIS_COUNT:4 EXTRUDER_COUNT:0")
    for cap in CAPABILITIES:
        fw.println(f"Cap:{cap}:1")


def m999(fw: FirmwareTwin, c: Command) -> None:
    fw.stopped = False
    if not (c.has_value("S") and c.integer("S") == 1):
        fw.println(f"Resend: {fw.line_state.last_n + 1}")


Handler = Callable[[FirmwareTwin, Command], None]

# The dispatch of machine.cpp's execute(): run_general, run_motion, run_settings, run_io.
HANDLERS: dict[tuple[str, int], Handler] = {
    ("M", 110): m110, ("M", 115): m115, ("M", 999): m999,
    **commands_motion.HANDLERS, **commands_settings.HANDLERS, **commands_io.HANDLERS,
}

# Codes answered outside HANDLERS: M105 by execute(), M108, M112 and M410 by take_line.
_ANSWERED_ELSEWHERE = {("M", 105), ("M", 108), ("M", 112), ("M", 410)}


def understood(cmd: str) -> bool:
    """Whether a command parses and names a code the firmware has (machine.cpp's
    kKnownCodes): a numbered line that does not is asked for again."""
    if not cmd:
        return True  # a numbered empty line
    result, c = parse_gcode(cmd)
    return result.status is ParseStatus.OK and ((c.letter, c.code) in HANDLERS or (c.letter, c.code) in _ANSWERED_ELSEWHERE)
