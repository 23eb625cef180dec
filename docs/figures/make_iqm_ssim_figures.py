"""Example maps for docs/iqm.md: SSIM against CW-SSIM, and a `btfrig iqm compare` map.

Run: .venv/bin/python docs/figures/make_iqm_ssim_figures.py
Uses scikit-image's bundled `grass.png` (a texture, like the thesis's fabrics).
"""

from __future__ import annotations

import io
from pathlib import Path

import cv2
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from skimage import data  # noqa: E402

from btfrig.atomic_file import write_atomic  # noqa: E402
from btfrig.iqm import cw_ssim, ssim  # noqa: E402
from btfrig.iqm.maps import save_map  # noqa: E402

HERE = Path(__file__).resolve().parent


def distortions(reference: np.ndarray) -> dict[str, np.ndarray]:
    ok, jpeg = cv2.imencode(".jpg", reference, [cv2.IMWRITE_JPEG_QUALITY, 15])
    assert ok
    rng = np.random.default_rng(0)
    noise = np.clip(reference + rng.normal(0, 14, reference.shape), 0, 255).astype(np.uint8)
    return {
        "shifted one pixel right": np.roll(reference, 1, axis=1),
        "JPEG, quality 15": cv2.imdecode(jpeg, cv2.IMREAD_GRAYSCALE),
        "Gaussian noise, σ = 14": noise,
    }


def main() -> None:
    reference = data.grass()[:256, :256]
    cases = distortions(reference)
    fig, axes = plt.subplots(len(cases), 3, figsize=(10, 3.3 * len(cases)), constrained_layout=True)
    for row, (name, test) in zip(axes, cases.items()):
        s, s_map = ssim(reference, test, full=True)
        c, c_map = cw_ssim(reference, test, full=True)
        row[0].imshow(test, cmap="gray", vmin=0, vmax=255)
        row[0].set_title(name)
        shown = row[1].imshow(s_map, vmin=0, vmax=1)
        row[1].set_title(f"SSIM map, mean {s:.3f}")
        row[2].imshow(c_map, vmin=0, vmax=1)
        row[2].set_title(f"CW-SSIM map, score {c:.3f}")
        for ax in row:
            ax.set_axis_off()
    fig.colorbar(shown, ax=axes[:, 1:], shrink=0.6, label="index")
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=80)
    plt.close(fig)
    write_atomic(HERE / "iqm-ssim-cw-ssim.png", buffer.getvalue())  # never half a figure under docs/

    # What `btfrig iqm compare ref.png test.png --metric ssim --map m.png` writes.
    test = cases["JPEG, quality 15"]
    _, s_map = ssim(reference, test, full=True)
    save_map(HERE / "iqm-compare-ssim.png", s_map, vmin=0.0, vmax=1.0, label="SSIM", title="ssim: grass vs JPEG q15")


if __name__ == "__main__":
    main()
