"""`btfrig iqm compare`: one perceptual metric on two image files, a summary and a map.

    btfrig iqm compare A.png B.png --metric ssim [--map ssim.png] [--json]
    btfrig iqm compare A.tif B.tif --metric vdp --display 24,1920x1080 --distance 0.7 --map p.png
    btfrig iqm compare A.png --metric saliency --map saliency.png

Images are read as stored (8- or 16-bit PNG/TIFF; see `btfrig.iqm.imageio`), so the
data range comes from the file's bit depth. Viewing conditions only concern the
visual models (vdp, vdm, vabiqm): `--ppd`, or a display (`--display`) seen from
`--distance` metres; the default is the thesis's 24-inch 1920×1080 screen at 0.7 m.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from btfrig.errors import BtfrigError
from btfrig.iqm.imageio import bit_depth, read_image

VISUAL_MODELS = ("vdp", "vdm", "vabiqm")
ONE_IMAGE = ("saliency",)


class IqmCommandError(BtfrigError):
    """Bad arguments or inputs for `btfrig iqm`."""


@dataclass
class Outcome:
    """What a metric reports: scalar summary fields and, optionally, a map to draw."""

    summary: dict
    map: np.ndarray | None = None
    vmin: float = 0.0
    vmax: float = 1.0
    label: str = ""
    cmap: str = "viridis"


def _grey_mean(image_map: np.ndarray) -> np.ndarray:
    """Per-pixel map of a multichannel metric: the mean over channels."""
    return image_map.mean(axis=-1) if image_map.ndim == 3 else image_map


def _channel_axis(image: np.ndarray) -> int | None:
    return -1 if image.ndim == 3 else None


def _mse(a, b, args, viewing) -> Outcome:
    from btfrig.iqm import mse

    error = (a.astype(np.float64) - b.astype(np.float64)) ** 2
    error_map = _grey_mean(error)
    return Outcome({"mse": mse(a, b)}, error_map, 0.0, max(float(error_map.max()), 1e-12), "squared error", "magma")


def _psnr(a, b, args, viewing) -> Outcome:
    from btfrig.iqm import psnr

    value = psnr(a, b, data_range=args.data_range)
    outcome = _mse(a, b, args, viewing)
    outcome.summary = {"psnr_db": value if math.isfinite(value) else None, "identical": not math.isfinite(value)}
    return outcome


def _ssim(a, b, args, viewing) -> Outcome:
    from btfrig.iqm import ssim

    value, ssim_map = ssim(a, b, data_range=args.data_range, channel_axis=_channel_axis(a), full=True)
    return Outcome({"ssim": value}, _grey_mean(ssim_map), 0.0, 1.0, "SSIM")


def _ms_ssim(a, b, args, viewing) -> Outcome:
    from btfrig.iqm import ms_ssim

    if args.map:
        raise IqmCommandError("ms_ssim is a single number across scales and has no map; use --metric ssim for one")
    return Outcome({"ms_ssim": ms_ssim(a, b, data_range=args.data_range, channel_axis=_channel_axis(a))})


def _cw_ssim(a, b, args, viewing) -> Outcome:
    from btfrig.iqm import cw_ssim

    value, index_map = cw_ssim(a, b, data_range=args.data_range, channel_axis=_channel_axis(a), full=True)
    return Outcome({"cw_ssim": value}, _grey_mean(index_map), 0.0, 1.0, "CW-SSIM")


def _conditions(args, viewing: dict):
    """The ViewingConditions the visual models take, from the parsed flags."""
    from btfrig.iqm.display import ViewingConditions

    return ViewingConditions(display=viewing["display"], ppd=viewing.get("ppd"), data_range=args.data_range,
                             linear=args.linear)


def _vdp(a, b, args, viewing) -> Outcome:
    from btfrig.iqm import vdp

    result = vdp(a, b, viewing=_conditions(args, viewing))
    probability = result.probability_map
    summary = {
        "p75_share": result.p75_share,
        "p95_share": result.p95_share,
        "max_probability": float(probability.max()),
        "detection_probability": result.detection_probability,
    }
    return Outcome(summary, probability, 0.0, 1.0, "detection probability")


def _vdm(a, b, args, viewing) -> Outcome:
    from btfrig.iqm import vdm

    result = vdm(a, b, viewing=_conditions(args, viewing))
    jnd_map = result.jnd_map
    top = float(jnd_map.max())
    return Outcome({"jnd": result.jnd, "max_jnd": top}, jnd_map, 0.0, max(3.0, top), "JND", "inferno")


def _vabiqm(a, b, args, viewing) -> Outcome:
    from btfrig.iqm import vabiqm

    result = vabiqm(a, b, viewing=_conditions(args, viewing))
    summary = {
        "p75_share": result.p75_share,
        "p95_share": result.p95_share,
        "selected_share": result.selected_share,
        "processed_share": result.processed_share,
    }
    # Unselected pixels carry no VDP value: NaN draws them grey.
    drawn = np.where(result.location_map, result.probability_map, np.nan)
    return Outcome(summary, drawn, 0.0, 1.0, "detection probability (selected regions)")


def _saliency(a, b, args, viewing) -> Outcome:
    from btfrig.iqm import saliency

    salience = saliency(a, data_range=args.data_range)
    row, col = np.unravel_index(int(np.argmax(salience)), salience.shape)
    summary = {"mean_saliency": float(salience.mean()), "peak_row": int(row), "peak_col": int(col)}
    return Outcome(summary, salience, 0.0, 1.0, "saliency", "inferno")


METRICS: dict[str, Callable[..., Outcome]] = {
    "mse": _mse,
    "psnr": _psnr,
    "ssim": _ssim,
    "ms_ssim": _ms_ssim,
    "cw_ssim": _cw_ssim,
    "vdp": _vdp,
    "vdm": _vdm,
    "vabiqm": _vabiqm,
    "saliency": _saliency,
}


def _metric_name(text: str) -> str:
    return text.strip().lower().replace("-", "_")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("iqm", help="perceptual image quality metrics", description=__doc__.splitlines()[0])
    actions = parser.add_subparsers(dest="iqm_command", required=True, metavar="ACTION")
    compare = actions.add_parser(
        "compare",
        help="compare two images with one metric",
        description="Compare a reference image A with a test image B; print a summary, optionally save a map.",
    )
    compare.add_argument("reference", type=Path, help="reference image A (PNG or TIFF, 8- or 16-bit)")
    compare.add_argument("test", type=Path, nargs="?", help="test image B (not used by --metric saliency)")
    compare.add_argument("--metric", required=True, type=_metric_name, choices=sorted(METRICS), help="the metric")
    compare.add_argument("--map", type=Path, metavar="OUT.png", help="save the metric's map as a colour-scaled PNG")
    compare.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    compare.add_argument(
        "--data-range", type=float, metavar="R", help="value span for float (32-bit) TIFFs; integer files imply it"
    )
    view = compare.add_argument_group("viewing conditions (vdp, vdm, vabiqm)")
    view.add_argument("--ppd", type=float, metavar="N", help="pixels per degree of visual angle (instead of --distance)")
    view.add_argument(
        "--display",
        metavar="DIAG,WxH[,PEAK[,BLACK]]",
        help="screen diagonal in inches, resolution, peak and black luminance in cd/m²; default 24,1920x1080,100,0.5",
    )
    view.add_argument("--distance", type=float, metavar="M", help="viewing distance in metres; default 0.7")
    view.add_argument("--linear", action="store_true", help="pixel values are linear light, not sRGB-encoded")
    compare.set_defaults(func=run)


def parse_display(spec: str | None, distance: float | None):
    """A `Display` from ``DIAG,WxH[,PEAK[,BLACK]]`` and a distance; defaults where not given."""
    from btfrig.iqm.display import Display

    fields: dict = {}
    if distance is not None:
        fields["distance_m"] = distance
    if spec:
        parts = [p.strip() for p in spec.split(",")]
        if not 2 <= len(parts) <= 4:
            raise IqmCommandError(f"--display {spec!r}: expected DIAG,WxH[,PEAK[,BLACK]], e.g. 24,1920x1080,100,0.5")
        try:
            fields["diagonal_inches"] = float(parts[0])
            width, height = (int(v) for v in parts[1].lower().split("x"))
            fields["resolution"] = (width, height)
            if len(parts) > 2:
                fields["peak_luminance"] = float(parts[2])
            if len(parts) > 3:
                fields["black_level"] = float(parts[3])
        except ValueError:
            raise IqmCommandError(
                f"--display {spec!r}: expected DIAG,WxH[,PEAK[,BLACK]] with numbers, e.g. 24,1920x1080,100,0.5"
            ) from None
    try:
        return Display(**fields)
    except ValueError as exc:
        raise IqmCommandError(f"--display/--distance: {exc}") from None


def _viewing(args: argparse.Namespace) -> dict:
    given = [name for name in ("ppd", "display", "distance") if getattr(args, name) is not None]
    if args.metric not in VISUAL_MODELS:
        if given or args.linear:
            flags = ", ".join(f"--{name}" for name in given) or "--linear"
            raise IqmCommandError(
                f"{flags}: viewing conditions are for the visual models {', '.join(VISUAL_MODELS)}, not {args.metric}"
            )
        return {}
    if args.ppd is not None and args.distance is not None:
        raise IqmCommandError("give either --ppd or --distance, not both (--ppd fixes the angular size directly)")
    if args.ppd is not None and not (math.isfinite(args.ppd) and args.ppd > 0):
        raise IqmCommandError(f"--ppd must be a positive number, got {args.ppd}")
    viewing = {"display": parse_display(args.display, args.distance)}
    if args.ppd is not None:
        viewing["ppd"] = args.ppd
    return viewing


def _load_pair(args: argparse.Namespace) -> tuple[np.ndarray, np.ndarray | None]:
    reference = read_image(args.reference)
    if args.metric in ONE_IMAGE:
        return reference, None
    if args.test is None:
        raise IqmCommandError(f"--metric {args.metric} compares two images: give a test image B after A")
    test = read_image(args.test)
    if reference.shape != test.shape:
        raise IqmCommandError(
            f"size mismatch: {args.reference} is {_describe(reference)} but {args.test} is {_describe(test)}"
        )
    if reference.dtype != test.dtype:
        raise IqmCommandError(
            f"bit depth mismatch: {args.reference} is {bit_depth(reference)} but {args.test} is {bit_depth(test)}"
        )
    return reference, test


def _describe(image: np.ndarray) -> str:
    channels = "grey" if image.ndim == 2 else f"{image.shape[2]}-channel"
    return f"{image.shape[1]}x{image.shape[0]} {channels}"


def compare(args: argparse.Namespace) -> dict:
    """Run the comparison; return the summary (what --json prints). Raises BtfrigError."""
    viewing = _viewing(args)
    reference, test = _load_pair(args)
    try:
        outcome = METRICS[args.metric](reference, test, args, viewing)
    except ValueError as exc:
        raise IqmCommandError(f"{args.metric}: {exc}") from None
    summary = {"metric": args.metric, "reference": str(args.reference)}
    if test is not None:
        summary["test"] = str(args.test)
    summary.update(
        {"width": int(reference.shape[1]), "height": int(reference.shape[0]), "bit_depth": bit_depth(reference)}
    )
    if "display" in viewing:
        display = viewing["display"]
        summary["viewing"] = {
            "ppd": float(viewing.get("ppd", display.pixels_per_degree())),
            "diagonal_inches": display.diagonal_inches,
            "resolution": list(display.resolution),
            "distance_m": None if "ppd" in viewing else display.distance_m,
            "peak_luminance": display.peak_luminance,
            "black_level": display.black_level,
        }
    summary.update(outcome.summary)
    if args.map:
        if outcome.map is None:
            raise IqmCommandError(f"{args.metric} has no map")
        from btfrig.iqm.maps import save_map

        if not args.map.parent.is_dir():
            raise IqmCommandError(f"--map {args.map}: folder {args.map.parent} does not exist")
        title = f"{args.metric}: {args.reference.name}" + (f" vs {args.test.name}" if test is not None else "")
        try:
            save_map(
                args.map, outcome.map, vmin=outcome.vmin, vmax=outcome.vmax, label=outcome.label, cmap=outcome.cmap,
                title=title,
            )
        except (ValueError, OSError) as exc:
            raise IqmCommandError(f"--map {args.map}: {exc}") from None
        summary["map"] = str(args.map)
    return summary


def run(args: argparse.Namespace) -> int:
    try:
        summary = compare(args)
    except BtfrigError as exc:
        reason = " ".join(str(exc).split())
        print(f"btfrig iqm: error: {reason}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(summary))
        return 0
    skip = {"metric", "reference", "test", "width", "height", "bit_depth", "viewing", "map"}
    values = ", ".join(f"{key} {_format(value)}" for key, value in summary.items() if key not in skip)
    print(f"{summary['metric']}: {values}")
    if "viewing" in summary:
        print(f"viewing: {summary['viewing']['ppd']:.2f} pixels per degree")
    if "map" in summary:
        print(f"map: {summary['map']}")
    return 0


def _format(value) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return "n/a" if value is None else str(value)
