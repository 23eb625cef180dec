"""The texture store and the processing journal agree (issue 17): a capture is done only
if textures.zarr holds it, its processed flag stands only beside its texture, `--redo`
processes captures again on request, and the calibration is found from the dataset
wherever the dataset and its calibration are copied together.

Each test copies the small processed dataset of `small_processed` (tests/conftest.py).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from btfrig.cli import main
from btfrig.processing.pipeline import PROCESSING_JOURNAL, PROCESSING_MANIFEST
from btfrig.processing.store import STORE_NAME, chunk_path

from .processing_sim import processed_records


def _copy(small: dict, dest: Path) -> Path:
    """The dataset copied beside a copy of its calibration (as `../cal`, where it was processed from)."""
    shutil.copytree(small["ds"], dest)
    if not (dest.parent / "cal").exists():
        shutil.copytree(small["cal"], dest.parent / "cal")
    return dest



def _process(capsys, *argv: str) -> tuple[int, dict | None, str]:
    code = main(["process", *argv, "--workers", "1", "--json"])
    out, err = capsys.readouterr()
    lines = [line for line in out.splitlines() if line.startswith("{")]
    return code, (json.loads(lines[-1]) if lines else None), err


def _store(root: Path):
    import zarr

    return zarr.open_group(str(root / STORE_NAME), mode="r")


def test_a_deleted_store_is_redone_not_reported_done_over_zeros(small_processed, tmp_path, capsys):
    ds = _copy(small_processed, tmp_path / "ds")
    before = {c: r["chunks_sha256"] for c, r in processed_records(ds).items()}
    shutil.rmtree(ds / STORE_NAME)
    code, report, err = _process(capsys, str(ds))
    assert code == 0, err
    assert report["processed"] == 2 and report["already_done"] == 0
    assert report["redone"] == {"0": f"{STORE_NAME} was missing", "1": f"{STORE_NAME} was missing"}
    store = _store(ds)
    np.testing.assert_array_equal(store["processed"][:2], [1, 1])
    for c in small_processed["captures"]:
        assert float(np.abs(np.asarray(store["textures"][c], np.float32)).max()) > 0
    assert {c: r["chunks_sha256"] for c, r in processed_records(ds).items()} == before  # the same bytes again


def test_a_missing_or_altered_chunk_is_redone_and_said(small_processed, tmp_path, capsys):
    ds = _copy(small_processed, tmp_path / "ds")
    chunk_path(ds / STORE_NAME, "tiles", 0).unlink()
    altered = chunk_path(ds / STORE_NAME, "textures", 1)
    altered.write_bytes(altered.read_bytes()[:-1] + b"\0")
    code = main(["process", str(ds), "--workers", "1"])
    out = capsys.readouterr().out
    assert code == 0
    assert "processed 2, already done 0, failed 0" in out
    assert f"redone 1 the journal called done ({STORE_NAME} holds no tiles chunk for it): captures 0" in out
    assert f"redone 1 the journal called done (its textures chunk in {STORE_NAME} is not the one processed): " \
           "captures 1" in out
    code, report, _ = _process(capsys, str(ds))
    assert code == 0 and report["already_done"] == 2 and report["processed"] == 0 and report["redone"] == {}


def test_redo_processes_the_named_captures_again_and_a_failed_one_loses_its_flag(small_processed, tmp_path, capsys):
    ds = _copy(small_processed, tmp_path / "ds")
    code, report, _ = _process(capsys, str(ds), "--redo", "1")
    assert code == 0 and report["processed"] == 1 and report["already_done"] == 1
    assert report["redone"] == {"1": "--redo"}
    # A capture redone from a frame that no longer decodes: the failure is recorded, its
    # flag cleared and the manifest no longer lists it, though its old chunk is still there.
    frame = ds / "raw" / "capture-00000.dng"
    frame.write_bytes(b"not a raw" * 1000)
    code, report, _ = _process(capsys, str(ds), "--redo", "all")
    assert code == 1 and list(report["failed"]) == ["0"] and report["processed"] == 1
    np.testing.assert_array_equal(_store(ds)["processed"][:2], [0, 1])
    manifest = json.loads((ds / PROCESSING_MANIFEST).read_text())
    assert list(manifest["captures"]) == ["1"] and manifest["processed"] == 1


@pytest.mark.parametrize("value, message", [
    ("7-3", "'7-3': give a range as LOW-HIGH"), ("x", "'x' is not a capture index or range"),
])
def test_a_malformed_redo_is_refused_by_the_parser(small_processed, value, message, capsys):
    with pytest.raises(SystemExit):
        main(["process", str(small_processed["ds"]), "--redo", value])
    assert message in capsys.readouterr().err


def test_redo_of_a_capture_outside_the_plan_touches_nothing(small_processed, tmp_path, capsys):
    ds = _copy(small_processed, tmp_path / "ds")
    journal = (ds / PROCESSING_JOURNAL).read_bytes()
    code, report, err = _process(capsys, str(ds), "--redo", "0,500")
    assert code == 1 and report is None
    assert err.strip().splitlines() == ["btfrig process: error: --redo: capture 500 is not in the plan (captures 0-120)"]
    assert (ds / PROCESSING_JOURNAL).read_bytes() == journal


def test_a_store_of_another_size_names_the_options_not_deleting_it(small_processed, tmp_path, capsys):
    ds = _copy(small_processed, tmp_path / "ds")
    code, _, err = _process(capsys, str(ds), "--size", "256")
    assert code == 1
    assert "give --size 1024 to add to it, or --redo all to make it anew" in err
    assert "remove" not in err and "delet" not in err
    code, report, err = _process(capsys, str(ds), "--size", "256", "--redo", "all")
    assert code == 0 and report["processed"] == 2, err
    assert _store(ds)["textures"].shape == (121, 256, 256, 3)


def test_the_calibration_is_recorded_relative_to_the_dataset_and_found_after_a_copy(small_processed, tmp_path,
                                                                                   capsys):
    src = small_processed["ds"]
    attrs = _store(src).attrs["calibration"]
    assert attrs["directory"] == "../cal" and len(attrs["sha256"]) == 64
    assert json.loads((src / PROCESSING_MANIFEST).read_text())["calibration"]["directory"] == "../cal"
    moved = tmp_path / "elsewhere"
    shutil.copytree(small_processed["cal"], moved / "cal")
    ds = _copy(small_processed, moved / "ds")
    code, report, err = _process(capsys, str(ds))  # no --calibration: the one recorded, found from the dataset
    assert code == 0 and report["already_done"] == 2, err
    # A calibration changed since: a clear stop, not a silent reprocessing with it.
    colour = moved / "cal" / "colour.json"
    colour.write_text(colour.read_text().replace("\n", "\n ", 1))
    code, _, err = _process(capsys, str(ds))
    assert code == 1
    assert f"{moved / 'cal'}: not the calibration ds was last processed with" in err
    shutil.rmtree(moved / "cal")
    code, _, err = _process(capsys, str(ds))
    assert code == 1 and "at ../cal (from the dataset), which is not there; give --calibration DIR" in err
