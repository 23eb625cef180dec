"""`btfrig session`: bad input is refused in one line naming what and where, and loses nothing."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from tests.sessionrun import btfrig, make_plan, small_scheme


@pytest.fixture(scope="module")
def plan_file(rig_path: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("plan")
    scheme = small_scheme(out, rings=((35.0, 3),))
    return make_plan(rig_path, f"{scheme}:{scheme}", out)[0]


def session(*args) -> subprocess.CompletedProcess:
    return subprocess.run(btfrig("session", *args), capture_output=True, text=True, timeout=120)


def one_line_error(done: subprocess.CompletedProcess) -> str:
    assert done.returncode == 1
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("btfrig session: error: "), done.stderr
    return lines[0]


def test_a_port_without_a_frames_folder_is_refused(plan_file: Path, tmp_path: Path) -> None:
    err = one_line_error(session("run", "--plan", plan_file, "--device", "/dev/ttyACM9", "--out", tmp_path / "ds"))
    assert "--frames DIR" in err and not (tmp_path / "ds").exists()


def test_a_folder_that_holds_a_session_is_never_overwritten(plan_file: Path, tmp_path: Path) -> None:
    ds = tmp_path / "ds"
    ds.mkdir()
    (ds / "journal.jsonl").write_text('{"type":"start","seq":0}\n')
    err = one_line_error(session("run", "--plan", plan_file, "--device", "sim", "--out", ds))
    assert "already holds a session" in err and "btfrig session resume" in err
    assert (ds / "journal.jsonl").read_text() == '{"type":"start","seq":0}\n'


def test_resume_and_status_name_a_folder_that_is_not_a_dataset(tmp_path: Path) -> None:
    assert "no such dataset folder" in one_line_error(session("resume", tmp_path / "nothing"))
    (tmp_path / "half").mkdir()
    assert "journal.jsonl is missing" in one_line_error(session("status", tmp_path / "half"))


def test_a_board_that_is_not_there_pauses_and_says_what_to_do(plan_file: Path, tmp_path: Path) -> None:
    ds = tmp_path / "ds"
    done = session("run", "--plan", plan_file, "--device", str(tmp_path / "no-such-port"), "--frames",
                   tmp_path / "frames", "--out", ds, "--no-progress")
    assert done.returncode == 3, done.stderr  # paused without an operator: resume later
    assert "cannot connect to the board" in done.stderr and "reconnect it" in done.stderr
    status = session("status", ds)
    assert "0 of" in status.stdout and f"btfrig session resume {ds}" in status.stdout
