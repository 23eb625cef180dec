"""Make the example figures of docs/iqm.md for vdp, vdm, saliency and vabiqm.

Run from the repository root:  .venv/bin/python docs/figures/make_iqm_figures.py

Inputs are scikit-image's bundled sample images (``coffee.png``, ``brick.png``: shipped in
the wheel, nothing is downloaded) and the synthetic stimuli of btfrig.iqm.stimuli. The
distortion is the thesis's: a texture whose resolution is reduced (down-sampled 4x and
interpolated back, as Cord-256 against Cord-64 in Azari 2018, chapters 4 and 6).
"""

from __future__ import annotations

import io
from pathlib import Path

import cv2
import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import skimage.data  # noqa: E402

from btfrig.iqm import saliency, vabiqm, vdm, vdp  # noqa: E402
from btfrig.atomic_file import write_atomic  # noqa: E402
from btfrig.iqm.csf import threshold_contrast  # noqa: E402
from btfrig.iqm.display import ViewingConditions  # noqa: E402
from btfrig.iqm.stimuli import BACKGROUND_CD_M2, gabor_pair, red_among_green, tilted_among_vertical  # noqa: E402

HERE = Path(__file__).resolve().parent
UNIT = ViewingConditions(data_range=1.0)


def reduced_resolution(image: np.ndarray, factor: int) -> np.ndarray:
    """The image at 1/factor of its resolution, interpolated back to its size."""
    h, w = image.shape[:2]
    small = cv2.resize(image, (w // factor, h // factor), interpolation=cv2.INTER_AREA)
    return cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)


def scene_pair() -> tuple[np.ndarray, np.ndarray]:
    """Coffee cup (RGB 400x600); the test has its right half at 1/4 resolution."""
    reference = skimage.data.coffee()
    test = reference.copy()
    half = reference.shape[1] // 2
    test[:, half:] = reduced_resolution(reference, 4)[:, half:]
    return reference, test


def texture_pair() -> tuple[np.ndarray, np.ndarray]:
    """Brick texture (grey 512x512) against the same at 1/2 resolution."""
    reference = skimage.data.brick()
    return reference, reduced_resolution(reference, 2)


def panel(ax, image, title, *, cmap=None, vmin=None, vmax=None, colourbar_label=None):
    shown = ax.imshow(image, cmap=cmap, vmin=vmin, vmax=vmax, interpolation="nearest")
    ax.set_title(title, fontsize=9)
    ax.set_axis_off()
    if colourbar_label:
        bar = plt.colorbar(shown, ax=ax, fraction=0.046, pad=0.02)
        bar.set_label(colourbar_label, fontsize=8)
        bar.ax.tick_params(labelsize=7)


def save(fig, name: str) -> None:
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=90)
    plt.close(fig)
    write_atomic(HERE / name, buffer.getvalue())
    print("wrote", HERE / name)


def figure_vdp() -> None:
    fig, axes = plt.subplots(2, 3, figsize=(12, 6.4))
    for row, (reference, test, label) in enumerate([
        (*scene_pair(), "right half at 1/4 resolution"),
        (*texture_pair(), "whole texture at 1/2 resolution"),
    ]):
        result = vdp(reference, test)
        grey = "gray" if reference.ndim == 2 else None
        panel(axes[row, 0], reference, "reference", cmap=grey)
        panel(axes[row, 1], test, f"test: {label}", cmap=grey)
        panel(axes[row, 2], result.probability_map,
              f"vdp: P>0.75 on {result.p75_share:.0%}, P>0.95 on {result.p95_share:.0%}",
              cmap="viridis", vmin=0, vmax=1, colourbar_label="detection probability")
    save(fig, "iqm-vdp.png")


def figure_vdp_calibration() -> None:
    fig, ax = plt.subplots(figsize=(6, 4))
    ratios = np.array([0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 3.0])
    for frequency in (2.0, 4.0, 8.0, 16.0):
        threshold = float(threshold_contrast(frequency, BACKGROUND_CD_M2))
        values = []
        for ratio in ratios:
            reference, test = gabor_pair(frequency, ratio * threshold, size=384)
            values.append(float(vdp(reference, test, viewing=UNIT, model="daly").probability_map.max()))
        ax.plot(ratios, values, marker="o", label=f"{frequency:g} cycles/degree")
    ax.axhline(0.5, color="grey", lw=0.8, ls="--")
    ax.axvline(1.0, color="grey", lw=0.8, ls="--")
    ax.set_xscale("log")
    ax.set_xticks(ratios, [f"{r:g}" for r in ratios])
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_xlabel("Gabor contrast / the model's CSF threshold 1/S(f, 50 cd/m²)")
    ax.set_ylabel("peak detection probability")
    ax.set_title("vdp calibration: psychometric functions", fontsize=10)
    ax.legend(fontsize=8)
    save(fig, "iqm-vdp-calibration.png")


def figure_vdm() -> None:
    reference, test = scene_pair()
    result = vdm(reference, test)
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    panel(axes[0], test, "test: right half at 1/4 resolution")
    top = max(1.0, float(np.percentile(result.jnd_map, 99.5)))
    panel(axes[1], result.jnd_map, f"vdm: JND map (pooled JND {result.jnd:.2f})", cmap="magma", vmin=0, vmax=top,
          colourbar_label="JND")
    save(fig, "iqm-vdm.png")


def figure_saliency() -> None:
    discs, _ = red_among_green()
    bars, _ = tilted_among_vertical()
    coffee = skimage.data.coffee()
    fig, axes = plt.subplots(2, 3, figsize=(12, 5.6))
    for column, (image, title) in enumerate([(discs, "red among green"), (bars, "tilted among vertical"),
                                             (coffee, "coffee")]):
        panel(axes[0, column], image, title, cmap="gray" if image.ndim == 2 else None)
        panel(axes[1, column], saliency(image), "saliency", cmap="inferno", vmin=0, vmax=1,
              colourbar_label="saliency")
    save(fig, "iqm-saliency.png")


def figure_vabiqm() -> None:
    reference, test = scene_pair()
    result = vabiqm(reference, test)
    full = vdp(reference, test)
    shown = np.where(result.location_map, result.probability_map, np.nan)
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.2))
    panel(axes[0], result.saliency_map, "saliency of the reference", cmap="inferno", vmin=0, vmax=1)
    panel(axes[1], result.location_map, f"location map: saliency in [0.5, 1] ({result.selected_share:.0%})",
          cmap="gray", vmin=0, vmax=1)
    panel(axes[2], full.probability_map, f"full vdp (P>0.75 on {full.p75_share:.0%})", cmap="viridis", vmin=0, vmax=1)
    cmap = matplotlib.colormaps["viridis"].copy()
    cmap.set_bad("0.6")
    panel(axes[3], shown, f"vabiqm: P>0.75 on {result.p75_share:.0%} of the selection", cmap=cmap, vmin=0, vmax=1,
          colourbar_label="detection probability")
    save(fig, "iqm-vabiqm.png")


def main() -> None:
    figure_vdp()
    figure_vdp_calibration()
    figure_vdm()
    figure_saliency()
    figure_vabiqm()


if __name__ == "__main__":
    main()
