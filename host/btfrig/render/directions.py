"""Bonn angles and unit vectors on the sample's hemisphere, and the flat map the
interpolation triangulates on.

θ is measured from the sample normal (+z), φ counter-clockwise from the sample's +x
axis, both in degrees (docs/architecture.md, "Conventions").
"""

from __future__ import annotations

import numpy as np


def unit_vectors(angles_deg) -> np.ndarray:
    """(N, 3) unit vectors of (N, 2) Bonn angles (θ, φ) in degrees.

    Examples
    --------
    >>> unit_vectors([[0.0, 0.0], [90.0, 90.0]]).round(6).tolist()
    [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]
    """
    a = np.radians(np.asarray(angles_deg, float).reshape(-1, 2))
    s = np.sin(a[:, 0])
    return np.stack([s * np.cos(a[:, 1]), s * np.sin(a[:, 1]), np.cos(a[:, 0])], axis=1)


def bonn_angles(unit) -> np.ndarray:
    """(N, 2) Bonn angles (θ, φ) in degrees of (N, 3) vectors; φ in [0, 360), 0 at the pole."""
    u = np.asarray(unit, float).reshape(-1, 3)
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    theta = np.degrees(np.arccos(np.clip(u[:, 2], -1.0, 1.0)))
    phi = np.degrees(np.arctan2(u[:, 1], u[:, 0])) % 360.0
    phi[np.hypot(u[:, 0], u[:, 1]) < 1e-12] = 0.0
    return np.stack([theta, phi], axis=1)


def azimuthal_map(unit) -> np.ndarray:
    """(N, 2) azimuthal equidistant map of (N, 3) unit vectors: θ (radians) along φ.

    Distances from the pole are angles, so a ring of constant θ is a circle and the
    map has no seam at φ = 0: barycentric weights in it change continuously with the
    direction, over the whole hemisphere and a little beyond it.
    """
    u = np.asarray(unit, float).reshape(-1, 3)
    r_xy = np.hypot(u[:, 0], u[:, 1])
    theta = np.arctan2(r_xy, u[:, 2])
    scale = np.where(r_xy > 1e-12, theta / np.maximum(r_xy, 1e-300), 1.0)
    return np.stack([u[:, 0] * scale, u[:, 1] * scale], axis=1)
