"""OctoPrint 1.11 (from PyPI, its own venv under build/, headless, offline) drives the
twin and the firmware in simavr over their ptys through its REST API: it connects,
prints a job, cancels a second one and sends an out-of-travel move, and its connection
stays Operational throughout (a recoverable refusal must not look like a halt to it)."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.octoprint_server import OCTOPRINT_VENV, OctoPrint

BAD_STATES = ("Offline", "Error", "Closed", "Connecting", "Detecting", "Opening")


@pytest.fixture(scope="module")
def octoprint(tmp_path_factory: pytest.TempPathFactory):
    if not (OCTOPRINT_VENV / "bin" / "octoprint").exists():
        pytest.fail(f"{OCTOPRINT_VENV} is missing: run scripts/install-octoprint.sh (make test does)", pytrace=False)
    server = OctoPrint(tmp_path_factory.mktemp("octoprint"))
    yield server
    server.stop()


def serve(args: list[str]) -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen([sys.executable, "-m", "btfrig.cli", "sim", "serve", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = proc.stdout.readline()  # type: ignore[union-attr]
    assert first.startswith("serial: /dev/"), first
    # Keep reading the event stream, so the simulator never blocks on a full pipe.
    events: list[str] = []
    threading.Thread(target=lambda: events.extend(proc.stdout), daemon=True).start()  # type: ignore[arg-type]
    proc.events = events  # type: ignore[attr-defined]
    return proc, first.split(": ", 1)[1].strip()


class StateWatch:
    """Polls OctoPrint's connection state in the background and keeps every change."""

    def __init__(self, server: OctoPrint) -> None:
        self.server = server
        self.states: list[str] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            state = self.server.state()
            if not self.states or self.states[-1] != state:
                self.states.append(state)
            time.sleep(0.1)

    def stop(self) -> list[str]:
        self._stop.set()
        self._thread.join()
        return self.states


def wait_state(server: OctoPrint, want: tuple[str, ...], timeout_s: float = 120.0) -> str:
    deadline = time.monotonic() + timeout_s
    while (state := server.state()) not in want:
        if time.monotonic() > deadline:
            raise AssertionError(f"OctoPrint is {state!r}, not {want} after {timeout_s:g} s:\n{server.log_tail()}")
        time.sleep(0.2)
    return state


JOB = "\n".join(["G28 X", "G1 X5 A20", "M400", "M240 P20", "G1 X-5 Y3", "M400", "M240 P20", "G1 X0 Y0 A30", "M400"])
# Long enough that it is still printing when the cancel comes: the twin runs a dwell in
# simulated time, so on a quiet machine 400 of these lines were done within a second.
LONG_JOB = "\n".join(f"G1 X{i % 7} Y{-(i % 5)}\nG4 P50" for i in range(5000))


def drive(server: OctoPrint, port: str, shutters) -> None:
    assert server.post("/api/connection", {"command": "connect", "port": port, "baudrate": 115200}) == 204
    wait_state(server, ("Operational",))
    watch = StateWatch(server)
    try:
        # A job runs to its end.
        assert server.upload("job.gcode", JOB, print_it=True) == 201
        wait_state(server, ("Printing", "Starting"), 30)
        wait_state(server, ("Operational",))
        assert server.get("/api/job")["progress"]["completion"] == pytest.approx(100.0)
        deadline = time.monotonic() + 10
        while shutters() < 2 and time.monotonic() < deadline:
            time.sleep(0.1)  # the event stream may trail the ok
        assert shutters() == 2
        # A long one is cancelled while it prints.
        assert server.upload("long.gcode", LONG_JOB, print_it=True) == 201
        wait_state(server, ("Printing",), 30)
        time.sleep(0.5)
        assert server.state() == "Printing", "the long job ended before it could be cancelled"
        assert server.post("/api/job", {"command": "cancel"}) == 204
        wait_state(server, ("Operational",))
        completion = server.get("/api/job")["progress"]["completion"]
        assert completion is None or completion < 100.0  # stopped part-way
        # A move out of travel is refused, and OctoPrint stays connected.
        assert server.post("/api/printer/command", {"commands": ["G1 X500"]}) == 204
        time.sleep(3.0)  # a few temperature polls go by
        assert server.post("/api/printer/command", {"commands": ["M114"]}) == 204
        time.sleep(1.0)
        assert server.state() == "Operational"
    finally:
        states = watch.stop()
        server.post("/api/connection", {"command": "disconnect"})
    assert not [s for s in states if s.startswith(BAD_STATES)], (states, server.log_tail())


def test_octoprint_prints_and_cancels_on_the_twin(octoprint: OctoPrint) -> None:
    proc, port = serve(["--twin"])
    try:
        drive(octoprint, port, lambda: sum('"ev": "shutter"' in e for e in proc.events))  # type: ignore[attr-defined]
    finally:
        proc.terminate()
        proc.wait(timeout=30)


@pytest.mark.firmware
def test_octoprint_prints_and_cancels_on_the_firmware(octoprint: OctoPrint, firmware_elf: Path) -> None:
    proc, port = serve(["--firmware", str(firmware_elf)])
    try:
        drive(octoprint, port, lambda: sum('"ev": "shutter"' in e for e in proc.events))  # type: ignore[attr-defined]
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def test_octoprint_through_a_noisy_line_finishes_where_its_job_ends_without_overflow(octoprint: OctoPrint) -> None:
    """A 300-line job of relative moves through the corrupting relay at 1 % (issue 17): a
    garble that no longer parses is asked for again instead of running as a refusal (its
    move was lost), and nothing overflows the receive ring. A garble that keeps the XOR
    and still parses runs on any XOR host: a wrong end is allowed only where the relay's
    log shows one."""
    from btfrig_sim.twin.rig import TwinRig
    from tests.thirdparty_noisy import relative_job, run_octoprint

    job = relative_job(300)
    with TwinRig() as twin:
        run = run_octoprint(octoprint, twin, job, corrupt=0.01, drop=0.0, seed=1)
    assert run.resend_requests > 10  # the line was noisy
    assert run.finished and not run.hang, run.note
    assert run.overflows == 0
    assert run.right_position or run.undetectable, (run.final_steps, run.want_steps)
