"""The reduced databases of the sampling study and how each is made from the pre-scan.

Thesis §5.2 and table 5.3: from the azari22 × azari22 pre-scan (484 captures) come BTF-A
(filipA × filipA), BTF-B (filipB × filipB), BTF-C (azari22 lights × filipB views) and
BTF-R (azari22 × azari22 at half the texture resolution). `btfrig.planning.schemes.PRODUCTS`
names them; this module only says which texture factor each has.

A reduced database is sampled the way the pre-scan was. For a captured pre-scan that is
what the rig would capture with that product: the **achieved** directions of the
product's plan on the rig (the light-on-lens shift moves some lights by about 10°,
quantisation moves every direction a little). For a ground truth written at the
schemes' own directions (`btfrig sim truth`) it is the product's nominal pairs. Each of
them that the pre-scan holds (light and view both within `tolerance_deg` of one pre-scan
capture's achieved pair) is that capture's image; any other is reconstructed from the
pre-scan by the renderer's direction interpolation (`btfrig.render.interpolate.resample`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from btfrig.errors import BtfrigError
from btfrig.planning.plan_file import Plan

# The pre-scan of thesis §5.2: the directions needed to texture a section of a sphere.
PRESCAN_PRODUCT = "azari22:azari22"
# Two captures are "the same direction pair" when light and view are both this close: a
# half a degree is three times the planner's bound on a direction's error (docs/study.md)
# and far below the 15° spacing of the schemes' rings.
MATCH_TOLERANCE_DEG = 0.5


@dataclass(frozen=True)
class Candidate:
    """One reduced database: a product of `btfrig.planning.schemes.PRODUCTS` and a texture factor."""

    name: str          # "BTF-A"
    product: str       # "btf-a", a key of schemes.PRODUCTS
    texture_factor: int = 1  # the texture side is divided by this (BTF-R: 2)
    note: str = ""


CANDIDATES: tuple[Candidate, ...] = (
    Candidate("BTF-A", "btf-a", 1, "filipA lights × filipA views"),
    Candidate("BTF-B", "btf-b", 1, "filipB lights × filipB views"),
    Candidate("BTF-C", "btf-c", 1, "azari22 lights × filipB views"),
    Candidate("BTF-R", "btf-r", 2, "azari22 × azari22 at half the texture resolution"),
)


class StudyError(BtfrigError):
    """Input the study cannot use: said in one line, and nothing is written."""


def unit_vectors(bonn_deg: np.ndarray) -> np.ndarray:
    """(N, 2) Bonn (θ, φ) degrees to (N, 3) unit vectors in the sample's frame."""
    theta, phi = np.radians(np.asarray(bonn_deg, float)).T
    return np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], axis=1)


def planned_pairs(plan: Plan) -> tuple[np.ndarray, np.ndarray]:
    """A plan's achieved light and view directions, (N, 2) Bonn degrees each, plan order."""
    angles = np.array([c.achieved.as_tuple() for c in plan.captures], float).reshape(-1, 4)
    return angles[:, :2], angles[:, 2:]


def nominal_pairs(product_spec: str) -> tuple[np.ndarray, np.ndarray]:
    """A product's requested light and view directions, (N, 2) Bonn degrees each: what a
    ground truth written at the schemes' own directions holds."""
    from btfrig.planning.schemes import product

    pairs = product(product_spec).pairs()
    return pairs[:, :2], pairs[:, 2:]


@dataclass
class Match:
    """Where each wanted direction pair comes from."""

    source: np.ndarray                 # (M,) index into the pre-scan, or -1: reconstructed
    error_deg: np.ndarray              # (M,) larger of the light and view angle to that capture
    captured: int = field(init=False)
    reconstructed: int = field(init=False)

    def __post_init__(self) -> None:
        self.captured = int(np.count_nonzero(self.source >= 0))
        self.reconstructed = int(len(self.source) - self.captured)


def match_pairs(held_light, held_view, wanted_light, wanted_view, *, tolerance_deg: float = MATCH_TOLERANCE_DEG) -> Match:
    """For every wanted (light, view) pair, the held capture with both directions within
    `tolerance_deg` (the nearest by the larger of the two angles), or -1.

    Examples
    --------
    >>> import numpy as np
    >>> held = np.array([[0.0, 0.0], [30.0, 90.0]])
    >>> m = match_pairs(held, held, np.array([[30.1, 90.0], [45.0, 0.0]]), np.array([[30.0, 90.0], [0.0, 0.0]]))
    >>> m.source.tolist(), m.captured, m.reconstructed
    ([1, -1], 1, 1)
    """
    hl, hv = unit_vectors(held_light), unit_vectors(held_view)
    wl, wv = unit_vectors(wanted_light), unit_vectors(wanted_view)
    if len(hl) == 0:
        return Match(np.full(len(wl), -1), np.full(len(wl), np.inf))
    cos_l = np.clip(wl @ hl.T, -1.0, 1.0)
    cos_v = np.clip(wv @ hv.T, -1.0, 1.0)
    worst = np.degrees(np.arccos(np.minimum(cos_l, cos_v)))  # (M, N)
    nearest = np.argmin(worst, axis=1)
    error = worst[np.arange(len(wl)), nearest]
    return Match(np.where(error <= tolerance_deg, nearest, -1), error)


def derive(prescan, wanted_light: np.ndarray, wanted_view: np.ndarray, *, texture_factor: int = 1,
           tolerance_deg: float = MATCH_TOLERANCE_DEG):
    """The reduced database at the wanted pairs, made from the pre-scan.

    Returns ``(btf, match)``: an in-memory `btfrig.render.btf.BTF` whose image k shows
    pair k (the pre-scan's own image when it holds the pair, else the interpolation),
    texture side divided by `texture_factor`, and the `Match` that says which was which.
    """
    from btfrig.render.btf import from_arrays
    from btfrig.render.interpolate import resample

    match = match_pairs(prescan.light_dirs, prescan.view_dirs, wanted_light, wanted_view, tolerance_deg=tolerance_deg)
    missing = np.flatnonzero(match.source < 0)
    made = resample(prescan, wanted_light[missing], wanted_view[missing]) if len(missing) else None
    images = []
    made_at = {int(k): j for j, k in enumerate(missing)}
    for k, src in enumerate(match.source):
        images.append(prescan.image(int(src)) if src >= 0 else made.image(made_at[k]))
    btf = from_arrays(np.stack(images), np.asarray(wanted_light, float), np.asarray(wanted_view, float))
    if texture_factor > 1:
        btf = btf.downsampled(texture_factor)
    return btf, match


def direction_groups(directions_deg: np.ndarray, *, tolerance_deg: float = MATCH_TOLERANCE_DEG) -> np.ndarray:
    """A group label per row: rows within `tolerance_deg` of a group's first row share it."""
    vectors = unit_vectors(directions_deg)
    labels = np.full(len(vectors), -1)
    heads: list[np.ndarray] = []
    limit = np.cos(np.radians(tolerance_deg))
    for k, v in enumerate(vectors):
        for g, head in enumerate(heads):
            if float(v @ head) >= limit:
                labels[k] = g
                break
        else:
            labels[k] = len(heads)
            heads.append(v)
    return labels


def check_prescan(prescan, wanted_light: np.ndarray, wanted_view: np.ndarray, *, name: str,
                  tolerance_deg: float = MATCH_TOLERANCE_DEG) -> None:
    """Refuse a pre-scan too sparse to make a reduction from.

    A reduction must be a reduction: the pre-scan needs at least as many view
    directions as it has, and under every view at least as many lights (so that its
    directions are interpolated from a denser set, never extrapolated from a sparser
    one); the light-on-lens shift makes lights differ between views, so they are
    counted per view.
    """
    views = direction_groups(prescan.view_dirs, tolerance_deg=tolerance_deg)
    lights_per_view = np.bincount(views) if len(views) else np.zeros(0, int)
    want_views = direction_groups(wanted_view, tolerance_deg=tolerance_deg)
    n_views, n_lights = int(want_views.max()) + 1, int(np.bincount(want_views).max())
    hint = f"capture the pre-scan as {PRESCAN_PRODUCT} (btfrig plan --scheme {PRESCAN_PRODUCT})"
    if len(lights_per_view) < max(n_views, 3):
        raise StudyError(f"the pre-scan has {len(lights_per_view)} view directions, {name} has {n_views}: "
                         f"too few to make it from; {hint}")
    if int(lights_per_view.min()) < max(n_lights, 3):
        worst = int(np.argmin(lights_per_view))
        theta, phi = prescan.view_dirs[np.flatnonzero(views == worst)[0]]
        raise StudyError(f"the pre-scan has {int(lights_per_view.min())} light directions under view "
                         f"(θ {theta:.2f}°, φ {phi:.2f}°), {name} has {n_lights} per view: too few to make it "
                         f"from; {hint}")
