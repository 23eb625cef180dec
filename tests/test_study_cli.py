"""`btfrig study` at the command line: its bad input is one line on stderr, exit 1, and
nothing written (docs/study.md, "Bad input")."""

from __future__ import annotations

import pytest

from btfrig.cli import main

from tests.study_truth import write_dataset


@pytest.fixture(scope="module")
def prescan(tmp_path_factory):
    return write_dataset(tmp_path_factory.mktemp("cli") / "prescan", size=32)


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.startswith("btfrig study: error: ") and "\n" not in err and "Traceback" not in err, err
    return err


def test_a_dataset_with_unprocessed_captures(tmp_path, capsys):
    dataset = write_dataset(tmp_path / "half", "filipA:filipA", size=16, processed=False)
    assert main(["study", str(dataset), "--out", str(tmp_path / "report")]) == 1
    err = one_line_error(capsys)
    assert "1 of 121 captures are unprocessed" in err and "btfrig process" in err
    assert not (tmp_path / "report").exists()


@pytest.mark.parametrize("scene_yaml, said", [
    ("camera: [0, 0, 4]\nlook_at: [10, 0, 4]\n", "the image's centre misses the sphere"),  # the renderer's
    ("camera: [0, 0, 4]\nlook_at: [10, 0, 4]\ntexture_scale: 100\n", "no pixel sees the sphere"),
    ("camera: [0, 0, 400]\n", "the scene misses the sample: 0.0"),  # a speck in the frame
])
def test_a_scene_that_misses_the_sample(prescan, tmp_path, capsys, scene_yaml, said):
    scene = tmp_path / "away.yaml"
    scene.write_text("resolution: [384, 256]\n" + scene_yaml)
    assert main(["study", str(prescan), "--scene", str(scene), "--out", str(tmp_path / "report")]) == 1
    assert said in one_line_error(capsys)
    assert not (tmp_path / "report").exists()


def test_a_report_folder_that_exists(prescan, tmp_path, capsys):
    (tmp_path / "report").mkdir()
    assert main(["study", str(prescan), "--out", str(tmp_path / "report")]) == 1
    assert "exists" in one_line_error(capsys)
    assert list((tmp_path / "report").iterdir()) == []


@pytest.mark.parametrize("value", ["0", "1.5", "-0.1"])
def test_a_threshold_that_is_no_fraction(prescan, tmp_path, capsys, value):
    assert main(["study", str(prescan), "--threshold", value, "--out", str(tmp_path / "report")]) == 1
    assert "a fraction between 0 and 1" in one_line_error(capsys)
    assert not (tmp_path / "report").exists()


def test_a_scene_file_with_a_bad_key(prescan, tmp_path, capsys):
    scene = tmp_path / "bad.yaml"
    scene.write_text("resolution: [384, 256]\nfov_deg: 200\n")
    assert main(["study", str(prescan), "--scene", str(scene), "--out", str(tmp_path / "report")]) == 1
    assert "fov_deg" in one_line_error(capsys)
    assert not (tmp_path / "report").exists()
