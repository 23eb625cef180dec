"""Hostile files are refused in one line naming file, key and line, in bounded memory and time.

The cases of issue 9 ("Bad input"): YAML alias bombs and self-references, numbers too
big, infinite or of the wrong type in the rig file, a scheme that would generate a
hundred million directions, a plan whose steps are absurd or beyond travel. (`sim serve`
with a file that is not an AVR ELF is in test_sim_serve.py.)
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from btfrig.errors import ConfigError
from btfrig.planning.plan_file import load_plan, save_plan
from btfrig.planning.planner import build_plan
from btfrig.planning.schemes import load_scheme_file, product
from btfrig.rig import load_rig


def line_of(text: str, needle: str, after: str | None = None) -> int:
    start = text.index(after) if after else 0
    return text[: text.index(needle, start)].count("\n") + 1


def refused(load, path: Path) -> str:
    """The ConfigError's message, checked to be one line naming the file."""
    with pytest.raises(ConfigError) as err:
        load(path)
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(str(path)), msg
    return msg


def edited_rig(tmp_path: Path, text: str, old: str, new: str, *, after: str | None = None) -> tuple[Path, int]:
    start = text.index(after) if after else 0
    at = text.index(old, start)
    out = text[:at] + new + text[at + len(old):]
    path = tmp_path / "rig.yaml"
    path.write_text(out)
    return path, out[:at].count("\n") + 1


# --- YAML anchors and aliases ---------------------------------------------------------

BILLION_LAUGHS = textwrap.dedent("""\
    name: &a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]
    b: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a, *a]
    c: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b, *b]
    d: &d [*c, *c, *c, *c, *c, *c, *c, *c, *c, *c]
    e: &e [*d, *d, *d, *d, *d, *d, *d, *d, *d, *d]
    f: &f [*e, *e, *e, *e, *e, *e, *e, *e, *e, *e]
    g: &g [*f, *f, *f, *f, *f, *f, *f, *f, *f, *f]
    h: &h [*g, *g, *g, *g, *g, *g, *g, *g, *g, *g]
    i: &i [*h, *h, *h, *h, *h, *h, *h, *h, *h, *h]
    description: [*i, *i, *i, *i, *i, *i, *i, *i, *i, *i]
    """)


def test_a_billion_laughs_rig_file_is_refused_before_it_expands(tmp_path: Path) -> None:
    # 10^10 strings if expanded. Loaded in a child process capped at 1 GiB of address
    # space and 60 s, so a regression fails this test instead of taking the machine.
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text(BILLION_LAUGHS)
    code = textwrap.dedent(f"""
        import resource, sys
        resource.setrlimit(resource.RLIMIT_AS, (1 << 30, 1 << 30))
        from btfrig.errors import ConfigError
        from btfrig.rig import load_rig
        try:
            load_rig({str(bomb)!r})
        except ConfigError as e:
            print(e)
            sys.exit(3)
        """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 3, done.stderr[-2000:]
    assert done.stdout == f"{bomb}:1: name: YAML anchor &a refused in rig file: hand-written files may not use " \
                          "anchors or aliases; write the value out\n"


def test_a_self_referencing_alias_is_refused_with_its_key_and_line(tmp_path: Path) -> None:
    scheme = tmp_path / "loop.yaml"
    scheme.write_text("name: loop\nrings:\n  - &ring {theta: 30, phi_count: [*ring]}\n")
    msg = refused(load_scheme_file, scheme)
    assert msg.startswith(f"{scheme}:3: rings[0]: YAML anchor &ring refused in scheme file")


def test_an_alias_to_a_value_given_elsewhere_is_refused_too(tmp_path: Path, rig_text: str) -> None:
    # Harmless here, but a rig file is read by people: every value is written out.
    path, line = edited_rig(tmp_path, rig_text, "max_speed_deg_s: 40.0", "max_speed_deg_s: &fast 40.0", after="  S1:")
    assert refused(load_rig, path).startswith(f"{path}:{line}: joints.S1.max_speed_deg_s: YAML anchor &fast refused")


def test_a_huge_hand_written_file_is_refused_before_parsing(tmp_path: Path, rig_text: str) -> None:
    path = tmp_path / "rig.yaml"
    path.write_text(rig_text + "#" * (2 << 20) + "\n")
    assert refused(load_rig, path) == f"{path}: rig file is larger than 1048576 bytes: refused"


# --- rig file numbers -------------------------------------------------------------------

@pytest.mark.parametrize(("old", "new", "key", "what"), [
    ("driven_teeth: 120", "driven_teeth: 100000000000000000000000", "joints.S4.gear.driven_teeth",
     "less than or equal to 1000"),
    ("max_accel_deg_s2: 30.0", "max_accel_deg_s2: .inf", "joints.S4.max_accel_deg_s2", "finite number"),
    ("max_accel_deg_s2: 30.0", "max_accel_deg_s2: .nan", "joints.S4.max_accel_deg_s2", "finite number"),
    ("microsteps: 16", "microsteps: true", "joints.S4.microsteps", "valid integer"),
    ("microsteps: 16", "microsteps: 12", "joints.S4.microsteps", "must be one of 1, 2, 4, 8, 16"),
    ("full_steps_per_rev: 200", "full_steps_per_rev: 1000000", "joints.S4.full_steps_per_rev",
     "less than or equal to 10000"),
    ("max_speed_deg_s: 15.0", "max_speed_deg_s: 1.0e+9", "joints.S4.max_speed_deg_s", "less than or equal to 2000"),
    ("backlash_deg: 0.20", "backlash_deg: 45.0", "joints.S4.backlash_deg", "less than or equal to 10"),
    ("travel_deg: {min: 10.0, max: 160.0}", "travel_deg: {min: 10.0, max: 1.0e+30}", "joints.S4.travel_deg.max",
     "less than or equal to 2000"),
])
def test_rig_numbers_out_of_bounds_name_file_key_and_line(tmp_path, rig_text, old, new, key, what) -> None:
    path, line = edited_rig(tmp_path, rig_text, old, new, after="  S4:")
    msg = refused(load_rig, path)
    assert msg.startswith(f"{path}:{line}: {key}: ") and what in msg, msg


def test_a_gear_the_firmware_cannot_count_is_refused(tmp_path: Path, rig_text: str) -> None:
    # Each number in range, their product not: 10000 × 256 × 1000 / 360 microsteps per degree.
    head, s4 = rig_text.split("\n  S4:\n", 1)
    for old, new in (("full_steps_per_rev: 200", "full_steps_per_rev: 10000"), ("microsteps: 16", "microsteps: 256"),
                     ("gear: {driven_teeth: 120, pinion_teeth: 9}", "gear: {driven_teeth: 1000, pinion_teeth: 1}")):
        assert old in s4
        s4 = s4.replace(old, new, 1)
    text = head + "\n  S4:\n" + s4
    path = tmp_path / "rig.yaml"
    path.write_text(text)
    msg = refused(load_rig, path)
    assert f"{path}:{line_of(text, 'S4:', after='joints:')}: joints.S4: " in msg
    assert "microsteps per degree; the firmware takes 1e-06 to 4000" in msg


# --- sampling schemes -----------------------------------------------------------------

def test_a_scheme_of_a_hundred_million_directions_is_refused_before_generating_them(tmp_path: Path) -> None:
    path = tmp_path / "dense.yaml"
    path.write_text("name: dense\nrings:\n  - {theta: 45, phi_count: 100000000}\n")
    msg = refused(load_scheme_file, path)
    assert msg.startswith(f"{path}:3: rings[0].phi_count: Input should be less than or equal to 1000")
    path.write_text("name: dense\nrings:\n" + "".join(f"  - {{theta: {t}, phi_count: 600}}\n" for t in (30, 60)))
    assert refused(load_scheme_file, path).startswith(f"{path}:2: rings: Value error, the rings give 1200 directions")


def test_a_product_beyond_the_plan_bound_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "big.yaml"
    path.write_text("name: big\nrings:\n  - {theta: 30, phi_count: 400}\n")
    with pytest.raises(ConfigError, match=r"400 light × 400 view directions = 160000 pairs; a plan takes at most 100000"):
        product(f"{path}:{path}")


# --- plans -----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def small_plan(rig_path: Path):
    return build_plan(load_rig(rig_path), "filipA:filipA")


def test_a_plan_with_absurd_steps_is_refused_by_load_plan(tmp_path: Path, small_plan) -> None:
    path = tmp_path / "plan.yaml"
    save_plan(small_plan, path)
    text = path.read_text()
    s4 = small_plan.captures[2].steps["S4"]
    needle = f'"S4": {s4}}}'
    at = text.index(needle, text.index('"index": 2,'))
    bad = text[:at] + '"S4": 1e30}' + text[at + len(needle):]
    path.write_text(bad)
    msg = refused(load_plan, path)
    assert msg.startswith(f"{path}:{bad[:at].count(chr(10)) + 1}: captures[2].steps.S4: Input should be a valid integer")


def test_a_plan_beyond_travel_is_refused_by_check_rig(tmp_path: Path, rig_path: Path, small_plan) -> None:
    rig = load_rig(rig_path)
    plan = small_plan.model_copy(deep=True)
    plan.captures[5].steps["S1"] = 5000  # 562.5°, travel ends at 80°
    path = tmp_path / "plan.yaml"
    save_plan(plan, path)  # restamped: the identity matches, the content is still wrong for this rig
    loaded = load_plan(path)
    with pytest.raises(ConfigError) as err:
        loaded.check_rig(rig)
    text = path.read_text()
    line = line_of(text, '"S1": 5000', after='"index": 5,')
    assert str(err.value).startswith(f"{path}:{line}: captures[5].steps.S1: 5000 steps is outside the joint's "
                                     "target range [-710, 711]")
    # The G-code writer is never reached with such a plan; the in-memory plan says where too.
    with pytest.raises(ConfigError, match=r"^plan: captures\[5\]\.steps\.S1: 5000 steps"):
        plan.check_rig(rig)
    small_plan.check_rig(rig)  # and a good plan passes


def test_a_plan_with_a_non_finite_time_is_refused(tmp_path: Path, small_plan) -> None:
    path = tmp_path / "plan.yaml"
    save_plan(small_plan, path)
    data = json.loads(path.read_text())
    text = path.read_text().replace(f'"motion_time_s": {data["motion_time_s"]!r}', '"motion_time_s": Infinity', 1)
    assert "Infinity" in text
    path.write_text(text)
    assert refused(load_plan, path).startswith(f"{path}:{line_of(text, 'motion_time_s')}: motion_time_s: "
                                               "Input should be a finite number")
