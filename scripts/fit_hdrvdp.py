"""Fit the HDR-VDP model's free factor(s) to HDR-VDP-3.0.7 on tests/data/iqm-peers/.

One parameter set for every pair. The band decompositions (stages 1-4) do not depend on
the fitted parameters, so they are computed once per pair and kept in memory; each
evaluation reruns masking, pooling and the spatial total pooling only.

    nice -n 10 .venv/bin/python scripts/fit_hdrvdp.py [--fit sensitivity,mask_self] [--holdout]

Prints the fitted values and the agreement on all pairs; with --holdout also fits on
the even-numbered pairs and reports on the odd ones, and the other way round.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import cv2
import numpy as np
from scipy.optimize import minimize

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from btfrig.iqm import hdrvdp  # noqa: E402
from btfrig.iqm.display import Display, ViewingConditions  # noqa: E402
from tests.iqm_peers import (PEER_DISPLAY_BLACK, PEER_DISPLAY_PEAK, VdpAgreement, read_csv,  # noqa: E402
                             read_image, read_jsonl, vdp_summary)


RELEASE_SENSITIVITY = 0.1


def load_pairs():
    pairs = []
    for row in read_jsonl("hdrvdp3.jsonl"):
        viewing = ViewingConditions(display=Display(peak_luminance=PEER_DISPLAY_PEAK, black_level=PEER_DISPLAY_BLACK),
                                    ppd=float(row["ppd"]))
        ref, test = (viewing.luminance(read_image(row[k])) for k in ("ref", "test"))
        levels = hdrvdp.band_levels(viewing.pixels_per_degree, ref.shape)
        signals = hdrvdp.band_signals(ref, test, ppd=viewing.pixels_per_degree, levels=levels)
        pairs.append((row, signals, ref.shape, read_csv(row["map_csv"])))
    return pairs


def evaluate(pairs, params) -> list[VdpAgreement]:
    rows = []
    for row, signals, shape, theirs in pairs:
        probability = hdrvdp.pooled_probability(hdrvdp.pooled_bands(signals, *shape, params))
        blocks = cv2.resize(probability, (64, 64), interpolation=cv2.INTER_AREA)
        identical = row["distortion"] == "identical"
        r = float("nan") if identical or blocks.std() == 0 else float(np.corrcoef(blocks.ravel(), theirs.ravel())[0, 1])
        rows.append(VdpAgreement(row["id"], row["distortion"], float(np.mean(probability > 0.75)),
                                 float(row["frac_p75"]), float(probability.mean()), float(row["mean_p"]), r, None))
    return rows


def fit(pairs, names, start: hdrvdp.HdrVdpParameters) -> hdrvdp.HdrVdpParameters:
    """Nelder-Mead over log10 of the named parameters, on the mean |share difference|."""
    def params_of(x):
        return dataclasses.replace(start, **{n: float(10.0 ** v) for n, v in zip(names, x)})

    def loss(x):
        return vdp_summary(evaluate(pairs, params_of(x)))["mean_abs_p75"]

    x0 = np.log10([getattr(start, n) for n in names])
    result = minimize(loss, x0, method="Nelder-Mead", options={"xatol": 0.005, "fatol": 1e-4, "maxfev": 60})
    return params_of(result.x)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--fit", default="sensitivity")
    parser.add_argument("--holdout", action="store_true")
    args = parser.parse_args()
    names = args.fit.split(",")
    pairs = load_pairs()
    # the fit starts from HDR-VDP-3.0's own values (base sensitivity correction 10^-1)
    start = dataclasses.replace(hdrvdp.HdrVdpParameters(), sensitivity=RELEASE_SENSITIVITY)
    report = {"release": vdp_summary(evaluate(pairs, start))}
    fitted = fit(pairs, names, start)
    report["fitted"] = {n: getattr(fitted, n) for n in names}
    report["all"] = vdp_summary(evaluate(pairs, fitted))
    if args.holdout:
        halves = (pairs[0::2], pairs[1::2])
        for name, (train, held) in (("even->odd", halves), ("odd->even", halves[::-1])):
            half_fit = fit(train, names, start)
            report[name] = {"fitted": {n: getattr(half_fit, n) for n in names},
                            "train": vdp_summary(evaluate(train, half_fit)),
                            "held_out": vdp_summary(evaluate(held, half_fit))}
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
