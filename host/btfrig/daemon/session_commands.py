"""What each session command does in each state the daemon reports: one table.

The REST calls `start`, `pause`, `resume` and `abort` of a session are looked up here
against the session's state (`Sessions.state_of`); a pair that is not in the table is
refused with a `Conflict` (a 409) that says the state and what can be done instead, and
changes nothing. The engine's own states are the running ones (ready, running, pausing,
paused) and its exit statuses; the daemon adds `created` (a dataset with no journal
yet), `settling` (the board waits for frames owed from before, docs/sessions.md) and
`interrupted` (a journal with no stop record: a daemon that died).
"""

from __future__ import annotations

from .errors import Conflict

COMMANDS = ("start", "pause", "resume", "abort")

# state -> {command: action}; the actions are the Sessions methods that do them.
RESUMABLE = {"start": "start", "resume": "start"}  # a new engine on the dataset's journal
TRANSITIONS: dict[str, dict[str, str]] = {
    "created": {"start": "start", "resume": "start"},
    "settling": {"pause": "pause", "abort": "abort"},
    "ready": {"pause": "pause", "abort": "abort"},
    "running": {"pause": "pause", "abort": "abort"},
    "pausing": {"resume": "resume", "abort": "abort"},
    "paused": {"resume": "resume", "abort": "abort"},
    "suspended": dict(RESUMABLE),
    "interrupted": dict(RESUMABLE),
    "aborted": dict(RESUMABLE),
    "failed": dict(RESUMABLE),
    "complete": {},
}
STATES = tuple(TRANSITIONS)

_WHAT_INSTEAD = {
    "created": "start it first",
    "settling": "it is waiting for the camera's last frames; pause or abort it",
    "ready": "pause or abort it",
    "running": "pause or abort it",
    "pausing": "it pauses after the shot under way; resume or abort it",
    "paused": "resume or abort it",
    "suspended": "resume it to continue",
    "interrupted": "resume it to continue",
    "aborted": "resume it to continue",
    "failed": "resume it to continue",
    "complete": "every capture is stored; nothing is left to do",
}


def action_for(session_id: str, state: str, command: str) -> str:
    """The action for `command` in `state`, or `Conflict` saying why not."""
    if command not in COMMANDS:
        raise ValueError(f"unknown session command {command!r} (one of {', '.join(COMMANDS)})")
    if state not in TRANSITIONS:
        raise Conflict(f"session {session_id} is {state!r}, a state the daemon does not know: {command} refused")
    action = TRANSITIONS[state].get(command)
    if action is None:
        raise Conflict(f"session {session_id} is {state}: cannot {command} it ({_WHAT_INSTEAD[state]})")
    return action
