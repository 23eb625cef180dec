"""Exports other tools read: the Bonn UBO2003 zip, a .btf.npz, 16-bit linear TIFFs.

* **UBO2003** (the layout of the University of Bonn's BTF database, read by the
  `btf-extractor` package): a zip with a folder per view direction ``tvTTT_pvPPP/`` and
  one 8-bit sRGB JPEG per capture, ``NNNNN tlTTT plPPP tvTTT pvPPP.jpg``, the angles
  being the scheme's (requested) directions in integer degrees. Pixels are the
  tileable 256² textures as reflectance factors, π·BTF (1 for a white Lambertian
  surface lit head-on), clipped to 1 and sRGB-encoded (IEC 61966-2-1).
* **.btf.npz**: ``images`` (N, 256, 256, 3) float32 linear BTF (1/sr) and ``angles``
  (N, 4) achieved θi, φi, θo, φo in degrees, plus ``captures`` (plan indices).
* **TIFF**: one 16-bit linear RGB TIFF per capture of the full normtexture,
  ``value / 65535 × TIFF_FULL_SCALE = π·BTF``, the scale and angles in its description.

Every output goes to a temporary name beside the target and is renamed when complete.
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path
from typing import Callable

import cv2
import numpy as np

from btfrig.atomic_file import open_atomic

from .errors import ProcessingError
from .store import STORE_NAME

TIFF_FULL_SCALE = 2.0  # π·BTF at 65535: headroom for highlights above a white diffuser
JPEG_QUALITY = 95


def srgb8(btf: np.ndarray) -> np.ndarray:
    """8-bit sRGB of π·BTF (reflectance factor), clipped to [0, 1]: (…, 3) uint8 RGB."""
    x = np.clip(np.asarray(btf, np.float32) * np.float32(np.pi), 0.0, 1.0)
    enc = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return (enc * 255 + 0.5).astype(np.uint8)


def ubo_name(index: int, angles_deg) -> str:
    """``tvTTT_pvPPP/NNNNN tlTTT plPPP tvTTT pvPPP.jpg`` for integer-rounded (θi, φi, θo, φo)."""
    tl, pl, tv, pv = (int(round(float(a))) % (360 if k % 2 else 1000) for k, a in enumerate(angles_deg))
    return f"tv{tv:03d}_pv{pv:03d}/{index:05d} tl{tl:03d} pl{pl:03d} tv{tv:03d} pv{pv:03d}.jpg"


def _open(dataset: Path):
    import zarr

    store = Path(dataset) / STORE_NAME
    if not store.exists():
        raise ProcessingError(f"{dataset}: no {STORE_NAME}; run `btfrig process {dataset}` first")
    root = zarr.open_group(str(store), mode="r")
    done = np.nonzero(np.asarray(root["processed"][:]))[0]
    if done.size == 0:
        raise ProcessingError(f"{store}: no processed capture to export")
    return root, done


def _requested_angles(dataset: Path) -> np.ndarray:
    from btfrig.planning.plan_file import load_plan

    plan = load_plan(Path(dataset) / "plan.yaml")
    return np.array([c.requested.as_tuple() for c in plan.captures])


def export_ubo2003(dataset: str | Path, out: str | Path, *, progress: Callable[[int, int], None] | None = None) -> int:
    """Write the UBO2003 zip of the processed captures; returns how many images."""
    root, done = _open(Path(dataset))
    angles = _requested_angles(Path(dataset))
    names = [ubo_name(int(c), angles[c]) for c in done]
    keys = {n[-27:] for n in names}
    if len(keys) != len(names):
        raise ProcessingError(f"{dataset}: two captures round to the same UBO2003 angles; the layout cannot hold both")
    with open_atomic(out, parents=True) as f:
        with zipfile.ZipFile(f, "w", compression=zipfile.ZIP_STORED) as z:
            for k, (c, name) in enumerate(zip(done, names)):
                rgb = srgb8(np.asarray(root["tiles"][int(c)], np.float32))
                ok, jpg = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
                if not ok:
                    raise ProcessingError(f"capture {c}: JPEG encoding failed")
                z.writestr(name, jpg.tobytes())
                if progress:
                    progress(k + 1, len(done))
    return len(done)


def export_npz(dataset: str | Path, out: str | Path, *, progress: Callable[[int, int], None] | None = None) -> int:
    """Write ``images`` (tiles, linear BTF) and ``angles`` (achieved, degrees) to a .btf.npz."""
    root, done = _open(Path(dataset))
    images = np.stack([np.asarray(root["tiles"][int(c)], np.float32) for c in done])
    angles = np.asarray(root["angles_deg"][:], float)[done]
    buf = io.BytesIO()
    np.savez_compressed(buf, images=images, angles=angles, captures=done.astype(np.int64))
    with open_atomic(out, parents=True) as f:
        f.write(buf.getvalue())
    if progress:
        progress(len(done), len(done))
    return len(done)


def export_tiff(dataset: str | Path, out_dir: str | Path, *, progress: Callable[[int, int], None] | None = None) -> int:
    """One 16-bit linear TIFF per processed capture (full normtexture) into `out_dir`."""
    import tifffile

    root, done = _open(Path(dataset))
    angles = np.asarray(root["angles_deg"][:], float)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for k, c in enumerate(done):
        tex = np.asarray(root["textures"][int(c)], np.float32)
        u16 = np.clip(tex * np.float32(np.pi / TIFF_FULL_SCALE) * 65535 + 0.5, 0, 65535).astype(np.uint16)
        desc = json.dumps({"capture": int(c), "angles_deg": angles[c].tolist(),
                           "scale": f"value / 65535 * {TIFF_FULL_SCALE} = pi * BTF (linear sRGB)"})
        buf = io.BytesIO()  # tifffile wants a named file or a buffer; the fd from mkstemp has no name
        tifffile.imwrite(buf, u16, photometric="rgb", description=desc)
        with open_atomic(out_dir / f"capture-{int(c):05d}.tif") as f:
            f.write(buf.getvalue())
        if progress:
            progress(k + 1, len(done))
    return len(done)


EXPORTERS = {"ubo2003": export_ubo2003, "npz": export_npz, "tiff": export_tiff}
