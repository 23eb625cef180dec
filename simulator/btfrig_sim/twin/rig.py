"""The twin as a running simulated rig, with the same surface as btfrig_sim.simavr.SimavrRig.

`TwinRig` serves a FirmwareTwin on a pty (`path`) and answers the same control calls
(reset, stall, endstop, uart_fault, status, motor_steps, shutters), so a test written for
one side runs on the other unchanged.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Callable

from btfrig_sim.eventlog import EventLog
from btfrig_sim.rigmodel import RigModel, rig_model

from .machine import FirmwareTwin
from .transport import TwinPty


class TwinRig:
    kind = "twin"

    def __init__(self, rig: RigModel | Path | str | None = None, *, speed: float = 1.0,
                 start_steps: dict[str, int] | None = None,
                 on_event: Callable[[dict], None] | None = None) -> None:
        self.model = rig if isinstance(rig, RigModel) else rig_model(rig)
        self.log = EventLog()
        self._on_event = on_event
        self.twin = FirmwareTwin(self.model, start_steps=start_steps, event_sink=self._sink)
        self._pty = TwinPty(self.twin, speed=speed).start()
        self.path = self._pty.path

    def _sink(self, ev: dict) -> None:
        self.log.append(ev)
        if self._on_event:
            self._on_event(ev)

    @property
    def events(self) -> list[dict]:
        return self.log.events

    def control(self, command: str) -> None:
        """The simavr harness's control language (see simulator/simavr/src/main.c)."""
        words = command.split()
        if words == ["reset"]:
            self.reset()
        elif words == ["sync"]:
            self.sync()
        elif len(words) == 3 and words[0] == "stall":
            self.stall(words[1], float(words[2]))
        elif len(words) == 3 and words[0] == "endstop":
            self.endstop(words[1], words[2])
        elif len(words) == 3 and words[0] == "uart":
            self.uart_fault(words[1], float(words[2]))
        else:
            raise ValueError(f"unknown control command {command!r}")

    def sync(self) -> float:
        """Every event the twin emitted before this call is in the log (the twin logs
        under the lock it answers the host under); returns its simulated time."""
        return float(self._pty.control(lambda fw: fw.time))  # type: ignore[arg-type]

    def reset(self) -> None:
        self._pty.control(lambda fw: fw.reset("external"))

    def freeze(self, wall_s: float) -> None:
        """From the moment this returns, the twin reads nothing and answers nothing for
        `wall_s` of wall-clock time, as the firmware in a simavr starved of CPU on a
        loaded machine (what the host's silence resends are for)."""
        lock = self._pty.lock
        lock.acquire()  # the twin runs only under this lock

        def thaw() -> None:
            time.sleep(wall_s)
            lock.release()

        threading.Thread(target=thaw, name="twin-thaw", daemon=True).start()

    def hold_clock(self) -> None:
        """Stops the idle clock while the simulator itself is busy (TwinPty.hold_clock)."""
        self._pty.hold_clock()

    def release_clock(self) -> None:
        self._pty.release_clock()

    def stall(self, axis: str, fraction: float) -> None:
        self._pty.control(lambda fw: fw.set_stall(axis, fraction))

    def endstop(self, label: str, state: str) -> None:
        self._pty.control(lambda fw: fw.set_endstop(label, state))

    def uart_fault(self, kind: str, rate: float) -> None:
        def apply(fw: FirmwareTwin) -> None:
            if kind == "corrupt":
                fw.corrupt_rate = rate
            elif kind == "drop":
                fw.drop_rate = rate
            else:
                raise ValueError(f"unknown UART fault {kind!r} (corrupt or drop)")
        self._pty.control(apply)

    def status(self) -> dict:
        def snap(fw: FirmwareTwin) -> dict:
            fw.settle_motion()
            return {"t": fw.time, "ev": "status", "shutters": fw.shutters_total, "light": fw.light_on,
                    "steps": {m.model.letter: m.position for m in fw.motors},
                    "axes": {m.model.letter: {"seen": m.steps_seen, "dropped": m.steps_dropped} for m in fw.motors}}
        return self._pty.control(snap)  # type: ignore[return-value]

    def motor_steps(self) -> dict[str, int]:
        return dict(self.status()["steps"])

    def sim_time(self) -> float:
        return float(self.status()["t"])

    def shutters(self) -> int:
        return len(self.log.of("shutter"))

    def stop(self) -> dict:
        summary = self.status()
        self._pty.stop()
        return summary

    def __enter__(self) -> "TwinRig":
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
