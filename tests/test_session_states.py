"""The run engine's state machine (btfrig.session.states): every state x command pair
gives the state the table says or a clear refusal that changes nothing, and the real
engine keeps to it (a fresh one, one paused by a fault on the twin, one that ended)."""

from __future__ import annotations

import pytest

from btfrig.session.faults import CommandRefused
from btfrig.session.states import COMMAND_NAMES, STATES, check_move, next_state
from tests.test_session_faults import session, small_plan  # noqa: F401 (fixtures)
from tests.sessionrun import wait_until

# What a technician expects, written out in full (not derived from the table under test):
# a command that would change nothing, or acts on a session that has ended, is refused.
R = None  # refused
EXPECTED = {
    #             start      pause      resume     abort      suspend
    "ready":     ("running", "pausing", R,         "ready",   "ready"),
    "running":   (R,         "pausing", R,         "running", "running"),
    "pausing":   (R,         R,         "running", "pausing", "pausing"),
    "paused":    (R,         R,         "running", "paused",  "paused"),
    "complete":  (R,         R,         R,         R,         R),
    "suspended": (R,         R,         R,         R,         R),
    "aborted":   (R,         R,         R,         R,         R),
    "failed":    (R,         R,         R,         R,         R),
}


@pytest.mark.parametrize("state", STATES)
@pytest.mark.parametrize("command", COMMAND_NAMES)
def test_every_state_and_command_gives_the_tables_state_or_a_refusal(state: str, command: str) -> None:
    expected = EXPECTED[state][COMMAND_NAMES.index(command)]
    if expected is None:
        with pytest.raises(CommandRefused, match=f"cannot {command}: ") as refused:
            next_state(state, command)
        assert "\n" not in str(refused.value)
    else:
        assert next_state(state, command) == expected
    if state in ("ready", "running", "pausing", "paused"):  # once stopping, nothing more is taken
        if command == "start":  # but a run told to stop before it started starts and ends at once
            if state == "ready":
                assert next_state(state, command, stopping=True) == "running"
            else:
                with pytest.raises(CommandRefused, match="it has started"):
                    next_state(state, command, stopping=True)
            return
        with pytest.raises(CommandRefused, match="stopping"):
            next_state(state, command, stopping=True)


def test_an_unknown_command_and_a_move_outside_the_table_are_errors() -> None:
    with pytest.raises(ValueError, match="unknown engine command 'jump'"):
        next_state("running", "jump")
    for old, new in (("complete", "running"), ("aborted", "paused"), ("failed", "running"), ("paused", "ready")):
        with pytest.raises(RuntimeError, match="no transition"):
            check_move(old, new)
    check_move("running", "paused")  # a fault pauses a running engine
    check_move("paused", "failed")


def test_the_engine_refuses_what_its_state_does_not_allow_and_changes_nothing(session, small_plan) -> None:  # noqa: F811
    s = session(min_free_bytes=1 << 60)  # pauses (disk_full) before its first shot
    engine = s.engine
    with pytest.raises(CommandRefused, match="has not started"):
        engine.resume()
    assert engine.state == "ready"
    engine.start()
    assert s.wait_state("paused") == "paused" and engine.status()["fault"]["code"] == "disk_full"
    lines = len(s.dataset.records())
    with pytest.raises(CommandRefused, match="already paused"):
        engine.pause()
    assert engine.state == "paused" and len(s.dataset.records()) == lines
    engine.resume()  # still no room: the engine pauses again on its own
    wait_until(lambda: len([e for e in s.events if e["type"] == "paused"]) == 2, 60, "the second pause")
    engine.abort()
    with pytest.raises(CommandRefused, match="stopping"):
        engine.resume()
    assert engine.wait(60) == "aborted"
    for command in ("pause", "resume", "abort", "suspend"):
        with pytest.raises(CommandRefused, match="the session is aborted"):
            getattr(engine, command)()
        assert engine.state == "aborted"
