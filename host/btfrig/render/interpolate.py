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
            tr = self.tri.transform
            self._transform = np.stack([tr[:, 0, 0], tr[:, 0, 1], tr[:, 1, 0], tr[:, 1, 1], tr[:, 2, 0], tr[:, 2, 1]])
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
            # Cells whose 3 x 3 neighbourhood no triangle touches are outside the hull: no search there.
            import cv2

            covered = (self._grid.reshape(GRID, GRID) >= 0).astype(np.uint8)
            self._outside = cv2.dilate(covered, np.ones((3, 3), np.uint8)).ravel() == 0
        else:
            self._tree = cKDTree(self.points)

    def _raster(self) -> np.ndarray:
        """(GRID², ) a triangle covering each grid cell (-1: none): the triangles filled into an image.

        A cell on an edge may name either neighbour; `weights` checks every guess.
        """
        import cv2

        grid = np.full((GRID, GRID), -1, np.int32)
        scale = 16  # cv2's sub-pixel bits: corners to 1/16 of a cell
        for k, simplex in enumerate(self.tri.simplices):
            corners = np.round(((self.points[simplex] - self._lo) / self._step - 0.5) * scale).astype(np.int32)
            cv2.fillConvexPoly(grid, corners, int(k), lineType=cv2.LINE_8, shift=4)
        return grid.ravel()

    def weights(self, unit) -> tuple[np.ndarray, np.ndarray]:
        """(idx (P, 3) int32, w (P, 3) float32) for query directions (P, 3); rows sum to 1."""
        return self.weights_mapped(azimuthal_map(unit))

    def weights_mapped(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`weights` of query points already on the azimuthal map, (P, 2)."""
        if self.tri is None:
            idx = np.zeros((len(q), 3), np.int32)
            w = np.zeros((len(q), 3), np.float32)
            idx[:, 0] = self._tree.query(q)[1] if self.n > 1 else 0
            w[:, 0] = 1.0
            return idx, w
        if self.use_grid:
            cx = np.clip(((q[:, 0] - self._lo[0]) / self._step[0]).astype(np.int32), 0, GRID - 1)
            cy = np.clip(((q[:, 1] - self._lo[1]) / self._step[1]).astype(np.int32), 0, GRID - 1)
            flat = cy * GRID + cx
            simplex = self._grid[flat]
            hi = self._lo + GRID * self._step
            outside = (self._outside[flat] | (q[:, 0] < self._lo[0]) | (q[:, 1] < self._lo[1])
                       | (q[:, 0] > hi[0]) | (q[:, 1] > hi[1]))
        else:
            simplex = self.tri.find_simplex(q).astype(np.int32)
            outside = simplex < 0
        bary = self._barycentric(simplex, q)
        wrong = ((simplex < 0) | (np.minimum(np.minimum(bary[:, 0], bary[:, 1]), bary[:, 2]) < -1e-9)) & ~outside
        if wrong.any():  # near an edge of the grid's guess, or of the hull
            simplex[wrong] = self.tri.find_simplex(q[wrong])
            bary[wrong] = self._barycentric(simplex[wrong], q[wrong])
        outside |= simplex < 0
        idx = self.tri.simplices[np.maximum(simplex, 0)].astype(np.int32)
        w = np.clip(bary, 0.0, 1.0).astype(np.float32)
        rows = np.nonzero(outside)[0]
        if rows.size:
            idx[rows], w[rows] = self._clamp_to_hull(q[rows])
        w /= (w[:, 0] + w[:, 1] + w[:, 2])[:, None]
        return idx, w

    def _barycentric(self, simplex: np.ndarray, q: np.ndarray) -> np.ndarray:
        s = np.maximum(simplex, 0)
        t = self._transform  # (6, S): the affine maps of the triangles, one row per coefficient
        d0, d1 = q[:, 0] - t[4, s], q[:, 1] - t[5, s]
        b0 = t[0, s] * d0 + t[1, s] * d1
        b1 = t[2, s] * d0 + t[3, s] * d1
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
        light_map = azimuthal_map(light_unit)
        vidx, vw = self.views.weights(view_unit)
        n = len(vidx)
        images = np.zeros((n, 9), np.int32)
        weights = np.zeros((n, 9), np.float32)
        # (pixel, view slot) pairs with a weight, grouped by view: one light lookup per view.
        flat = np.flatnonzero(vw.ravel() > 0)
        order = flat[np.argsort(vidx.ravel()[flat].astype(np.int16 if len(self.lights) < 32768 else np.int32),
                                kind="stable")]
        groups = vidx.ravel()[order]
        cuts = np.flatnonzero(groups[1:] != groups[:-1]) + 1
        for a, b in zip(np.concatenate([[0], cuts]).tolist(), np.concatenate([cuts, [len(order)]]).tolist()):
            g = int(groups[a])
            pix, slot = np.divmod(order[a:b], 3)
            lidx, lw = self.lights[g].weights_mapped(light_map[pix])
            cols = 3 * slot[:, None] + np.arange(3)[None, :]
            images[pix[:, None], cols] = self.members[g][lidx]
            weights[pix[:, None], cols] = lw * vw[pix, slot][:, None]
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
