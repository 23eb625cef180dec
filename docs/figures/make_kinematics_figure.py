"""Regenerate docs/figures/kinematics.png (the frames and angles of docs/kinematics.md).

Run from anywhere: `.venv/bin/python docs/figures/make_kinematics_figure.py`.
Drawn with btfrig's own kinematics, so the figure shows what the code does.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from btfrig.atomic_file import write_atomic  # noqa: E402
from btfrig.planning import kinematics as k  # noqa: E402
from btfrig.rig import load_rig  # noqa: E402

OUT = Path(__file__).resolve().parent / "kinematics.png"
# The pose that shows the sample lit from (θi, φi) = (50°, 40°) and seen from (35°, 210°).
LIGHT, VIEW = (50.0, 40.0), (35.0, 210.0)


def arrow(ax, v, color, label, scale=1.0, lw=2.0):
    v = np.asarray(v) * scale
    ax.quiver(0, 0, 0, *v, color=color, lw=lw, arrow_length_ratio=0.08)
    ax.text(*(v * 1.08), label, color=color, fontsize=9)


def world_panel(ax, rig, pose):
    ax.set_title("world frame: " + ", ".join(f"{n}={v:.1f}°" for n, v in pose.items()) + " (S4 = α)", fontsize=9)
    for v, name in ((np.eye(3)[0], "X"), (np.eye(3)[1], "Y"), (np.eye(3)[2], "Z")):
        arrow(ax, v, "0.6", name, 1.25, 1.0)
    cam = k.camera_direction_world(rig)
    arrow(ax, cam, "tab:blue", "camera c", 1.0)
    # The light arm's reachable arc and the lens clearance.
    lo, hi = rig.joints["S4"].travel_deg.min, rig.joints["S4"].travel_deg.max
    arc = np.array([k.light_direction_world(rig, a) for a in np.linspace(lo, hi, 80)])
    ax.plot(*arc.T, color="tab:orange", lw=1, ls="--")
    ax.text(*(arc[-1] * 1.05), f"arm travel {lo:.0f}°..{hi:.0f}°", color="tab:orange", fontsize=8)
    clear = np.array([k.light_direction_world(rig, a) for a in np.linspace(0, rig.light.min_separation_deg, 10)])
    ax.plot(*clear.T, color="tab:red", lw=3)
    ax.text(0.25, 0, 1.05, f"lens clearance: α ≥ {rig.light.min_separation_deg:.0f}°", color="tab:red", fontsize=8)
    arrow(ax, k.light_direction_world(rig, pose["S4"]), "tab:orange", "lamp l(α)")
    # The sample plate and its own axes, turned by R = Rx(S1)·Ry(S2)·Rz(S3).
    r = k.sample_rotation(rig, pose)
    corners = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0], [-1, -1, 0]]) * 0.35
    ax.plot(*(corners @ r.T).T, color="k", lw=1.5)
    arrow(ax, r[:, 0], "tab:green", "sample x", 0.55, 1.5)
    arrow(ax, r[:, 1], "tab:olive", "sample y", 0.55, 1.5)
    arrow(ax, r[:, 2], "k", "normal n", 0.8, 1.5)
    ax.set_xlim(-1, 1), ax.set_ylim(-1, 1), ax.set_zlim(-0.3, 1.2)
    ax.view_init(elev=18, azim=-60)
    ax.set_axis_off()


def sample_panel(ax, rig, pose):
    wi, wo = k.forward(rig, pose)
    ti, pi = k.angles(wi)
    to, po = k.angles(wo)
    ax.set_title(f"sample frame: ωo = Rᵀc (θo={to:.1f}°, φo={po:.1f}°),\nωi = Rᵀl(α) (θi={ti:.1f}°, φi={pi:.1f}°)", fontsize=9)
    t = np.linspace(0, 2 * math.pi, 100)
    ax.plot(np.cos(t), np.sin(t), 0 * t, color="0.7", lw=0.8)
    for v, name in ((np.eye(3)[0], "x (φ=0)"), (np.eye(3)[1], "y (φ=90°)"), (np.eye(3)[2], "n (θ=0)")):
        arrow(ax, v, "0.5", name, 1.15, 1.0)
    for w, color, name, theta, phi in ((wi, "tab:orange", "ωi light", ti, pi), (wo, "tab:blue", "ωo view", to, po)):
        arrow(ax, w, color, name)
        foot = np.array([w[0], w[1], 0.0])
        ax.plot(*np.stack([w, foot]).T, color=color, lw=0.6, ls=":")
        ax.plot(*np.stack([np.zeros(3), foot]).T, color=color, lw=0.6, ls=":")
        # θ from the normal, φ counter-clockwise from +x
        a = np.linspace(0, math.radians(theta), 20)
        u = np.array([math.cos(math.radians(phi)), math.sin(math.radians(phi)), 0])
        ax.plot(*(0.3 * (np.outer(np.sin(a), u) + np.outer(np.cos(a), [0, 0, 1]))).T, color=color, lw=1)
        b = np.linspace(0, math.radians(phi), 30)
        ax.plot(0.2 * np.cos(b), 0.2 * np.sin(b), 0 * b, color=color, lw=1)
    ax.set_xlim(-1, 1), ax.set_ylim(-1, 1), ax.set_zlim(-0.2, 1.1)
    ax.view_init(elev=25, azim=-55)
    ax.set_axis_off()


def main() -> None:
    rig = load_rig()
    fig = plt.figure(figsize=(11, 5.2))
    pose = k.inverse(rig, k.direction(*LIGHT), k.direction(*VIEW))
    world_panel(fig.add_subplot(1, 2, 1, projection="3d"), rig, pose)
    sample_panel(fig.add_subplot(1, 2, 2, projection="3d"), rig, pose)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    write_atomic(OUT, buffer.getvalue())  # a reader of docs/ never sees half a figure
    print(OUT)


if __name__ == "__main__":
    main()
