"""The rig file: the default loads, step arithmetic is exact, bad files say what and where."""

from __future__ import annotations

import hashlib
from fractions import Fraction
from pathlib import Path

import pytest

from btfrig.errors import ConfigError
from btfrig.rig import JOINT_NAMES, load_rig


def line_of(text: str, needle: str, after: str | None = None) -> int:
    """1-based line of the first `needle` (after the first `after`, if given)."""
    start = text.index(after) if after else 0
    return text[: text.index(needle, start)].count("\n") + 1


def broken(tmp_path: Path, text: str, old: str, new: str, after: str | None = None) -> Path:
    start = text.index(after) if after else 0
    at = text.index(old, start)
    path = tmp_path / "broken.yaml"
    path.write_text(text[:at] + new + text[at + len(old) :])
    return path


def test_default_rig_describes_the_thesis_rig(rig_path):
    rig = load_rig(rig_path)
    assert list(rig.joints) == list(JOINT_NAMES)
    assert rig.joints["S4"].gear.driven_teeth == 120 and rig.joints["S4"].gear.pinion_teeth == 9
    assert rig.joints["S3"].endstop is None
    assert [j.gcode_axis for j in rig.joints.values()] == ["X", "Y", "Z", "A"]
    assert rig.sha256 == hashlib.sha256(rig_path.read_bytes()).hexdigest()
    assert rig.path == rig_path
    assert load_rig().sha256 == rig.sha256  # the default path is this file, from any cwd


def test_steps_per_degree_is_the_exact_gear_ratio(rig_path):
    rig = load_rig(rig_path)
    assert rig.joints["S1"].steps_per_degree == Fraction(200 * 16, 360)
    # One pinion tooth = 3° of light = 200/9 full steps.
    s4 = rig.joints["S4"]
    assert s4.steps_per_degree == Fraction(3200, 27)
    assert Fraction(3) * s4.steps_per_degree == Fraction(200, 9) * 16


def test_wrong_type_names_file_key_and_line(tmp_path, rig_text):
    path = broken(tmp_path, rig_text, "pinion_teeth: 9}", "pinion_teeth: nine}")
    with pytest.raises(ConfigError) as err:
        load_rig(path)
    msg = str(err.value)
    assert f"{path}:{line_of(rig_text, 'pinion_teeth: 9')}:" in msg
    assert "joints.S4.gear.pinion_teeth" in msg and "nine" in msg


def test_quoted_number_is_a_wrong_type_not_a_silent_conversion(tmp_path, rig_text):
    path = broken(tmp_path, rig_text, "microsteps: 16", 'microsteps: "16"')
    with pytest.raises(ConfigError, match=r"joints\.S1\.microsteps"):
        load_rig(path)


def test_missing_key_names_the_key_and_its_parent_line(tmp_path, rig_text):
    path = broken(tmp_path, rig_text, "    backlash_deg: 0.20\n", "", after="  S4:")
    with pytest.raises(ConfigError) as err:
        load_rig(path)
    msg = str(err.value)
    assert "joints.S4.backlash_deg: missing key" in msg
    assert f"{path}:{line_of(rig_text, '  S4:')}:" in msg


def test_unknown_key_is_rejected_with_its_line(tmp_path, rig_text):
    path = broken(tmp_path, rig_text, "timing:\n  settle_s: 0.5", "timing:\n  settle_s: 0.5\n  setle_s: 0.4")
    with pytest.raises(ConfigError) as err:
        load_rig(path)
    msg = str(err.value)
    assert "timing.setle_s: unknown key" in msg
    assert f"{path}:{line_of(rig_text, 'settle_s: 0.5') + 1}:" in msg


def test_yaml_syntax_error_names_the_line(tmp_path, rig_text):
    path = broken(tmp_path, rig_text, "settle_s: 0.5", "settle_s: [0.5")
    with pytest.raises(ConfigError) as err:
        load_rig(path)
    msg = str(err.value)
    assert str(path) in msg and "YAML syntax error" in msg
    line = int(msg.split(f"{path}:")[1].split(":")[0])
    assert line >= line_of(rig_text, "settle_s: 0.5")


def test_a_key_given_twice_is_named_with_both_lines(tmp_path, rig_text):
    # PyYAML alone keeps the second value silently; in the rig file that would change S4's gear unseen.
    path = broken(tmp_path, rig_text, "    microsteps: 16\n", "    microsteps: 16\n    microsteps: 8\n", after="  S4:")
    with pytest.raises(ConfigError) as err:
        load_rig(path)
    first = line_of(rig_text, "microsteps: 16", after="  S4:")
    assert str(err.value) == (f"{path}:{first + 1}: YAML syntax error in rig file: "
                              f"duplicate key 'microsteps' (first given on line {first})")


def test_inconsistent_rig_is_rejected(tmp_path, rig_text):
    # An end-stop inside the soft travel would be hit by ordinary moves.
    path = broken(tmp_path, rig_text, "endstop: {min_deg: 8.0", "endstop: {min_deg: 12.0")
    with pytest.raises(ConfigError, match=r"joints\.S4: .*enclose travel_deg"):
        load_rig(path)
    # The light arm must turn about the axis the light model says.
    path = broken(tmp_path, rig_text, "arm_axis: [0, 1, 0]", "arm_axis: [1, 0, 0]")
    with pytest.raises(ConfigError, match=r"light\.arm_axis"):
        load_rig(path)
    # Travel must be an interval.
    path = broken(tmp_path, rig_text, "travel_deg: {min: -80.0, max: 80.0}", "travel_deg: {min: 80.0, max: -80.0}")
    with pytest.raises(ConfigError, match=r"joints\.S1\.travel_deg"):
        load_rig(path)


def test_missing_joint_and_missing_file(tmp_path, rig_text):
    path = broken(tmp_path, rig_text, "  S4:\n", "  S5:\n")
    with pytest.raises(ConfigError, match=r"joints: .*exactly S1, S2, S3, S4"):
        load_rig(path)
    with pytest.raises(ConfigError, match=r"nowhere\.yaml: cannot read rig file"):
        load_rig(tmp_path / "nowhere.yaml")
