"""The run engine's states and every transition between them, in one table.

An operator's command (from the CLI, the daemon, a script) either is in `COMMANDS` for
the engine's state, and then says what the state becomes, or is refused with
`CommandRefused`, naming the command and the state (the daemon answers 409), and
nothing changes. The engine's own moves (a fault pauses it, a run ends) are in
`MOVES`; a move outside it is a bug in the engine and raises at once, never a silent
change.

    ready    --start-->  running   --pause--> pausing --(the shot under way is done)--> paused
    paused   --resume--> running   (also from pausing: the pause is called off)
    running / pausing / paused / ready --abort or suspend--> (the engine ends the command
             under way) --> aborted / suspended
    running  --(fault)--> paused;  running --(the last shot)--> complete;  any live state
             --(an error it cannot pause on)--> failed

After an abort or suspend, every command is refused but `start` (the run starts and
ends at once). Commands that would change nothing (pause while pausing, resume while running, a
second abort) are refused too, so the caller always learns what happened.

Examples
--------
>>> next_state("running", "pause")
'pausing'
>>> next_state("complete", "resume")
Traceback (most recent call last):
...
btfrig.session.faults.CommandRefused: cannot resume: the session is complete
"""

from __future__ import annotations

from .faults import CommandRefused

STATES = ("ready", "running", "pausing", "paused", "complete", "suspended", "aborted", "failed")
LIVE = ("ready", "running", "pausing", "paused")
ENDED = ("complete", "suspended", "aborted", "failed")

# (state, command) -> the state right after the command. abort and suspend leave the
# state as it is: the engine ends the command under way, then ends as aborted/suspended.
COMMANDS: dict[tuple[str, str], str] = {
    ("ready", "start"): "running",
    ("ready", "pause"): "pausing",
    ("running", "pause"): "pausing",
    ("pausing", "resume"): "running",
    ("paused", "resume"): "running",
    **{(state, "abort"): state for state in LIVE},
    **{(state, "suspend"): state for state in LIVE},
}
COMMAND_NAMES = ("start", "pause", "resume", "abort", "suspend")

# The engine's own moves: (from, to).
MOVES: frozenset[tuple[str, str]] = frozenset({
    ("ready", "running"), ("ready", "paused"),  # a pause asked before the start
    ("running", "pausing"), ("running", "paused"), ("pausing", "paused"), ("pausing", "running"),
    ("paused", "running"), ("paused", "pausing"),
    *{(state, end) for state in LIVE for end in ENDED},
})

_WHY = {
    "pause": {"pausing": "it is already pausing", "paused": "it is already paused"},
    "resume": {"running": "it is running, not paused", "ready": "it has not started"},
    "start": {state: f"it has started (it is {state})" for state in LIVE if state != "ready"},
}


def next_state(state: str, command: str, *, stopping: bool = False) -> str:
    """The state `command` leads to from `state`, or CommandRefused (nothing changes).

    `stopping`: an abort or suspend was already accepted; every command is refused then,
    except `start`: a run asked to stop before it started starts, journals its start and
    ends at once (aborted or suspended), so the dataset says what happened.
    """
    if command not in COMMAND_NAMES:
        raise ValueError(f"unknown engine command {command!r} (one of {', '.join(COMMAND_NAMES)})")
    if stopping and state in LIVE and command != "start":
        raise CommandRefused(f"cannot {command}: the session is stopping (an abort or suspend was asked)")
    new = COMMANDS.get((state, command))
    if new is None:
        why = _WHY.get(command, {}).get(state, f"the session is {state}")
        raise CommandRefused(f"cannot {command}: {why}")
    return new


def check_move(old: str, new: str) -> None:
    """Raises if the engine moves itself along a transition the table does not have."""
    if old != new and (old, new) not in MOVES:
        raise RuntimeError(f"run engine: no transition from {old!r} to {new!r} (btfrig.session.states.MOVES)")
