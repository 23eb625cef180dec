"""Our metrics against the reference numbers in tests/data/iqm-peers/ (HDR-VDP-3.0.7 and
SaliencyToolbox 2.3; that folder's README says how they were computed).

Used by tests/test_iqm_agreement.py (which asserts the figures) and by
docs/figures/make_iqm_agreement.py (which draws and tabulates them for docs/iqm.md).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from btfrig.iqm.saliency import saliency_maps

PEERS = Path(__file__).resolve().parent / "data" / "iqm-peers"
CONSPICUITY = (("Color", "colour"), ("Intensities", "intensity"), ("Orientations", "orientation"))


def read_jsonl(name: str) -> list[dict]:
    path = PEERS / name
    rows = []
    for number, line in enumerate(path.read_text().splitlines(), 1):
        if line.strip():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError as error:
                raise ValueError(f"{path}:{number}: not JSON ({error.msg})") from None
    return rows


def read_csv(relative: str) -> np.ndarray:
    return np.loadtxt(PEERS / relative, delimiter=",", ndmin=2)


def read_image(relative: str) -> np.ndarray:
    """A PNG of the set as stored: grey (H, W) or RGB (H, W, 3), uint8."""
    path = PEERS / relative
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise ValueError(f"{path}: not a readable image")
    return image if image.ndim == 2 else np.ascontiguousarray(image[:, :, 2::-1])


def pearson(a: np.ndarray, b: np.ndarray) -> float:
    a, b = np.ravel(a).astype(np.float64), np.ravel(b).astype(np.float64)
    if a.std() == 0 or b.std() == 0:
        return float("nan")
    return float(np.corrcoef(a, b)[0, 1])


def spearman(a, b) -> float:
    def ranks(values):
        values = np.asarray(values, np.float64)
        order = np.argsort(values, kind="stable")
        out = np.empty(len(values))
        out[order] = np.arange(len(values))
        for value in np.unique(values):  # ties share their mean rank
            tied = values == value
            out[tied] = out[tied].mean()
        return out
    return pearson(ranks(a), ranks(b))


@dataclass(frozen=True)
class SaliencyAgreement:
    id: str
    map_r: float
    conspicuity_r: dict  # toolbox feature name -> r (absent for the grey image's colour)
    ours_first: tuple[int, int]  # map cell (row, col), 0-based
    theirs_first: tuple[int, int]

    @property
    def first_distance(self) -> int:
        """Distance in map cells (Chebyshev: 1 = one of the 8 neighbours)."""
        return max(abs(self.ours_first[0] - self.theirs_first[0]), abs(self.ours_first[1] - self.theirs_first[1]))


def saliency_agreement() -> list[SaliencyAgreement]:
    out = []
    for row in read_jsonl("stb.jsonl"):
        maps = saliency_maps(read_image(row["image"]))
        theirs = read_csv(row["map_csv"])
        if theirs.shape != maps.saliency.shape:
            raise ValueError(f"{row['map_csv']}: {theirs.shape} map, ours is {maps.saliency.shape}")
        conspicuity = {name: pearson(getattr(maps, ours), read_csv(row["conspicuity_csv"][name]))
                       for name, ours in CONSPICUITY if name in row["conspicuity_csv"]}
        first = np.unravel_index(int(np.argmax(maps.saliency)), maps.saliency.shape)
        theirs_first = tuple(int(v) - 1 for v in row["winners_map_rowcol_1based"][0])
        out.append(SaliencyAgreement(row["id"], pearson(maps.saliency, theirs), conspicuity,
                                     (int(first[0]), int(first[1])), theirs_first))
    return out


# HDR-VDP-3 was called with 'sRGB-display' (100 cd/m^2 peak, 1 cd/m^2 black) at the ppd
# of a 24-inch 1920x1080 display seen from 0.7 m (each jsonl row repeats it).
PEER_DISPLAY_PEAK, PEER_DISPLAY_BLACK = 100.0, 1.0


@dataclass(frozen=True)
class VdpAgreement:
    id: str
    distortion: str
    ours_p75: float
    theirs_p75: float
    ours_mean: float
    theirs_mean: float
    map_r: float  # Pearson r of the 64x64 block means (nan for the identical pair)
    mass_inside: float | None  # local-distortion pairs: share of our P mass inside the changed square
    mass_near: float | None = None  # the same, the square grown by one 8-px block of the peer's maps


def vdp_agreement(**vdp_options) -> list[VdpAgreement]:
    from btfrig.iqm import vdp
    from btfrig.iqm.display import Display, ViewingConditions

    pairs = {pair["id"]: pair for pair in json.loads((PEERS / "manifest.json").read_text())["pairs"]}
    out = []
    for row in read_jsonl("hdrvdp3.jsonl"):
        viewing = ViewingConditions(display=Display(peak_luminance=PEER_DISPLAY_PEAK, black_level=PEER_DISPLAY_BLACK),
                                    ppd=float(row["ppd"]))
        result = vdp(read_image(row["ref"]), read_image(row["test"]), viewing=viewing, **vdp_options)
        probability = result.probability_map
        blocks = cv2.resize(probability, (64, 64), interpolation=cv2.INTER_AREA)
        theirs = read_csv(row["map_csv"])
        identical = row["distortion"] == "identical"
        out.append(VdpAgreement(row["id"], row["distortion"], result.p75_share, float(row["frac_p75"]),
                                float(probability.mean()), float(row["mean_p"]),
                                float("nan") if identical else pearson(blocks, theirs),
                                _mass_inside(probability, pairs.get(row["id"], {}).get("params", {})),
                                _mass_inside(probability, pairs.get(row["id"], {}).get("params", {}), grow=8)))
    return out


def _mass_inside(probability: np.ndarray, params: dict, grow: int = 0) -> float | None:
    """Share of the map's sum inside the pair's changed square (grown by `grow` px on
    every side), when it has one."""
    if not {"y0", "x0", "h", "w"} <= set(params):
        return None
    y0, x0, h, w = (int(params[k]) for k in ("y0", "x0", "h", "w"))
    total = float(probability.sum())
    inside = probability[max(y0 - grow, 0):y0 + h + grow, max(x0 - grow, 0):x0 + w + grow]
    return float(inside.sum()) / total if total > 0 else 0.0


def vdp_summary(rows: list[VdpAgreement]) -> dict:
    ours = np.array([row.ours_p75 for row in rows])
    theirs = np.array([row.theirs_p75 for row in rows])
    return {
        "mean_abs_p75": float(np.mean(np.abs(ours - theirs))),
        "spearman_p75": spearman(ours, theirs),
        "spearman_mean_p": spearman([row.ours_mean for row in rows], [row.theirs_mean for row in rows]),
        "median_map_r": float(np.nanmedian([row.map_r for row in rows])),
    }
