"""The daemon's board owner and its session command table, without a rig: leases refused
with a message naming the holder, owed frames set aside oldest first into their owners'
folders, a debt the camera never pays written off after the quiet time; every state x
command pair of the table; a calibration says it runs from the moment it holds the board."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest

from btfrig.daemon.board import Board, Debt, SettleCancelled
from btfrig.daemon.calibrations import Calibrations
from btfrig.daemon.errors import Conflict
from btfrig.daemon.event_hub import EventHub
from btfrig.daemon.prompts import PromptBoard
from btfrig.daemon.session_commands import COMMANDS, STATES, TRANSITIONS, action_for
from btfrig.rig import load_rig


class Link:
    """What the bench calls get when the test needs no rig behind them."""

    def close(self) -> None:
        pass


def no_board():
    raise OSError("no board in this test")


def make_board(tmp_path: Path, *, quiet_s: float = 30.0, connect=no_board) -> tuple[Board, EventHub]:
    hub = EventHub()
    board = Board(connect=connect,
                  frames_dir=tmp_path / "incoming", rejected_dir=tmp_path / "rejected", hub=hub, quiet_s=quiet_s)
    board.frames_dir.mkdir()
    return board, hub


def drop_frame(folder: Path, name: str) -> Path:
    path = folder / name
    path.write_bytes(b"II*\0" + name.encode())  # settle moves files; it does not decode them
    return path


def test_a_second_lease_is_refused_naming_the_holder(tmp_path: Path) -> None:
    board, _ = make_board(tmp_path)
    lease = board.lend("session", "A")
    for kind in ("session", "calibration"):
        with pytest.raises(Conflict, match="session A is using the rig: pause or abort it first"):
            board.lend(kind, "B")
    with pytest.raises(Conflict, match="session A is using the rig"):
        board.bench("move", lambda link: None)
    assert board.holder().describe()["id"] == "A"
    lease.give_back()
    assert board.holder() is None
    cal = board.lend("calibration", "lab")
    with pytest.raises(Conflict, match="calibration lab is using the rig: finish or abort it first"):
        board.lend("session", "A")
    cal.give_back()


def test_a_session_waits_for_a_bench_call_under_way(tmp_path: Path) -> None:
    board, _ = make_board(tmp_path, connect=Link)
    moving, done = threading.Event(), threading.Event()

    def move(link) -> None:
        moving.set()
        done.wait(30)

    bench = threading.Thread(target=board.bench, args=("move", move))
    bench.start()
    moving.wait(30)
    assert board.holder().describe()["kind"] == "bench"
    got = []
    lender = threading.Thread(target=lambda: got.append(board.lend("session", "A")))
    lender.start()
    lender.join(0.3)
    assert not got  # not refused: it waits for the move to end
    done.set()
    bench.join(30)
    lender.join(30)
    assert got and board.holder() is got[0]


def test_owed_frames_go_to_their_owners_oldest_first(tmp_path: Path) -> None:
    board, hub = make_board(tmp_path, connect=Link)
    a_rejected, bench_rejected = tmp_path / "A" / "rejected", tmp_path / "rejected"
    lease = board.lend("session", "A")
    lease.give_back(Debt("session A", 2, a_rejected, "leftover"))
    board.bench("shutter", lambda link: 1, frames_into=bench_rejected)  # one bench shot after the session
    assert board.owed()["frames"] == 3
    stray = drop_frame(board.frames_dir, "IMG_0001.DNG")  # in the folder before anyone waits

    def camera() -> None:  # the camera delivers the rest while the board waits
        for n in (2, 3):
            time.sleep(0.2)
            drop_frame(board.frames_dir, f"IMG_000{n}.DNG")

    threading.Thread(target=camera, daemon=True).start()
    result = board.lend("session", "B").settle()
    assert not stray.exists() and board.owed() == {"frames": 0, "maybe_fired": False, "debts": []}
    assert sorted(p.name for p in a_rejected.iterdir()) == ["leftover-IMG_0001.DNG", "leftover-IMG_0002.DNG"]
    assert [p.name for p in bench_rejected.iterdir()] == ["bench-IMG_0003.DNG"]
    assert [e["owner"] for e in result["set_aside"]] == ["session A", "session A", "bench"]
    assert list(board.frames_dir.iterdir()) == []


def test_a_file_nobody_owes_is_set_aside_and_an_unpaid_debt_is_written_off(tmp_path: Path) -> None:
    board, _ = make_board(tmp_path, quiet_s=0.5)
    lease = board.lend("session", "A")
    lease.give_back(Debt("session A", 2, tmp_path / "A" / "rejected", "leftover"))
    drop_frame(board.frames_dir, "IMG_0001.DNG")
    t0 = time.monotonic()
    result = board.lend("session", "B").settle()  # one of the two never comes: the camera ignored it
    assert time.monotonic() - t0 >= 0.5
    assert [e["camera_file"] for e in result["set_aside"]] == ["IMG_0001.DNG"]
    assert board.owed()["frames"] == 0
    board.holder().give_back()
    drop_frame(board.frames_dir, "IMG_0009.DNG")  # owed to nobody: a stray file
    board.lend("session", "C").settle()
    assert [p.name for p in (tmp_path / "rejected").iterdir()] == ["unowned-IMG_0009.DNG"]


def test_an_abort_while_settling_keeps_the_debt(tmp_path: Path) -> None:
    board, _ = make_board(tmp_path)
    board.lend("session", "A").give_back(Debt("session A", 1, tmp_path / "A" / "rejected", "leftover"))
    with pytest.raises(SettleCancelled, match="1 frame"):
        board.lend("session", "B").settle(cancelled=lambda: True)
    assert board.owed()["frames"] == 1


def test_a_failed_bench_shot_may_have_fired_and_is_waited_for(tmp_path: Path) -> None:
    board, _ = make_board(tmp_path, quiet_s=0.3, connect=Link)

    def shoot_and_fail(link) -> int:
        raise OSError("the board went away during M240")

    with pytest.raises(OSError):
        board.bench("shutter", shoot_and_fail, frames_into=tmp_path / "rejected")
    assert board.owed() == {"frames": 0, "maybe_fired": True, "debts": [
        {"owner": "bench", "frames": 0, "maybe_fired": True, "into": str(tmp_path / "rejected")}]}
    assert board.bench("shutter", lambda link: 1, frames_into=tmp_path / "rejected") == 1
    assert board.owed()["frames"] == 1
    drop_frame(board.frames_dir, "IMG_0001.DNG")
    board.lend("session", "B").settle()
    assert [p.name for p in (tmp_path / "rejected").iterdir()] == ["bench-IMG_0001.DNG"]
    assert board.owed()["frames"] == 0 and not board.owed()["maybe_fired"]


@pytest.mark.parametrize("state", STATES)
@pytest.mark.parametrize("command", COMMANDS)
def test_every_state_and_command_pair(state: str, command: str) -> None:
    allowed = TRANSITIONS[state].get(command)
    if allowed is not None:
        assert action_for("S", state, command) == allowed
    else:
        with pytest.raises(Conflict) as refused:
            action_for("S", state, command)
        message = str(refused.value)
        assert message.startswith(f"session S is {state}: cannot {command} it (") and message.endswith(")")


def test_the_table_says_what_a_technician_expects() -> None:
    assert TRANSITIONS["complete"] == {}  # nothing to pause, abort, start or resume
    for ended in ("aborted", "suspended", "interrupted", "failed"):
        assert set(TRANSITIONS[ended]) == {"start", "resume"}
    for live in ("ready", "running", "settling"):
        assert set(TRANSITIONS[live]) == {"pause", "abort"}
    assert set(TRANSITIONS["paused"]) == {"resume", "abort"}
    with pytest.raises(Conflict, match="does not know"):
        action_for("S", "melted", "start")


def test_a_calibration_says_it_runs_from_the_moment_it_holds_the_board(tmp_path: Path, rig_path: Path) -> None:
    board, hub = make_board(tmp_path)
    calibrations = Calibrations(data_dir=tmp_path, rig=load_rig(rig_path), hub=hub, prompts=PromptBoard(hub),
                                board=board)
    seen = []
    original = board.lend

    def lend(kind: str, holder: str):
        seen.append(calibrations.running())  # what a session start would see at that instant
        return original(kind, holder)

    board.lend = lend
    calibrations.start("dark", "capped")
    assert seen == ["capped"]
    calibrations.wait(timeout_s=60)  # the runner cannot connect (no board here): it fails and gives the board back
    assert calibrations.state()["state"] == "failed" and board.holder() is None
    session = board.lend("session", "A")
    with pytest.raises(Conflict, match="session A is using the rig"):
        calibrations.start("dark", "again")
    assert calibrations.state()["id"] == "capped"  # a refused start leaves the last state as it was
    session.give_back()
