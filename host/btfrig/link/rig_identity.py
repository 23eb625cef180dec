"""Which rig a board was built for, and the refusal when it is not this rig file's.

Most of the rig file reaches the firmware as settings the host pushes at connect (M350,
M730, M201, M203, M208, M731). A few facts are compiled in from the rig file the
firmware was built from (firmware/tools/gen_rig_defaults.py): each axis's DIR inversion,
whether it has switches, the side it homes to and the switches' polarity. The firmware
reports them as the last line of `M503` (docs/firmware-protocol.md):

    echo:; rig azari2017: X I0 H-1 L1 Y I0 H-1 L1 Z I0 H0 A I0 H-1 L1

per axis I = DIR inverted, H = home side (-1 min, 1 max, 0 no switch), L = switch active
low (only with a switch). A board whose report differs from the rig file is refused with
the rig file key that differs. The rig's name is reported and quoted in the refusal but
not compared: a variant of a rig file (another name, other speeds) runs on the same
board, because everything else it changes is pushed.
"""

from __future__ import annotations

from btfrig.errors import BtfrigError
from btfrig.firmware_facts import AXIS_LETTERS
from btfrig.rig import Joint, Rig

REPORT_PREFIX = "; rig "


class RigMismatchError(BtfrigError):
    """The board was built for a rig whose compiled-in wiring differs from the rig file's."""


def build_report(rig: Rig) -> str:
    """The `M503` line (after `echo:`) of a firmware built from this rig file."""
    parts = []
    for joint in sorted(rig.joints.values(), key=lambda j: AXIS_LETTERS.index(j.gcode_axis)):
        part = f"{joint.gcode_axis} I{int(joint.invert_direction)} H{_home_side(joint)}"
        if joint.endstop is not None:
            part += f" L{int(joint.endstop.active_low)}"
        parts.append(part)
    return f"{REPORT_PREFIX}{rig.name}: " + " ".join(parts)


def _home_side(joint: Joint) -> int:
    if joint.endstop is None:
        return 0
    return -1 if joint.endstop.home == "min" else 1


def parse_report(text: str) -> tuple[str, dict[str, dict[str, int]]]:
    """(rig name, {axis letter: {"I": .., "H": .., "L": ..}}) from the report line."""
    name, sep, fields = text.removeprefix(REPORT_PREFIX).rpartition(": ")
    if not sep:
        raise RigMismatchError(f"cannot read the firmware's rig report {text!r}")
    axes: dict[str, dict[str, int]] = {}
    current: dict[str, int] | None = None
    for word in fields.split():
        if len(word) == 1 and word.isalpha():
            current = axes.setdefault(word, {})
        elif current is not None and word[:1] in "IHL":
            try:
                current[word[0]] = int(word[1:])
            except ValueError:
                raise RigMismatchError(f"cannot read {word!r} in the firmware's rig report {text!r}") from None
    return name, axes


def _describe(letter: str, field: str, value: int | None) -> str:
    if value is None:
        return f"no {field} for {letter}"
    if field == "I":
        return f"{letter}'s direction {'inverted' if value else 'not inverted'}"
    if field == "H":
        return {0: f"{letter} without switches", -1: f"{letter} homing at min", 1: f"{letter} homing at max"}.get(
            value, f"{letter} homing side {value}")
    return f"{letter}'s switches active {'low' if value else 'high'}"


def check_rig_build(rig: Rig, m503_lines: list[str]) -> None:
    """Raise RigMismatchError unless the board's `M503` says it was built with this rig
    file's DIR inversion, switches, home sides and switch polarity; the message names the
    rig file key that differs."""
    reports = [line.removeprefix("echo:").strip() for line in m503_lines]
    report = next((r for r in reports if r.startswith(REPORT_PREFIX)), None)
    rebuild = f"build the firmware for this rig file: scripts/build-firmware.sh --rig {rig.path}"
    if report is None:
        raise RigMismatchError(f"rig file {rig.path}: the firmware's M503 does not say which rig it was built for "
                               f"(no '{REPORT_PREFIX.strip()}' line); {rebuild}")
    board_rig, board = parse_report(report)
    for joint_id, joint in rig.joints.items():
        letter = joint.gcode_axis
        got = board.get(letter, {})
        wanted = {"I": int(joint.invert_direction), "H": _home_side(joint)}
        keys = {"I": f"joints.{joint_id}.invert_direction",
                "H": f"joints.{joint_id}.endstop" + (".home" if joint.endstop and got.get("H") else "")}
        if joint.endstop is not None:
            wanted["L"] = int(joint.endstop.active_low)
            keys["L"] = f"joints.{joint_id}.endstop.active_low"
        for field, value in wanted.items():
            if got.get(field) != value:
                raise RigMismatchError(
                    f"rig file {rig.path}: {keys[field]} wants {_describe(letter, field, value)}, but the board "
                    f"was built for rig {board_rig!r} with {_describe(letter, field, got.get(field))} "
                    f"(M503: {report!r}); {rebuild}")
