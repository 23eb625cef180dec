#!/usr/bin/env python3
"""Draw docs/wiring.svg, the rig's wiring, from the pin definitions in firmware/facts.yaml.

The figure reads the same pin map that firmware/tools/gen_facts.py turns into the
firmware's hw/pins.h (and the harness's and the twin's copies), so it cannot drift from
the firmware: change a pin there and both the firmware and the figure follow.
"""

from __future__ import annotations

import importlib.util
import io
import re
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
matplotlib.rcParams["svg.hashsalt"] = "btfrig-wiring"  # the same pins give the same file
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import FancyBboxPatch  # noqa: E402

from btfrig.atomic_file import write_atomic  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
FACTS = REPO / "firmware" / "facts.yaml"
OUT = REPO / "docs" / "wiring.svg"


def _gen_facts():
    spec = importlib.util.spec_from_file_location("btfrig_gen_facts", Path(__file__).with_name("gen_facts.py"))
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while it loads
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    return module


def read_pin_map(path: Path = FACTS) -> dict:
    """Joint rows (joint, axis, socket, step, dir, en, switches) and the IR and light pins."""
    gen = _gen_facts()
    facts = gen.load(path)
    rows = []
    for joint, w in facts["wiring"].items():
        socket = w["socket"]
        sw = facts["pins"]["switches"].get(socket)
        switches = "none"
        if sw:
            switches = (f"{sw['connector']}_MIN {gen.switch_of(facts, socket, 'min').label}, "
                        f"{sw['connector']}_MAX {gen.switch_of(facts, socket, 'max').label}")
        rows.append(dict(joint=joint, axis=w["axis"], socket=socket, switches=switches,
                         **{r: gen.pin_of(facts, socket, r).label for r in ("step", "dir", "en")}))
    ir = gen.parse_pin(facts["pins"]["ir"]["pin"], "pins.ir.pin")
    light = gen.parse_pin(facts["pins"]["light"]["pin"], "pins.light.pin")
    return {"joints": rows, "ir": ir.label, "ir_note": facts["pins"]["ir"]["note"],
            "ir_carrier_khz": facts["ir_shutter"]["carrier_hz"] / 1000, "light": light.label,
            "light_arduino": f"D{light.arduino}"}


def box(ax, x, y, w, h, text, color):
    ax.add_patch(FancyBboxPatch((x, y), w, h, boxstyle="round,pad=0.02", fc=color, ec="black", lw=1))
    ax.text(x + w / 2, y + h / 2, text, ha="center", va="center", fontsize=8)


def draw(pin_map: dict, out: Path) -> None:
    rows = pin_map["joints"]
    names = {"S1": "S1 sample tilt x\nSM42051", "S2": "S2 sample tilt y\nSM42051",
             "S3": "S3 turntable\nE7126-0140", "S4": "S4 light arm\nE7126-0140 + 9:120 gear"}
    fig, ax = plt.subplots(figsize=(11, 7.5))
    ax.set_xlim(0, 11.5)
    ax.set_ylim(0, 7.5)
    ax.axis("off")
    box(ax, 0.3, 0.5, 3.0, 6.5, "Arduino Mega 2560\n+ RAMPS 1.4\n(ATmega2560, 16 MHz)\n\nUSB serial 115200\n(UART0)", "#dde8f5")
    for k, r in enumerate(rows):
        y = 6.5 - k * 1.3
        box(ax, 5.6, y - 0.35, 1.4, 0.7, f"A4988\nsocket {r['socket']}", "#f5ecd9")
        box(ax, 7.6, y - 0.35, 3.4, 0.7, names[r["joint"]] + f"  (axis {r['axis']})", "#e6f2e1")
        ax.annotate("", xy=(5.6, y), xytext=(3.3, y), arrowprops=dict(arrowstyle="->"))
        ax.text(3.4, y + 0.08, f"STEP {r['step']}  DIR {r['dir']}  EN {r['en']}", fontsize=6.5, va="bottom")
        ax.plot([7.0, 7.6], [y, y], color="black", lw=1)
        if r["switches"] != "none":
            ax.text(7.6, y - 0.5, "end-stops " + r["switches"], fontsize=6.5, va="top", color="#7a2d00")
    box(ax, 5.6, 0.45, 1.4, 0.55, "IR LED\n(servo header)", "#f6dede")
    ax.annotate("", xy=(5.6, 0.72), xytext=(3.3, 0.72), arrowprops=dict(arrowstyle="->"))
    ax.text(3.4, 0.8, f"{pin_map['ir']} {pin_map['ir_note'].split(':')[0]}: {pin_map['ir_carrier_khz']:g} kHz carrier",
            fontsize=6.5, va="bottom")
    ax.text(7.6, 0.72, "Nikon D750 (ML-L3 frame)", fontsize=7, va="center")
    box(ax, 5.6, 1.25, 1.4, 0.5, f"MOSFET {pin_map['light_arduino']}", "#f6dede")
    ax.annotate("", xy=(5.6, 1.5), xytext=(3.3, 1.5), arrowprops=dict(arrowstyle="->"))
    ax.text(3.4, 1.58, f"{pin_map['light']}: light on/off (M355)", fontsize=6.5, va="bottom")
    ax.text(7.6, 1.5, "LED light (12 V, RAMPS 5 A rail)", fontsize=7, va="center")
    ax.set_title("btfrig wiring (generated from the pin map in firmware/facts.yaml)", fontsize=10)
    svg = io.BytesIO()
    fig.savefig(svg, format="svg", bbox_inches="tight", metadata={"Date": None})
    plt.close(fig)
    write_atomic(out, stable_clip_ids(svg.getvalue()))  # temp name, fsync, rename: never half a figure


_CLIP_ID = re.compile(rb'(?<=id=")p[0-9a-f]{10}(?=")|(?<=url\(#)p[0-9a-f]{10}(?=\))')


def stable_clip_ids(svg: bytes) -> bytes:
    """Clip-path ids renamed clip0, clip1, ... in order of first appearance.

    matplotlib names a clip path by hashing the salt with the clip path object's id(),
    a memory address, so the same pins drew other ids in another process (the figure
    matched docs/wiring.svg alone and not in the middle of the whole test suite).
    """
    names: dict[bytes, bytes] = {}
    return _CLIP_ID.sub(lambda m: names.setdefault(m.group(0), b"clip%d" % len(names)), svg)


def main() -> int:
    draw(read_pin_map(FACTS), OUT)
    return 0


if __name__ == "__main__":
    sys.exit(main())
