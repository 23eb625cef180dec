"""Agreement of btfrig.iqm with HDR-VDP-3.0.7 and SaliencyToolbox 2.3 (docs/iqm.md).

Run from the repository root:  .venv/bin/python docs/figures/make_iqm_agreement.py

Reads the reference numbers in tests/data/iqm-peers/ (see its README), runs our `vdp`
and `saliency_maps` on the same images with the same viewing conditions, and writes
(each file atomically):

- docs/figures/iqm-agreement.png: our share of pixels with P > 0.75 against HDR-VDP-3's,
  per pair, and our saliency maps' correlation with the toolbox's, per image;
- the tables between the ``<!-- BEGIN iqm-agreement -->`` and ``<!-- END ... -->``
  markers of docs/iqm.md.
"""

from __future__ import annotations

import io
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))  # for tests.iqm_peers

from btfrig.atomic_file import write_atomic  # noqa: E402
from tests.iqm_peers import saliency_agreement, vdp_agreement, vdp_summary  # noqa: E402

FIGURE = REPO / "docs" / "figures" / "iqm-agreement.png"
PAGE = REPO / "docs" / "iqm.md"
BEGIN, END = "<!-- BEGIN iqm-agreement -->", "<!-- END iqm-agreement -->"
# Before this model (the Daly-style VDP and the earlier saliency), as measured on this set
BEFORE = {"mean_abs_p75": 0.32, "spearman_p75": 0.74, "median_map_r": 0.26, "saliency_r": 0.34, "hits": 4}
COLOURS = {"blur": "tab:blue", "jpeg": "tab:orange", "noise": "tab:green", "downup": "tab:red",
           "contrast": "tab:purple", "brightness": "tab:brown", "shift": "tab:pink", "identical": "tab:grey"}


def figure(vdp_rows, saliency_rows) -> bytes:
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.6), gridspec_kw={"width_ratios": [1.25, 1]})
    for row in vdp_rows:
        kind = "local" if row.mass_inside is not None else row.distortion
        left.scatter(row.theirs_p75, row.ours_p75, s=26, color=COLOURS.get(kind, "black"),
                     marker="s" if kind == "local" else "o", label=kind)
    left.plot([0, 1], [0, 1], color="grey", lw=0.8)
    left.fill_between([0, 1], [-0.05, 0.95], [0.05, 1.05], color="grey", alpha=0.12, lw=0)
    handles, labels = left.get_legend_handles_labels()
    unique = dict(zip(labels, handles))
    left.legend(unique.values(), unique.keys(), fontsize=7, loc="upper left")
    left.set_xlim(-0.02, 1.02)
    left.set_ylim(-0.02, 1.02)
    left.set_xlabel("HDR-VDP-3.0.7: share of pixels with P > 0.75", fontsize=9)
    left.set_ylabel("btfrig vdp: share with P > 0.75", fontsize=9)
    summary = vdp_summary(vdp_rows)
    left.set_title(f"VDP, 38 pairs: mean |Δ| {summary['mean_abs_p75']:.3f}, Spearman "
                   f"{summary['spearman_p75']:.2f}, median map r {summary['median_map_r']:.2f}", fontsize=9)
    names = [row.id.removeprefix("sal_") for row in saliency_rows]
    x = np.arange(len(saliency_rows))
    right.bar(x - 0.3, [row.map_r for row in saliency_rows], 0.2, label="saliency map")
    for offset, name in ((-0.1, "Color"), (0.1, "Intensities"), (0.3, "Orientations")):
        right.bar(x + offset, [row.conspicuity_r.get(name, np.nan) for row in saliency_rows], 0.2,
                  label=f"{name} conspicuity")
    right.set_xticks(x, names, rotation=60, fontsize=7, ha="right")
    right.set_ylim(0, 1.05)
    right.set_ylabel("Pearson r with SaliencyToolbox 2.3 (32×32)", fontsize=9)
    right.legend(fontsize=7, loc="lower left")
    right.set_title("saliency, 10 images", fontsize=9)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=90)
    plt.close(fig)
    return buffer.getvalue()


def tables(vdp_rows, saliency_rows) -> str:
    summary = vdp_summary(vdp_rows)
    hits = sum(row.first_distance <= 1 for row in saliency_rows)
    saliency_r = float(np.mean([row.map_r for row in saliency_rows]))
    lines = [
        "| figure | before | now | issue 13 target |",
        "|---|---|---|---|",
        f"| VDP: mean \\|share P > 0.75 − HDR-VDP-3's\\| over 38 pairs | {BEFORE['mean_abs_p75']:.2f} | "
        f"**{summary['mean_abs_p75']:.3f}** | ≤ 0.05 |",
        f"| VDP: Spearman rank correlation of those shares | {BEFORE['spearman_p75']:.2f} | "
        f"**{summary['spearman_p75']:.2f}** | ≥ 0.9 |",
        f"| VDP: Spearman of the mean P | – | {summary['spearman_mean_p']:.2f} | |",
        f"| VDP: median Pearson r of the 64×64 maps (37 pairs) | {BEFORE['median_map_r']:.2f} | "
        f"**{summary['median_map_r']:.2f}** | ≥ 0.7 |",
        f"| saliency: mean Pearson r of the 32×32 maps | {BEFORE['saliency_r']:.2f} | **{saliency_r:.3f}** | ≥ 0.8 |",
        f"| saliency: first fixation within one cell of the toolbox's | {BEFORE['hits']} of 10 | **{hits} of 10** | "
        "≥ 8 of 10 |",
        "",
        "| pair | HDR-VDP-3 share P > 0.75 | ours | HDR-VDP-3 mean P | ours | map r | our mass in the square "
        "(within 8 px) |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in vdp_rows:
        inside = "" if row.mass_inside is None else f"{row.mass_inside:.2f} ({row.mass_near:.2f})"
        r = "–" if np.isnan(row.map_r) else f"{row.map_r:.2f}"
        lines.append(f"| `{row.id}` | {row.theirs_p75:.3f} | {row.ours_p75:.3f} | {row.theirs_mean:.3f} | "
                     f"{row.ours_mean:.3f} | {r} | {inside} |")
    lines += ["", "| image | map r | colour r | intensity r | orientation r | first fixation (cell): ours | "
              "toolbox |", "|---|---|---|---|---|---|---|"]
    for row in saliency_rows:
        colour = row.conspicuity_r.get("Color")
        lines.append(f"| `{row.id}` | {row.map_r:.3f} | {'–' if colour is None else f'{colour:.3f}'} | "
                     f"{row.conspicuity_r['Intensities']:.3f} | {row.conspicuity_r['Orientations']:.3f} | "
                     f"{row.ours_first} | {row.theirs_first} |")
    return "\n".join(lines)


def main() -> None:
    vdp_rows = vdp_agreement()
    saliency_rows = saliency_agreement()
    write_atomic(FIGURE, figure(vdp_rows, saliency_rows))
    print("wrote", FIGURE)
    text = PAGE.read_text()
    if BEGIN not in text or END not in text:
        raise SystemExit(f"{PAGE}: the markers {BEGIN} and {END} are missing")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    write_atomic(PAGE, (head + BEGIN + "\n" + tables(vdp_rows, saliency_rows) + "\n" + END + tail).encode())
    print("wrote", PAGE)


if __name__ == "__main__":
    main()
