"""Shared fixtures: paths to the default rig file and to built artefacts."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DEFAULT_RIG = REPO / "calibration" / "rigs" / "azari2017.yaml"
FIRMWARE_ELF = REPO / "build" / "firmware.elf"


@pytest.fixture(scope="session")
def repo() -> Path:
    return REPO


@pytest.fixture(scope="session")
def rig_path() -> Path:
    return DEFAULT_RIG


@pytest.fixture(scope="session")
def rig_text() -> str:
    """The default rig file's text, for tests that write a changed copy."""
    return DEFAULT_RIG.read_text()


@pytest.fixture(scope="session")
def firmware_elf() -> Path:
    """The real firmware ELF. `make test` builds it first; a missing one is a failure."""
    if not FIRMWARE_ELF.exists():
        pytest.fail(f"{FIRMWARE_ELF} is missing: run `make firmware` first", pytrace=False)
    return FIRMWARE_ELF


@pytest.fixture(scope="session")
def small_processed(tmp_path_factory) -> dict:
    """A calibration and a processed two-capture filipA dataset (synthetic camera at a
    quarter of its size), shared by the processing store and cluster tests. Copy the
    dataset before changing it."""
    from btfrig.processing.pipeline import process_dataset

    from .processing_sim import make_calibration, make_dataset, make_plan

    root = tmp_path_factory.mktemp("small-processed")
    cal = make_calibration(root / "cal", downscale=4, charuco_views=6)
    plan = make_plan(root)
    ds = make_dataset(root / "ds", plan, captures=[0, 1], downscale=4)
    summary = process_dataset(ds.root, cal, workers=1)
    assert sorted(summary.processed) == [0, 1] and not summary.failed, summary
    return {"root": root, "cal": cal, "plan": plan, "ds": ds.root, "captures": [0, 1]}
