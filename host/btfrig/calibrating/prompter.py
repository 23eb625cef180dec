"""How a calibration asks the technician to place a target and waits for them.

`Prompter.ask(message)` returns once the technician has confirmed, and raises `Aborted`
when they give up; `say(text)` reports progress. `ConsolePrompter` asks at the terminal
(Enter confirms, `q` aborts). With a simulated rig, a typed line that is not empty goes
to `on_line` instead (the simulator's control channel: `scene charuco holder` stands in
for the technician's hands), and Enter then confirms. The daemon's prompter
(btfrig.daemon.calibrations) publishes the same prompts as events with a confirm call.
"""

from __future__ import annotations

import sys
from typing import Callable, Protocol, TextIO

from btfrig.errors import BtfrigError


class Aborted(BtfrigError):
    """The technician (or a client) gave up at a prompt."""


class Prompter(Protocol):
    def ask(self, message: str) -> None:
        """Blocks until the technician confirms; raises Aborted if they give up."""

    def say(self, text: str) -> None:
        """A progress line (what is being shot, what was measured)."""


class ConsolePrompter:
    """Prompts on a console; reads answers line by line from `stdin`."""

    def __init__(self, *, stdin: TextIO | None = None, console=None,
                 on_line: Callable[[str], str] | None = None) -> None:
        from rich.console import Console

        self.stdin = stdin or sys.stdin
        self.console = console or Console(stderr=True, highlight=False)
        self.on_line = on_line

    def say(self, text: str) -> None:
        self.console.print(text)

    def ask(self, message: str) -> None:
        hint = "Enter when done, q to abort"
        if self.on_line is not None:
            hint = "simulator: type a control command (e.g. `scene charuco holder`), then " + hint
        self.console.print(f"[bold]>>> {message}[/bold]\n    ({hint})")
        while True:
            self.console.print("[bold]? [/bold]", end="")
            line = self.stdin.readline()
            if not line:  # end of input: nobody is there to confirm
                raise Aborted("calibration: no answer at the prompt (end of input)")
            answer = line.strip()
            if answer == "":
                return
            if answer.lower() in ("q", "quit", "abort"):
                raise Aborted("calibration: aborted at the prompt")
            if self.on_line is None:
                self.console.print("    press Enter once the target is in place, or q to abort")
                continue
            try:
                self.console.print(f"    {self.on_line(answer)}")
            except BtfrigError as exc:
                self.console.print(f"    refused: {exc}")
