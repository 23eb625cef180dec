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
