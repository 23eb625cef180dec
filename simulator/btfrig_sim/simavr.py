"""Runs the real firmware ELF in the simavr harness (simulator/simavr) around a rig file.

`SimavrRig` converts the rig file to the harness's key=value settings, starts
`btfrig-simavr`, reads the `serial: PATH` line and collects the JSON event log from a
background thread. Faults and resets go to the harness's stdin as control commands.
`TwinRig` (btfrig_sim.twin.rig) offers the same methods, so tests run either side.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import tempfile
import threading
from pathlib import Path
from typing import Callable

from btfrig.firmware_facts import STEP_ISR_VECTOR

from .eventlog import EventLog, SimulatorError
from .rigmodel import RigModel, harness_settings, rig_model

HARNESS = Path(__file__).resolve().parents[1] / "simavr" / "build" / "btfrig-simavr"
EM_AVR = 83  # ELF e_machine of Atmel AVR (the System V ABI's machine list)


def check_avr_elf(path: Path) -> None:
    """SimulatorError unless `path` starts like a 32-bit little-endian AVR ELF.

    simavr loads almost anything without complaint and then runs a chip with no
    program: a serial port that never answers. Checking the header first turns a wrong
    file (a .hex, a text file) into one line naming it.
    """
    try:
        with open(path, "rb") as f:
            head = f.read(20)
    except OSError as exc:
        raise SimulatorError(f"firmware ELF {path}: cannot read it: {exc.strerror or exc}") from None
    if len(head) < 20 or head[:4] != b"\x7fELF":
        raise SimulatorError(f"firmware ELF {path}: not an ELF file (build one with `make firmware`)")
    machine = int.from_bytes(head[18:20], "little")
    if head[4] != 1 or head[5] != 1 or machine != EM_AVR:
        raise SimulatorError(f"firmware ELF {path}: an ELF for another machine (e_machine {machine}), not an AVR")


def startup_failure(first_line: str, stderr: str) -> str:
    """The reason the harness gave up, in its own words when it gave any.

    libsimavr prints its own half-messages first (e.g. "could not read X: Success" for a
    file that is not an ELF); the harness's `btfrig-simavr: ...` lines say what and where.
    """
    own = [line.strip() for line in stderr.splitlines() if line.startswith("btfrig-simavr:")]
    if own:
        return "; ".join(own)
    tail = " ".join(stderr.split())[-500:]
    return tail or f"no error output, first line {first_line!r}"


class SimavrRig:
    """The firmware ELF on a simulated ATmega2560 in a simulated rig."""

    kind = "simavr"

    def __init__(self, firmware: Path | str, rig: RigModel | Path | str | None = None, *,
                 realtime: bool = False, bounce_us: int = 0, start_steps: dict[str, int] | None = None,
                 settings: dict[str, str] | None = None, profile_step_isr: bool = False,
                 max_seconds: float | None = None, harness: Path = HARNESS,
                 on_event: Callable[[dict], None] | None = None) -> None:
        self.firmware = Path(firmware)
        self.model = rig if isinstance(rig, RigModel) else rig_model(rig)
        if not harness.exists():
            raise SimulatorError(f"{harness} is missing: run `make harness` first")
        if not self.firmware.exists():
            raise SimulatorError(f"firmware ELF {self.firmware} is missing: run `make firmware` first")
        check_avr_elf(self.firmware)
        self._dir = tempfile.TemporaryDirectory(prefix="btfrig-simavr-")
        config = Path(self._dir.name) / "rig.conf"
        values = harness_settings(self.model, start_steps=start_steps, bounce_us=bounce_us)
        values.update(settings or {})
        config.write_text("".join(f"{k}={v}\n" for k, v in values.items()))
        argv = [str(harness), "--config", str(config)]
        if realtime:
            argv.append("--realtime")
        if profile_step_isr:
            argv += ["--profile-vector", str(STEP_ISR_VECTOR)]
        if max_seconds:
            argv += ["--max-seconds", str(max_seconds)]
        argv.append(str(self.firmware))
        self.log = EventLog()
        self._on_event = on_event
        self._stderr = open(Path(self._dir.name) / "stderr.txt", "w+")
        self._proc = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      stderr=self._stderr, text=True, bufsize=1)
        first = self._proc.stdout.readline()  # type: ignore[union-attr]
        if not first.startswith("serial: "):
            self._proc.kill()
            self._proc.wait()
            self._stderr.seek(0)
            raise SimulatorError(f"btfrig-simavr did not start: {startup_failure(first, self._stderr.read())}")
        self.path = first.split(": ", 1)[1].strip()
        self._reader = threading.Thread(target=self._read_events, name="simavr-events", daemon=True)
        self._reader.start()

    @property
    def events(self) -> list[dict]:
        return self.log.events

    def _read_events(self) -> None:
        for line in self._proc.stdout:  # type: ignore[union-attr]
            line = line.strip()
            if not line.startswith("{"):
                continue
            ev = json.loads(line)
            self.log.append(ev)
            if self._on_event:
                self._on_event(ev)

    # ------------------------------------------------------------------ control
    def control(self, command: str) -> dict:
        """Sends one control line and waits until the harness acknowledges it."""
        if self._proc.poll() is not None:
            raise SimulatorError(f"btfrig-simavr has exited (code {self._proc.returncode})")
        start = len(self.log.events)
        self._proc.stdin.write(command + "\n")  # type: ignore[union-attr]
        self._proc.stdin.flush()  # type: ignore[union-attr]
        ev = self.log.wait_for(lambda e: e["ev"] == "control", start=start)
        if not ev["ok"]:
            raise SimulatorError(f"btfrig-simavr refused control command {command!r}")
        return ev

    def sync(self) -> float:
        """Waits until every event the harness emitted before this call is in the log,
        and returns the simulated time of that moment. The harness answers control lines
        in order with its event output, so its acknowledgement follows them all."""
        return float(self.control("sync")["t"])

    def reset(self) -> None:
        self.control("reset")

    def freeze(self, wall_s: float) -> None:
        """From the moment this returns, the harness runs nothing (no simulated time passes,
        nothing is read or answered) for `wall_s` of wall-clock time: what a machine too
        loaded to schedule it does (SIGSTOP, then SIGCONT from a timer)."""
        os.kill(self._proc.pid, signal.SIGSTOP)
        timer = threading.Timer(wall_s, os.kill, (self._proc.pid, signal.SIGCONT))
        timer.daemon = True
        timer.start()

    def stall(self, axis: str, fraction: float) -> None:
        self.control(f"stall {axis} {fraction}")

    def endstop(self, label: str, state: str) -> None:
        self.control(f"endstop {label} {state}")

    def uart_fault(self, kind: str, rate: float) -> None:
        self.control(f"uart {kind} {rate}")

    def status(self) -> dict:
        start = len(self.log.events)
        self.control("status")
        return self.log.wait_for(lambda e: e["ev"] == "status", start=start)

    def motor_steps(self) -> dict[str, int]:
        """The physical motor positions (what the rig did, not what the firmware thinks)."""
        return dict(self.status()["steps"])

    def sim_time(self) -> float:
        return float(self.status()["t"])

    def shutters(self) -> int:
        """Shutter events so far. Asked of the harness: its status line follows every
        earlier event in the log, so none is still in flight."""
        return int(self.status()["shutters"])

    def stop(self) -> dict | None:
        """Ends the harness cleanly; returns its exit summary event."""
        if self._proc.poll() is None:
            try:
                self._proc.stdin.write("quit\n")  # type: ignore[union-attr]
                self._proc.stdin.close()  # type: ignore[union-attr]
            except BrokenPipeError:
                pass
            try:
                self._proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        self._reader.join(timeout=5)
        self._stderr.close()
        self._dir.cleanup()
        ends = self.log.of("exit")
        return ends[-1] if ends else None

    def __enter__(self) -> "SimavrRig":
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

