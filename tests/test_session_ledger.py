"""The camera ledger the journal keeps (docs/sessions.md, "Which frame is whose"): what
the camera may still deliver, over every run of a session, replayed from the records.
The whole engine's use of it is the SIGKILL test's (tests/test_session_kill.py); these
pin the rules on journals of the shapes a killed run leaves."""

from __future__ import annotations

from btfrig.session.dataset import SessionState


def rec(kind: str, **details) -> dict:
    return {"type": kind, **details}


def shot(key: str, *, heard: bool = True, fired: int | None = None) -> list[dict]:
    out = [rec("shoot", shot=key)]
    if heard:
        out.append(rec("shutter", shot=key, **({"fired": fired} if fired else {})))
    return out


def test_each_shutter_owes_a_frame_until_it_is_stored_missing_or_set_aside() -> None:
    records = [rec("start"), *shot("capture:0"), *shot("capture:1"), *shot("capture:2")]
    assert SessionState.from_records(records).frames_owed == 3
    records += [rec("frame_stored", shot="capture:0"), rec("frame_corrupt", shot="capture:1")]
    assert SessionState.from_records(records).frames_owed == 1
    # Set aside as ambiguous pays nothing: the shot's frame_missing does, once.
    records += [rec("frame_rejected", reason="ambiguous"), rec("frame_missing", shot="capture:2")]
    s = SessionState.from_records(records)
    assert (s.frames_owed, s.maybe_fired) == (0, False)


def test_a_run_killed_while_it_waited_for_leftovers_leaves_the_rest_owed() -> None:
    # Run 1 fired four shots and saw one frame; run 2 set aside two leftovers and was
    # killed; run 3 must still expect one more (the old rule looked at run 2 only).
    records = [rec("start"), *shot("capture:0"), *shot("capture:1"), *shot("capture:2"), *shot("capture:3"),
               rec("frame_stored", shot="capture:0"),
               rec("start"), rec("frame_rejected", reason="leftover"), rec("frame_rejected", reason="leftover"),
               rec("start")]
    assert SessionState.from_records(records).frames_owed == 1


def test_a_shoot_without_its_shutter_may_have_fired() -> None:
    records = [rec("start"), *shot("capture:0"), *shot("capture:1", heard=False)]
    s = SessionState.from_records(records)
    assert (s.frames_owed, s.maybe_fired) == (1, True)
    # Its frame came (a leftover after the owed one): it had fired.
    s = SessionState.from_records(records + [rec("frame_rejected", reason="leftover")] * 2)
    assert (s.frames_owed, s.maybe_fired) == (0, False)
    # Or the camera stayed quiet: nothing more will come.
    s = SessionState.from_records(records + [rec("camera_quiet", owed=1, maybe_fired=True)])
    assert (s.frames_owed, s.maybe_fired) == (0, False)


def test_a_refused_shutter_did_not_fire_but_a_lost_board_may_have() -> None:
    refused = [rec("start"), *shot("capture:0", heard=False), rec("fault", code="firmware_error")]
    assert not SessionState.from_records(refused).maybe_fired
    lost = [rec("start"), *shot("capture:0", heard=False), rec("fault", code="board_lost")]
    assert SessionState.from_records(lost).maybe_fired


def test_frames_found_unjournalled_and_extra_shutters_count() -> None:
    records = [rec("start"), *shot("capture:0", fired=2), rec("start"), rec("frame_rejected", reason="unjournaled"),
               rec("frame_rejected", reason="unexpected"), rec("frame_rejected", reason="stale")]
    assert SessionState.from_records(records).frames_owed == 1


def test_a_move_is_known_sent_only_after_move_sent() -> None:
    move = rec("move", shot="capture:1", to={"S3": 5}, targets=[{"S3": 4}, {"S3": 5}], **{"from": {"S3": 0}})
    s = SessionState.from_records([rec("start"), move])
    assert s.moving is not None and not s.moving.get("sent")
    s = SessionState.from_records([rec("start"), move, rec("move_sent", shot="capture:1")])
    assert s.moving["sent"] and "sent" not in move  # the journal's own record is left as it was
