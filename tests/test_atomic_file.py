"""btfrig.atomic_file: the old file or the whole new one, never half, and no leftovers."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np
import pytest

from btfrig.atomic_file import open_atomic, write_atomic
from btfrig.iqm.maps import save_map


def test_replaces_the_file_and_leaves_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "plan.yaml"
    target.write_bytes(b"old\n")
    write_atomic(target, b"new\n")
    assert target.read_bytes() == b"new\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.yaml"]


def test_a_failed_write_keeps_the_old_file_and_cleans_up(tmp_path: Path) -> None:
    target = tmp_path / "map.png"
    target.write_bytes(b"old picture")
    with pytest.raises(TypeError):
        write_atomic(target, "text, not bytes")  # type: ignore[arg-type]
    assert target.read_bytes() == b"old picture"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.png"]


def test_the_file_mode_follows_the_umask_not_mkstemp(tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        write_atomic(tmp_path / "a.bin", b"x")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "a.bin").stat().st_mode) == 0o644


def test_a_missing_folder_is_an_error_not_created(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        write_atomic(tmp_path / "no" / "such" / "f.bin", b"x")
    assert list(tmp_path.iterdir()) == []


def test_save_map_replaces_a_map_whole(tmp_path: Path) -> None:
    target = tmp_path / "p.png"
    target.write_bytes(b"stale")
    save_map(target, np.linspace(0, 1, 64 * 64).reshape(64, 64), vmin=0.0, vmax=1.0, label="P")
    assert target.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.png"]


def test_open_atomic_replaces_only_when_the_block_ends_cleanly(tmp_path: Path) -> None:
    target = tmp_path / "frame.dng"
    target.write_bytes(b"earlier frame")
    with pytest.raises(RuntimeError):
        with open_atomic(target) as f:
            f.write(b"half a fr")
            # A watcher for *.dng never sees the temporary name.
            (tmp,) = [p for p in tmp_path.iterdir() if p.name != "frame.dng"]
            assert tmp.name.startswith(".frame.dng.") and tmp.suffix == ".part"
            raise RuntimeError("camera unplugged")
    assert target.read_bytes() == b"earlier frame"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frame.dng"]
    with open_atomic(target) as f:
        f.write(b"whole frame")
    assert target.read_bytes() == b"whole frame"


def test_parents_creates_the_folder_on_request(tmp_path: Path) -> None:
    write_atomic(tmp_path / "a" / "b" / "plan.yaml", b"{}\n", parents=True)
    assert (tmp_path / "a" / "b" / "plan.yaml").read_bytes() == b"{}\n"

