"""Draw a plan's light and view directions on the hemisphere (for `btfrig plan --plot`)."""

from __future__ import annotations

import io
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; no display on the rig's host or in CI
import matplotlib.pyplot as plt  # noqa: E402

from btfrig.atomic_file import write_atomic  # noqa: E402
from btfrig.errors import BtfrigError  # noqa: E402
from btfrig.planning.plan_file import Plan  # noqa: E402

# Formats matplotlib's Agg canvas writes without extra libraries, by file suffix.
PLOT_FORMATS = ("png", "svg", "pdf")


def plot_format(path: str | Path) -> str:
    """The plot format the file's suffix asks for; a BtfrigError for any other suffix."""
    fmt = Path(path).suffix.lower().lstrip(".")
    if fmt not in PLOT_FORMATS:
        raise BtfrigError(f"plot file {path}: unsupported format {Path(path).suffix or '(no suffix)'!r}; "
                          f"use one of {', '.join('.' + f for f in PLOT_FORMATS)}")
    return fmt


def plot_plan(plan: Plan, path: str | Path) -> None:
    """Polar plots (radius θ, angle φ) of the distinct light and view directions, plus
    the shooting order of the views; shifted lights and unreachable pairs are marked.
    The format follows the file's suffix: .png, .svg or .pdf."""
    fmt = plot_format(path)
    fig = plt.figure(figsize=(13, 4.6))
    panels = [fig.add_subplot(1, 3, k, projection="polar") for k in (1, 2, 3)]
    plain = {(c.target.theta_i, c.target.phi_i) for c in plan.captures if c.action == "none"}
    shifted = {(c.target.theta_i, c.target.phi_i) for c in plan.captures if c.action == "shifted"}
    views = {(c.target.theta_o, c.target.phi_o) for c in plan.captures}
    lost = {(d.requested.theta_i, d.requested.phi_i) for d in plan.unreachable}
    ax = panels[0]
    if plain:
        ax.scatter([math.radians(p) for _, p in plain], [t for t, _ in plain], s=12, label="light")
    if shifted:
        ax.scatter([math.radians(p) for _, p in shifted], [t for t, _ in shifted], s=12, marker="x", color="tab:red", label="light, shifted off the lens")
    if lost:
        ax.scatter([math.radians(p) for _, p in lost], [t for t, _ in lost], s=30, facecolors="none", edgecolors="k", label="unreachable")
    ax.set_title(f"light: {len(plain)} directions, {len(shifted)} shifted off the lens", fontsize=9)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.08), fontsize=7, ncol=3)
    ax = panels[1]
    ax.scatter([math.radians(p) for _, p in views], [t for t, _ in views], s=12, color="tab:green")
    ax.set_title(f"view: {len(views)} directions", fontsize=9)
    ax = panels[2]
    ax.plot([math.radians(c.target.phi_o) for c in plan.captures], [c.target.theta_o for c in plan.captures], lw=0.4, color="tab:purple")
    ax.set_title("view along the shooting order", fontsize=9)
    for ax in panels:
        ax.set_ylim(0, 90)
        ax.set_yticks([15, 30, 45, 60, 75, 90])
        ax.tick_params(labelsize=7)
    fig.suptitle(
        f"{plan.scheme}: {len(plan.captures)} captures, policy {plan.policy}, motion {plan.motion_time_s / 60:.1f} min "
        f"(naive order {plan.naive_motion_time_s / 60:.1f} min)  (radius θ, angle φ)",
        fontsize=10,
        y=0.99,
    )
    fig.tight_layout(rect=(0, 0.04, 1, 0.93))
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=110)
    plt.close(fig)
    write_atomic(path, buf.getvalue(), parents=True)
