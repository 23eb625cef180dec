"""Direction interpolation on the achieved directions a BTF records.

Per pixel (docs/render.md, "Interpolation"): barycentric weights over the three views
of the Delaunay triangle that holds the pixel's view direction, and for each of those
views barycentric weights over the three lights captured with it that hold the pixel's
light direction: 9 images, weights summing to one (Filip and Haindl, "Bidirectional
texture function modeling: a state of the art survey", IEEE TPAMI 31(11), 2009, §6).

* Triangulations are made in the azimuthal equidistant map of the hemisphere
  (`directions.azimuthal_map`): no seam at φ = 0, rings of constant θ are circles.
* A direction outside the convex hull is clamped to the nearest point of the hull's
  edge (two weights, the third zero).
* Views are the images' achieved view directions grouped within `VIEW_TOLERANCE_DEG`
  (a plan reaches each requested view within 0.17°; no two views of a scheme are
  closer than 15°); a view's direction is the mean of its images'. Its lights are the
  achieved light directions of those images, shifted ones included, so a light moved
  by the lens clearance is used where it is, not where it was asked for.
* Fewer than three lights (or views), or all on one great circle: the nearest one.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import Delaunay, QhullError, cKDTree

from .btf import BTF, from_arrays
from .directions import azimuthal_map, unit_vectors
from .errors import RenderError

VIEW_TOLERANCE_DEG = 2.0
GRID = 128  # cells per side of the lookup grid that finds a point's triangle


class HemisphereTriangulation:
    """Barycentric weights over a set of directions (N, 3) of the hemisphere."""

    def __init__(self, unit) -> None:
        self.points = azimuthal_map(unit)
        self.n = len(self.points)
        self.tri = None
        self.use_grid = True  # find a point's triangle through the lookup grid first
        if self.n >= 3:
            try:
                self.tri = Delaunay(self.points)
            except QhullError:
                self.tri = None  # all on one line: nearest only
        if self.tri is not None:
            self._hull_edges = self.tri.convex_hull  # (E, 2) vertex pairs
            # Each hull edge's third vertex (of its one triangle): weight 0 in a clamped row.
            third = {}
            for simplex in self.tri.simplices:
                for k in range(3):
                    third[frozenset((simplex[k], simplex[(k + 1) % 3]))] = simplex[(k + 2) % 3]
            self._hull_third = np.array([third[frozenset(e)] for e in self._hull_edges.tolist()], np.int32)
            lo, hi = self.points.min(0), self.points.max(0)
            self._lo, self._step = lo, np.maximum(hi - lo, 1e-9) / GRID
            self._grid = self._raster()
        else:
            self._tree = cKDTree(self.points)

    def _raster(self) -> np.ndarray:
        """(GRID², ) a triangle holding each grid cell's centre (-1: none), triangle by triangle."""
        grid = np.full(GRID * GRID, -1, np.int32)
        for k, simplex in enumerate(self.tri.simplices):
            corners = (self.points[simplex] - self._lo) / self._step - 0.5
            x0, y0 = np.maximum(np.floor(corners.min(0)).astype(int), 0)
            x1, y1 = np.minimum(np.ceil(corners.max(0)).astype(int), GRID - 1)
            gy, gx = np.mgrid[y0:y1 + 1, x0:x1 + 1]
            gx, gy = gx.ravel(), gy.ravel()
            q = np.stack([gx + 0.5, gy + 0.5], 1) * self._step + self._lo
            bary = self._barycentric(np.full(len(q), k), q)
            inside = bary.min(axis=1) >= -1e-12
            grid[gy[inside] * GRID + gx[inside]] = k
        return grid

    def weights(self, unit) -> tuple[np.ndarray, np.ndarray]:
        """(idx (P, 3) int32, w (P, 3) float32) for query directions (P, 3); rows sum to 1."""
        q = azimuthal_map(unit)
        idx = np.zeros((len(q), 3), np.int32)
        w = np.zeros((len(q), 3), np.float32)
        if self.tri is None:
            nearest = self._tree.query(q)[1] if self.n > 1 else np.zeros(len(q), int)
            idx[:, 0] = nearest
            w[:, 0] = 1.0
            return idx, w
        if self.use_grid:
            cell = np.clip(((q - self._lo) / self._step).astype(np.int64), 0, GRID - 1)
            simplex = self._grid[cell[:, 1] * GRID + cell[:, 0]]
        else:
            simplex = self.tri.find_simplex(q).astype(np.int32)
        bary = self._barycentric(simplex, q)
        wrong = (simplex < 0) | (bary.min(axis=1) < -1e-9)
        if wrong.any():  # near an edge of the grid's guess, or outside the hull
            simplex[wrong] = self.tri.find_simplex(q[wrong])
            bary[wrong] = self._barycentric(simplex[wrong], q[wrong])
        inside = simplex >= 0
        idx[inside] = self.tri.simplices[simplex[inside]]
        w[inside] = np.clip(bary[inside], 0.0, 1.0)
        outside = np.nonzero(~inside)[0]
        if outside.size:
            idx[outside], w[outside] = self._clamp_to_hull(q[outside])
        w /= w.sum(axis=1, keepdims=True)
        return idx, w

    def _barycentric(self, simplex: np.ndarray, q: np.ndarray) -> np.ndarray:
        t = self.tri.transform[np.maximum(simplex, 0)]
        d0, d1 = q[:, 0] - t[:, 2, 0], q[:, 1] - t[:, 2, 1]
        b0 = t[:, 0, 0] * d0 + t[:, 0, 1] * d1
        b1 = t[:, 1, 0] * d0 + t[:, 1, 1] * d1
        return np.stack([b0, b1, 1 - b0 - b1], axis=1)

    def _clamp_to_hull(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The nearest point of the hull's edge: weights on its two ends (third vertex weight 0)."""
        a = self.points[self._hull_edges[:, 0]]
        ab = self.points[self._hull_edges[:, 1]] - a
        rel = q[:, None, :] - a[None]
        t = np.clip(np.einsum("pek,ek->pe", rel, ab) / np.einsum("ek,ek->e", ab, ab), 0.0, 1.0)
        dist = np.sum((rel - t[..., None] * ab[None]) ** 2, axis=2)
        e = np.argmin(dist, axis=1)
        te = t[np.arange(len(q)), e]
        ends = self._hull_edges[e]
        idx = np.stack([ends[:, 0], ends[:, 1], self._hull_third[e]], axis=1).astype(np.int32)
        w = np.stack([1 - te, te, np.zeros_like(te)], axis=1).astype(np.float32)
        return idx, w


def view_groups(view_unit: np.ndarray, tolerance_deg: float = VIEW_TOLERANCE_DEG) -> tuple[np.ndarray, np.ndarray]:
    """(group of each image (N,), unit direction of each group (G, 3)): views within the tolerance are one."""
    tree = cKDTree(view_unit)
    pairs = tree.query_pairs(2 * np.sin(np.radians(tolerance_deg) / 2), output_type="ndarray")
    n = len(view_unit)
    graph = csr_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n)) if len(pairs) else csr_matrix((n, n))
    count, label = connected_components(graph, directed=False)
    sums = np.zeros((count, 3))
    np.add.at(sums, label, view_unit)
    return label, sums / np.linalg.norm(sums, axis=1, keepdims=True)


class DirectionInterpolator:
    """The 9-image weights of a BTF for any (light, view) pairs in the sample's frame."""

    def __init__(self, btf: BTF) -> None:
        if len(btf) == 0:
            raise RenderError(f"{btf.label}: a BTF with no image cannot be interpolated")
        self.group, self.view_dirs = view_groups(btf.view_unit)
        self.views = HemisphereTriangulation(self.view_dirs)
        light = btf.light_unit
        self.members = [np.nonzero(self.group == g)[0] for g in range(len(self.view_dirs))]
        self.lights = [HemisphereTriangulation(light[m]) for m in self.members]

    def weights(self, light_unit, view_unit) -> tuple[np.ndarray, np.ndarray]:
        """(images (P, 9) int32, weights (P, 9) float32): rows sum to one; images of a row with weight > 0 differ."""
        light_unit = np.asarray(light_unit, float).reshape(-1, 3)
        vidx, vw = self.views.weights(view_unit)
        images = np.zeros((len(vidx), 9), np.int32)
        weights = np.zeros((len(vidx), 9), np.float32)
        for a in range(3):
            for g in np.unique(vidx[:, a]):
                rows = np.nonzero(vidx[:, a] == g)[0]
                lidx, lw = self.lights[g].weights(light_unit[rows])
                images[rows, 3 * a:3 * a + 3] = self.members[g][lidx]
                weights[rows, 3 * a:3 * a + 3] = lw * vw[rows, a:a + 1]
        return images, weights


def resample(btf: BTF, light_dirs, view_dirs) -> BTF:
    """An in-memory BTF whose image k is `btf` interpolated at (light_dirs[k], view_dirs[k]).

    Directions are Bonn angles (θ, φ) in degrees, (K, 2) each. Each source image is read
    once, whatever the number of targets that use it.

    Examples
    --------
    >>> src = from_arrays(np.arange(3, dtype=np.float32)[:, None, None, None] * np.ones((3, 2, 2, 3)),
    ...                   [[0, 0], [45, 0], [45, 90]], [[0, 0]] * 3)
    >>> float(resample(src, [[45, 45]], [[0, 0]]).image(0)[0, 0, 0])  # between images 1 and 2
    1.5
    """
    light_dirs = np.asarray(light_dirs, float).reshape(-1, 2)
    view_dirs = np.asarray(view_dirs, float).reshape(-1, 2)
    if len(light_dirs) != len(view_dirs) or len(light_dirs) == 0:
        raise RenderError(f"resample: {len(light_dirs)} light and {len(view_dirs)} view directions; give one of each "
                          "per target image")
    images, weights = DirectionInterpolator(btf).weights(unit_vectors(light_dirs), unit_vectors(view_dirs))
    out = np.zeros((len(light_dirs), *btf.texture_shape, 3), np.float32)
    for src in np.unique(images[weights > 0]):
        img = btf.image(int(src))
        for k, slot in zip(*np.nonzero((images == src) & (weights > 0))):
            out[k] += weights[k, slot] * img
    return from_arrays(out, light_dirs, view_dirs, label=f"{btf.label} resampled")
