"""Forward and inverse kinematics: joint angles <-> light and view directions.

Geometry (docs/kinematics.md; the rig file's `kinematics`, `joints.*.rotation_axis`,
`camera.direction` and `light.*` drive it):

- The sample's orientation is R = R(a1, q1) · R(a2, q2) · R(a3, q3) for the joints of
  `kinematics.sample_chain` (outermost first); R maps sample coordinates to world.
- The camera is fixed along c = `camera.direction`; the lamp sits at
  l(α) = R(`light.arm_axis`, α) · `light.zero_direction` for α = the light joint.
- In the sample's frame the view is ωo = Rᵀ·c and the light ωi = Rᵀ·l(α).

Directions follow the Bonn BTF convention: θ from the sample normal (+z) in [0°, 90°],
φ counter-clockwise from the sample's +x in [0°, 360°). Inside the code they are unit
vectors. Joint angles are degrees, keyed S1..S4.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from btfrig.errors import BtfrigError
from btfrig.rig import JOINT_NAMES, Rig

# Slack on travel limits for positions computed in floating point (degrees).
LIMIT_TOL_DEG = 1e-9


class Unreachable(BtfrigError):
    """No joint pose produces the requested light and view directions.

    `reason` is one of ``out_of_travel`` (then `joint` names the joint),
    ``too_close_to_lens`` or ``singular``.
    """

    def __init__(self, reason: Literal["out_of_travel", "too_close_to_lens", "singular"], detail: str, joint: str | None = None):
        super().__init__(detail)
        self.reason = reason
        self.joint = joint
        self.detail = detail


# --- directions ----------------------------------------------------------------------


def direction(theta_deg: float, phi_deg: float) -> np.ndarray:
    """Unit vector of a Bonn (θ, φ) direction in the sample frame."""
    t, p = math.radians(theta_deg), math.radians(phi_deg)
    return np.array([math.sin(t) * math.cos(p), math.sin(t) * math.sin(p), math.cos(t)])


def directions(theta_deg: np.ndarray, phi_deg: np.ndarray) -> np.ndarray:
    """Vectorised `direction`: arrays of θ, φ (degrees) to an (N, 3) array."""
    t, p = np.radians(theta_deg), np.radians(phi_deg)
    return np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1)


def angles(v: np.ndarray) -> tuple[float, float]:
    """Bonn (θ, φ) in degrees of a direction; φ is 0 at the pole where it is undefined."""
    x, y, z = (float(c) for c in v / np.linalg.norm(v))
    theta = math.degrees(math.acos(max(-1.0, min(1.0, z))))
    if math.hypot(x, y) < 1e-12:
        return theta, 0.0
    phi = math.degrees(math.atan2(y, x)) % 360.0
    return theta, (0.0 if phi >= 360.0 else phi)


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (radians) between unit vectors, row by row; accurate at small angles."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    cross = np.linalg.norm(np.cross(a, b), axis=-1)
    dot = np.sum(a * b, axis=-1)
    return np.arctan2(cross, dot)


# --- rotations -----------------------------------------------------------------------


def rotation(axis, angle_rad: float) -> np.ndarray:
    """Right-handed rotation about a unit axis (Rodrigues)."""
    return rotations(axis, np.array([angle_rad]))[0]


def rotations(axis, angles_rad: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations about one unit axis by N angles."""
    n = np.asarray(axis, float)
    n = n / np.linalg.norm(n)
    k = np.array([[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]])
    c = np.cos(angles_rad)[:, None, None]
    s = np.sin(angles_rad)[:, None, None]
    return c * np.eye(3) + s * k + (1 - c) * np.outer(n, n)


def sample_rotation(rig: Rig, joint_deg: dict[str, float]) -> np.ndarray:
    """The sample's orientation (3×3, sample -> world) for the given joint angles."""
    r = np.eye(3)
    for name in rig.kinematics.sample_chain:
        r = r @ rotation(rig.joints[name].axis, math.radians(joint_deg[name]))
    return r


def camera_direction_world(rig: Rig) -> np.ndarray:
    """Unit vector from the sample's centre towards the camera, world frame."""
    c = np.asarray(rig.camera.direction, float)
    return c / np.linalg.norm(c)


def light_direction_world(rig: Rig, alpha_deg: float) -> np.ndarray:
    """Unit vector from the sample's centre towards the lamp at arm angle α, world frame."""
    z0 = np.asarray(rig.light.zero_direction, float)
    z0 = z0 / np.linalg.norm(z0)
    return rotation(rig.light.arm_axis, math.radians(alpha_deg)) @ z0


def forward(rig: Rig, joint_deg: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """(ωi, ωo): light and view unit vectors in the sample's frame."""
    rt = sample_rotation(rig, joint_deg).T
    wi = rt @ light_direction_world(rig, joint_deg[rig.light_joint])
    wo = rt @ camera_direction_world(rig)
    return wi, wo


def forward_many(rig: Rig, joint_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised `forward`: joint_deg is (N, 4) in S1..S4 order; returns (N, 3) ωi, ωo."""
    q = np.radians(np.asarray(joint_deg, float))
    col = {name: i for i, name in enumerate(JOINT_NAMES)}
    r = np.broadcast_to(np.eye(3), (len(q), 3, 3))
    for name in rig.kinematics.sample_chain:
        r = r @ rotations(rig.joints[name].axis, q[:, col[name]])
    z0 = np.asarray(rig.light.zero_direction, float)
    z0 = z0 / np.linalg.norm(z0)
    lights = rotations(rig.light.arm_axis, q[:, col[rig.light_joint]]) @ z0
    cam = camera_direction_world(rig)
    rt = np.transpose(r, (0, 2, 1))
    return np.einsum("nij,nj->ni", rt, lights), rt @ cam


# --- inverse -------------------------------------------------------------------------
#
# Vectorised over N requests: for every row, every arm angle α that gives the right
# light-to-camera separation and every branch of the sample's Euler angles is a
# candidate; the planner solves thousands of pairs at once.


def _unit_rows(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _rotate_rows(n: np.ndarray, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate rows v (N, 3) about the fixed unit axis n by angles q (N,)."""
    c, s = np.cos(q)[:, None], np.sin(q)[:, None]
    return v * c + np.cross(n, v) * s + n * (v @ n)[:, None] * (1 - c)


def _angle_about_rows(n: np.ndarray, u: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed angle about n taking rows u to rows w; second result flags u or w ∥ n."""
    up = u - n * (u @ n)[:, None]
    wp = w - n * (w @ n)[:, None]
    degenerate = (np.linalg.norm(up, axis=1) < 1e-9) | (np.linalg.norm(wp, axis=1) < 1e-9)
    return np.arctan2(np.cross(up, wp) @ n, np.sum(up * wp, axis=1)), degenerate


def _two_solutions(a: float | np.ndarray, b: float | np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both q with a cos q + b sin q = d, and a mask of rows where a solution exists."""
    r = np.hypot(a, b)
    with np.errstate(divide="ignore", invalid="ignore"):
        x = d / r
    exists = np.isfinite(x) & (np.abs(x) <= 1 + 1e-12)
    half = np.arccos(np.clip(np.nan_to_num(x), -1.0, 1.0))
    base = np.arctan2(b, a) * np.ones_like(d)
    return np.stack([base + half, base - half], axis=1), exists


def nearest_equivalent_angle(deg: np.ndarray, previous: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """The angle ≡ deg (mod 360) in [lo, hi] nearest `previous`; NaN where none fits."""
    k = np.round((previous - deg) / 360.0)
    best = np.full_like(deg, np.nan)
    for dk in (0, -1, 1, -2, 2):
        cand = deg + 360.0 * (k + dk)
        fits = (cand >= lo - LIMIT_TOL_DEG) & (cand <= hi + LIMIT_TOL_DEG)
        better = fits & (np.isnan(best) | (np.abs(cand - previous) < np.abs(best - previous)))
        best = np.where(better, cand, best)
    return best


def _wrap180(deg: np.ndarray) -> np.ndarray:
    return (deg + 180.0) % 360.0 - 180.0


@dataclass
class InverseResult:
    """Solutions of `inverse_many`: row i is solved when `ok[i]`.

    `joint_deg` is (N, 4) in S1..S4 order (NaN rows where not solved). For unsolved
    rows `reason` is ``out_of_travel`` / ``too_close_to_lens`` / ``singular``,
    `joint` the offending joint (out of travel only) and `detail` a sentence.
    """

    joint_deg: np.ndarray
    ok: np.ndarray
    reason: list[str | None]
    joint: list[str | None]
    detail: list[str | None]


def inverse_many(rig: Rig, wi: np.ndarray, wo: np.ndarray, previous: np.ndarray | None = None) -> InverseResult:
    """Vectorised inverse kinematics for (N, 3) light and view directions (sample frame).

    Of several solutions each row takes the one inside every joint's travel nearest
    `previous` ((N, 4) or (4,) degrees, default all 0) in motion time: the largest
    |Δ| / max speed over the joints. Joints with more than a turn of travel (the
    turntable) take the equivalent angle nearest their previous one.
    """
    wi = _unit_rows(np.atleast_2d(np.asarray(wi, float)))
    wo = _unit_rows(np.atleast_2d(np.asarray(wo, float)))
    n = len(wi)
    prev = np.zeros((n, 4)) if previous is None else np.broadcast_to(np.asarray(previous, float), (n, 4))
    col = {name: i for i, name in enumerate(JOINT_NAMES)}
    lj = rig.light_joint
    ljoint = rig.joints[lj]
    names = rig.kinematics.sample_chain
    n1, n2, n3 = (np.asarray(rig.joints[j].axis) for j in names)
    cam = camera_direction_world(rig)
    arm = np.asarray(rig.light.arm_axis, float)
    arm = arm / np.linalg.norm(arm)
    z0 = np.asarray(rig.light.zero_direction, float)
    z0 = z0 / np.linalg.norm(z0)
    speeds = np.array([rig.joints[j].max_speed_deg_s for j in JOINT_NAMES])

    gamma = angle_between(wi, wo)
    too_close = np.degrees(gamma) < rig.light.min_separation_deg - 1e-9
    # The sample-frame basis (ωo, part of ωi across ωo, their cross product).
    across = wi - wo * np.sum(wi * wo, axis=1)[:, None]
    singular = np.linalg.norm(across, axis=1) < 1e-12
    e2 = across / np.where(singular, 1.0, np.linalg.norm(across, axis=1))[:, None]
    frame_sample = np.stack([wo, e2, np.cross(wo, e2)], axis=2)

    # Arm angles whose lamp is γ from the camera: c · R(arm, α) z0 = cos γ.
    cc = float(cam @ arm) * float(arm @ z0)
    alphas, alpha_exists = _two_solutions(float(cam @ z0) - cc, float(cam @ np.cross(arm, z0)), np.cos(gamma) - cc)

    cands: list[np.ndarray] = []  # each (N, 4) degrees, NaN where that candidate fails
    excess: list[np.ndarray] = []  # each (N, 4): degrees outside travel per joint
    wrapped: list[np.ndarray] = []
    for ai in range(2):
        alpha_deg = np.degrees(alphas[:, ai])
        pose = np.full((n, 4), np.nan)
        over = np.zeros((n, 4))
        raw = np.zeros((n, 4))
        l_lo, l_hi = ljoint.target_range_deg
        fitted = nearest_equivalent_angle(alpha_deg, prev[:, col[lj]], l_lo, l_hi)
        a_wrapped = _wrap180(alpha_deg)
        raw[:, col[lj]] = a_wrapped
        over[:, col[lj]] = np.where(np.isnan(fitted), np.maximum(l_lo - a_wrapped, a_wrapped - l_hi), 0.0)
        over[~alpha_exists, col[lj]] = np.inf
        alpha_use = np.where(np.isnan(fitted), alpha_deg, fitted)
        lamp = rotations(arm, np.radians(alpha_use)) @ z0
        lacross = lamp - cam * (lamp @ cam)[:, None]
        lnorm = np.linalg.norm(lacross, axis=1)
        wsing = lnorm < 1e-12
        f2 = lacross / np.where(wsing, 1.0, lnorm)[:, None]
        frame_world = np.stack([np.broadcast_to(cam, (n, 3)), f2, np.cross(cam, f2)], axis=2)
        r = frame_world @ np.transpose(frame_sample, (0, 2, 1))

        # Davenport angles: n1ᵀ R n3 = n1ᵀ R(n2, q2) n3 fixes q2 (two branches).
        c0 = float(n1 @ n2) * float(n2 @ n3)
        q2s, q2_exists = _two_solutions(float(n1 @ n3) - c0, float(n1 @ np.cross(n2, n3)), (r @ n3) @ n1 - c0)
        for bi in range(2):
            q2 = q2s[:, bi]
            v = _rotate_rows(n2, q2, np.broadcast_to(n3, (n, 3)))
            q1, lock = _angle_about_rows(n1, v, r @ n3)
            q1 = np.where(lock, np.radians(prev[:, col[names[0]]]), q1)  # gimbal lock: keep q1
            m = np.transpose(rotations(n2, q2), (0, 2, 1)) @ np.transpose(rotations(n1, q1), (0, 2, 1)) @ r
            u = np.cross(n3, [1.0, 0.0, 0.0])
            if np.linalg.norm(u) < 1e-6:
                u = np.cross(n3, [0.0, 1.0, 0.0])
            u = u / np.linalg.norm(u)
            q3, _ = _angle_about_rows(n3, np.broadcast_to(u, (n, 3)), m @ u)
            rebuilt = rotations(n1, q1) @ rotations(n2, q2) @ rotations(n3, q3)
            exact = np.abs(rebuilt - r).max(axis=(1, 2)) < 1e-9
            p = pose.copy()
            o = over.copy()
            w = raw.copy()
            p[:, col[lj]] = fitted
            for name, qi in zip(names, (q1, q2, q3)):
                j = rig.joints[name]
                deg = np.degrees(qi)
                lo, hi = j.target_range_deg
                fit = nearest_equivalent_angle(deg, prev[:, col[name]], lo, hi)
                dw = _wrap180(deg)
                w[:, col[name]] = dw
                o[:, col[name]] = np.where(np.isnan(fit), np.maximum(lo - dw, dw - hi), 0.0)
                p[:, col[name]] = fit
            bad = ~(q2_exists & exact & alpha_exists) | wsing
            p[bad] = np.nan
            o[bad] = np.inf
            cands.append(p)
            excess.append(o)
            wrapped.append(w)

    poses = np.stack(cands, axis=1)  # (N, K, 4)
    valid = ~np.isnan(poses).any(axis=2)
    valid &= ~(too_close | singular)[:, None]
    cost = np.where(valid, np.max(np.abs(np.nan_to_num(poses) - prev[:, None, :]) / speeds, axis=2), np.inf)
    best = np.argmin(cost, axis=1)
    ok = valid.any(axis=1)
    joint_deg = np.where(ok[:, None], poses[np.arange(n), best], np.nan)

    reason: list[str | None] = [None] * n
    joint: list[str | None] = [None] * n
    detail: list[str | None] = [None] * n
    if not ok.all():
        excess_a = np.stack(excess, axis=1)
        wrapped_a = np.stack(wrapped, axis=1)
        for i in np.flatnonzero(~ok):
            g = math.degrees(float(gamma[i]))
            if too_close[i]:
                reason[i] = "too_close_to_lens"
                detail[i] = f"light and view are {g:.4f}° apart; the lamp must stay {rig.light.min_separation_deg}° from the lens"
                continue
            if singular[i]:
                reason[i] = "singular"
                detail[i] = f"light and view are {g:.4f}° apart: the sample's turn about them is undefined"
                continue
            worst = excess_a[i].max(axis=1)
            if not np.isfinite(worst).any():
                reason[i] = "singular"
                detail[i] = "no joint pose solves this pair (the rig's axes cannot produce it)"
                continue
            k = int(np.argmin(worst))
            ji = int(np.argmax(excess_a[i, k]))
            name = JOINT_NAMES[ji]
            jt = rig.joints[name]
            reason[i], joint[i] = "out_of_travel", name
            lo, hi = jt.target_range_deg
            detail[i] = (
                f"{name} ({jt.name}) would need {wrapped_a[i, k, ji]:.3f}°, outside its travel "
                f"[{lo:g}, {hi:g}] (travel_deg less {jt.backlash_deg:g}° of backlash room at the bottom)"
            )
    return InverseResult(joint_deg=joint_deg, ok=ok, reason=reason, joint=joint, detail=detail)


def inverse(rig: Rig, wi: np.ndarray, wo: np.ndarray, previous: dict[str, float] | None = None) -> dict[str, float]:
    """Joint angles (degrees, S1..S4) that show the sample to light ωi and view ωo.

    Of several solutions, the one inside every joint's travel nearest `previous`
    (default: all joints at 0). Raises `Unreachable` saying why none exists.
    """
    prev = None if previous is None else np.array([previous[n] for n in JOINT_NAMES], float)
    res = inverse_many(rig, np.asarray(wi)[None, :], np.asarray(wo)[None, :], prev)
    if not res.ok[0]:
        raise Unreachable(res.reason[0], res.detail[0], joint=res.joint[0])  # type: ignore[arg-type]
    return {name: float(res.joint_deg[0, i]) for i, name in enumerate(JOINT_NAMES)}
