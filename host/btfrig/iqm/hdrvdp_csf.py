"""HDR-VDP's optics, photoreceptor response and neural CSF (for `hdrvdp`).

From Mantiuk, Kim, Rempel and Heidrich (2011, HDR-VDP-2), with the parameter values
of the HDR-VDP-3.0 release (calibration of April 2020; the CSF refitted 19/04/2020):

- eye MTF: ``sum_k a_k exp(-b_k rho)``, rho in cycles/degree;
- joint rod-cone sensitivity ``s_A(L) = p1 ((p2 / L)^p3 + 1)^-p4``; the photoreceptor
  response is its integral ``t(L) = int s_A(l) / l dl`` (one JND per threshold step,
  so it is close to ``s_A ln L`` in daylight and flattens in the dark). HDR-VDP sums
  separate L-cone, M-cone and rod responses whose sensitivities add up to ``s_A``; for
  grey images with the cones' equal share of the luminance and the rods seeing the
  luminance, that sum is this integral;
- neural CSF ``nCSF(rho, L) = p4 / sqrt((1 + (p1 rho)^p2) (1 - exp(-(rho/7)^2))^-p3)``
  divided by the MTF, the four parameters interpolated linearly over log10 L in a table
  of seven adapting luminances (clamped at its ends). The release's age correction is
  1 at its default age of 24 and is left out.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np

# HDR-VDP-3's MTF: 0.99727 of the energy in a two-term core, the rest in scatter terms
_CORE, _SCATTER = 0.99727370023777070, 0.061466549455263
MTF_A = (_CORE * 0.426, _CORE * 0.574, (1 - _CORE) * _SCATTER, (1 - _CORE) * (1 - _SCATTER))
MTF_B = (0.028, 0.37, 37.0, 360.0)

JOINT_SENSITIVITY = (315.98, 6.7977, 1.6008, 0.25534)

CSF_LUMINANCES = (0.0002, 0.002, 0.02, 0.2, 2.0, 20.0, 150.0)  # cd/m^2
CSF_PARAMETERS = (  # p1, p2, p3, p4 per luminance above
    (1.26181, 4.27832, 0.361902, 3.11914),
    (0.893585, 4.27832, 0.361902, 2.18938),
    (0.84864, 3.57253, 0.530355, 3.12486),
    (0.699243, 3.94545, 0.68608, 4.41846),
    (0.530826, 4.25337, 0.866916, 4.65117),
    (0.459297, 3.78765, 0.981028, 4.33546),
    (0.312626, 4.15264, 0.952367, 3.22389),
)

_LOG_L_GRID = np.linspace(-5.0, 5.0, 2048)  # log10 cd/m^2, the response's lookup table


def optical_mtf(frequency_cpd) -> np.ndarray:
    """The eye's MTF at `frequency_cpd` (float32); 1 at zero frequency."""
    rho = np.asarray(frequency_cpd, np.float32)
    out = np.zeros(rho.shape, np.float32)
    for a, b in zip(MTF_A, MTF_B):
        out += np.float32(a) * np.exp(np.float32(-b) * rho)
    return out


def joint_sensitivity(luminance) -> np.ndarray:
    """s_A(L): the joint rod-cone peak sensitivity at adapting luminance L (cd/m^2)."""
    p1, p2, p3, p4 = JOINT_SENSITIVITY
    lum = np.maximum(np.asarray(luminance, np.float64), 1e-12)
    return p1 * ((p2 / lum) ** p3 + 1.0) ** -p4


@functools.lru_cache(maxsize=1)
def _response_table() -> np.ndarray:
    """t(L) on _LOG_L_GRID: the cumulative integral of s_A over ln L (trapezoids)."""
    sensitivity = joint_sensitivity(10.0 ** _LOG_L_GRID) * np.log(10.0)  # d t / d log10 L
    steps = 0.5 * (sensitivity[1:] + sensitivity[:-1]) * np.diff(_LOG_L_GRID)
    return np.concatenate([[0.0], np.cumsum(steps)]).astype(np.float32)


def photoreceptor_response(luminance: np.ndarray) -> np.ndarray:
    """t(L) (float32, same shape as the 2-D `luminance`): the photoreceptor response in
    JND-like units, interpolated linearly in log L in a table of 2048 points."""
    lum = np.clip(np.asarray(luminance, np.float32), np.float32(1e-5), np.float32(1e5))
    # table position of log10 L; cv2.remap does the linear interpolation (fast on 2-D maps)
    scale = (len(_LOG_L_GRID) - 1) / (_LOG_L_GRID[-1] - _LOG_L_GRID[0])
    position = cv2.log(lum)
    position *= np.float32(scale / np.log(10.0))
    position += np.float32(-_LOG_L_GRID[0] * scale)
    rows = np.zeros_like(position)
    return cv2.remap(_response_table()[None, :], position, rows, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def neural_csf(frequency_cpd, luminance) -> np.ndarray:
    """nCSF(rho, L): the CSF without the optics (float64, broadcast); 0 at rho <= 1e-4."""
    rho = np.asarray(frequency_cpd, np.float64)
    log_l = np.clip(np.log10(np.maximum(np.asarray(luminance, np.float64), 1e-12)),
                    np.log10(CSF_LUMINANCES[0]), np.log10(CSF_LUMINANCES[-1]))
    table = np.asarray(CSF_PARAMETERS)
    p1, p2, p3, p4 = (np.interp(log_l, np.log10(CSF_LUMINANCES), table[:, k]) for k in range(4))
    with np.errstate(divide="ignore", over="ignore"):
        low = (1.0 - np.exp(-(rho / 7.0) ** 2)) ** -p3
        s = p4 / np.sqrt((1.0 + (p1 * rho) ** p2) * low)
        s = s / optical_mtf(rho).astype(np.float64)
    return np.where(rho > 1e-4, s, 0.0)


@functools.lru_cache(maxsize=64)
def csf_table(frequency_cpd: float) -> tuple[np.ndarray, np.ndarray]:
    """nCSF at one frequency over log10 L from -5 to 5 (256 points), for per-pixel lookup."""
    log_l = np.linspace(-5.0, 5.0, 256)
    return log_l.astype(np.float32), neural_csf(frequency_cpd, 10.0 ** log_l).astype(np.float32)
