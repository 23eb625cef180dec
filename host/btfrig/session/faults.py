"""The faults a session catches, each with a name, what happened and what to do.

A fault never passes silently: the run engine records it in the journal (a ``fault``
event carrying ``code``, ``message`` and ``todo``), then pauses (the operator fixes the
cause and resumes) or aborts. None of them touches a frame already stored: the dataset
stays valid and resumable whatever happens.
"""

from __future__ import annotations

from dataclasses import dataclass

from btfrig.errors import BtfrigError

# code -> (what to do, whether resuming must home the rig again first)
WHAT_TO_DO = {
    "stall": ("the joint lost steps: check the motor, its driver's current and that nothing binds the joint; "
              "resume homes the rig and retakes every capture since the last good step check", True),
    "endstop_hit": ("a switch closed during a normal move: the joint lost steps or the switch is stuck; "
                    "check the joint and the switch (M119), then resume: it homes and retakes", True),
    "homing_failed": ("homing did not find a switch, or it stayed closed: check the switch, its cable and "
                      "connector (M119 shows its state), then resume", True),
    "board_reset": ("the board restarted (power dip, brown-out or watchdog): check its supply, then resume: "
                    "it pushes the rig settings and homes again", True),
    "board_lost": ("the link to the board is gone (cable pulled, port closed, board off): reconnect it, "
                   "then resume (with --device if its port changed)", True),
    "line_noise": ("the serial line damaged one line over and over (every copy arrived garbled): use a short, "
                   "shielded USB cable straight to the computer, away from the motor wires, then resume", True),
    "firmware_error": ("the firmware refused a command: read its message, fix the rig file or the plan, "
                       "then resume", True),
    "settings_mismatch": ("the board does not hold the rig file's settings: check the rig file and the "
                          "firmware build, then resume", True),
    "frame_missing": ("the camera gave no frame: check it is on, tethered, not in a menu, its card has room "
                      "and the IR receiver sees the LED; then resume (the capture is retaken)", False),
    "frame_corrupt": ("the camera's files do not decode: check the card and the tether cable, then resume "
                      "(the capture is retaken)", False),
    "camera_skipped": ("the camera took fewer frames than the shutters fired: with several frames in flight its "
                       "buffer is smaller than camera.buffer_frames in the rig file (lower it there, or resume with "
                       "buffer_frames below the figure in the message); with one, it missed the IR frame (check the "
                       "receiver sees the LED). Resume retakes every shot whose frame was in doubt", False),
    "disk_full": ("the dataset's disk is nearly full: free space (or move the dataset), then resume", False),
    "turntable_unknown": ("the turntable (no home switch) was moving when the board or the runner stopped, so where it "
                          "stands is unknown: turn it to its zero mark and resume with --turntable-deg 0 "
                          "(or give the angle it stands at)", True),
    "operator": ("paused by the operator: resume when ready", False),
    "camera_lost": ("the camera stopped answering over USB (cable out, camera off or asleep): plug it in and "
                    "turn it on; the session goes on by itself once it answers, and downloads what the "
                    "camera took meanwhile", False),
    "camera_settings": ("a camera setting changed between frames (a dial turned, a menu changed): set it back "
                        "(docs/camera.md), then resume; the frames taken with the changed setting are retaken",
                        False),
}

# Faults a frame source may raise that end by themselves: the engine resumes once the
# source says so (its `recovered(code)`), without waiting for the operator.
SELF_CLEARING = ("camera_lost",)


@dataclass(frozen=True)
class Fault:
    code: str
    message: str  # what happened, with the capture, joint and figures

    @property
    def todo(self) -> str:
        return WHAT_TO_DO[self.code][0]

    @property
    def needs_homing(self) -> bool:
        return WHAT_TO_DO[self.code][1]

    def as_dict(self) -> dict:
        return {"code": self.code, "message": self.message, "todo": self.todo}

    def __str__(self) -> str:
        return f"{self.message} -- {self.todo}"


class SessionFault(BtfrigError):
    """Raised inside the engine to stop the current step; the engine turns it into a pause."""

    def __init__(self, code: str, message: str) -> None:
        if code not in WHAT_TO_DO:
            raise ValueError(f"unknown fault code {code!r}")
        super().__init__(message)
        self.fault = Fault(code, message)


class SourceFault(BtfrigError):
    """Raised by a frame source's `poll()`: the engine pauses with this fault.
    `camera_files` names frames the source reported whose shots must be retaken."""

    def __init__(self, code: str, message: str, *, camera_files: list[str] | None = None) -> None:
        if code not in WHAT_TO_DO:
            raise ValueError(f"unknown fault code {code!r}")
        super().__init__(message)
        self.code = code
        self.camera_files = list(camera_files or [])


class CommandRefused(BtfrigError):
    """A command the engine cannot take now (its state, or a cause that is still there);
    nothing changed. The daemon answers it with 409."""


class SessionAborted(BtfrigError):
    """The operator aborted the session (the dataset stays; it can be resumed later)."""
