"""`btfrig study --search`: remove the pre-scan's directions one at a time while nothing shows.

Beyond the four fixed reductions: starting from the whole pre-scan, each step removes the
one light direction or view direction (of the pre-scan's product, e.g. azari22 ×
azari22) whose loss raises the VDP share least, for as long as the share stays under
the threshold. A database is a subset of the pre-scan's own images (those whose light
and view are both kept), so nothing is interpolated but what the renderer interpolates
anyway. Each candidate is judged by the VDP share alone, the study's criterion.

Greedy, and lazily so: every removal is judged once at the start; after that only the
best candidate is judged again on the current set, and taken if it is still at least as
good as the others' earlier figures (a removal seldom gets cheaper as others go, so the
stale figures are a fair order; Minoux 1978's accelerated greedy). The search stops at
the threshold, at three lights or three views (the interpolation's triangle), or at its
time budget, and says which.

The result is two scheme files (`search-lights.yaml`, `search-views.yaml`, explicit
directions of the product's own schemes) that `btfrig plan --scheme L:V` takes, and the
curve of captures against VDP share for the report.
"""

from __future__ import annotations

import heapq
import time
from dataclasses import dataclass, field

import numpy as np

from .candidates import match_pairs
from .compare import SEEN_PROBABILITY

MIN_DIRECTIONS = 3
DEFAULT_BUDGET_S = 600.0


@dataclass
class SearchResult:
    lights: list[int]                 # kept indices into the light scheme
    views: list[int]                  # kept indices into the view scheme
    curve: list[dict] = field(default_factory=list)  # {captures, vdp_p75_share, removed}
    images: list[int] = field(default_factory=list)  # the pre-scan images the result keeps
    stopped: str = ""
    evaluations: int = 0
    seconds: float = 0.0


def image_indices(prescan, light_index: np.ndarray, view_index: np.ndarray, wanted_light, wanted_view,
                  *, tolerance_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(image, light index, view index) of every pre-scan image that is one of the product's pairs."""
    match = match_pairs(prescan.light_dirs, prescan.view_dirs, wanted_light, wanted_view, tolerance_deg=tolerance_deg)
    held = match.source >= 0
    return match.source[held], np.asarray(light_index)[held], np.asarray(view_index)[held]


def search(prescan, images: np.ndarray, light_of: np.ndarray, view_of: np.ndarray, *, share_of, threshold: float,
           budget_s: float = DEFAULT_BUDGET_S, max_steps: int | None = None, progress=None) -> SearchResult:
    """Greedy removal of light or view directions (see the module docstring).

    `share_of(image_indices) -> float` renders the pre-scan's images at those indices and
    gives the VDP share against the pre-scan's render.
    """
    started = time.perf_counter()
    lights, views = set(light_of.tolist()), set(view_of.tolist())
    result = SearchResult(sorted(lights), sorted(views))
    result.curve.append({"captures": int(len(images)), "vdp_p75_share": 0.0, "removed": None})

    def kept(ls, vs) -> np.ndarray:
        return images[np.isin(light_of, list(ls)) & np.isin(view_of, list(vs))]

    def judge(move) -> float:
        kind, k = move
        ls, vs = (lights - {k}, views) if kind == "light" else (lights, views - {k})
        result.evaluations += 1
        return float(share_of(kept(ls, vs)))

    def removable(move) -> bool:
        kind, k = move
        pool = lights if kind == "light" else views
        return k in pool and len(pool) > MIN_DIRECTIONS

    def out_of_time() -> bool:
        return time.perf_counter() - started > budget_s

    heap: list[tuple[float, tuple[str, int]]] = []
    for move in [("light", k) for k in sorted(lights)] + [("view", k) for k in sorted(views)]:
        if out_of_time():
            break
        if removable(move):
            heapq.heappush(heap, (judge(move), move))
        if progress:
            progress(f"search: judging every removal ({result.evaluations})", result.evaluations, 0)
    steps = 0
    while True:
        heap = [(s, m) for s, m in heap if removable(m)]
        heapq.heapify(heap)
        if not heap:
            result.stopped = f"{MIN_DIRECTIONS} lights and {MIN_DIRECTIONS} views are the fewest the interpolation takes"
            break
        if out_of_time():
            result.stopped = f"the time budget ({budget_s:.0f} s) ran out"
            break
        if max_steps is not None and steps >= max_steps:
            result.stopped = f"{max_steps} steps, as asked"
            break
        _, move = heapq.heappop(heap)
        fresh = judge(move)
        if heap and fresh > heap[0][0]:
            heapq.heappush(heap, (fresh, move))  # got worse than another's figure: judge that one first
            continue
        if fresh >= threshold:
            result.stopped = f"every further removal shows a VDP share of at least {fresh:.4f} (threshold {threshold})"
            break
        kind, k = move
        (lights if kind == "light" else views).discard(k)
        steps += 1
        result.curve.append({"captures": int(len(kept(lights, views))), "vdp_p75_share": fresh,
                             "removed": {"kind": kind, "index": int(k)}})
        if progress:
            progress(f"search: {len(result.curve) - 1} removed, VDP share {fresh:.4f}", result.evaluations, 0)
    result.lights, result.views = sorted(lights), sorted(views)
    result.images = sorted(int(i) for i in kept(lights, views))
    result.seconds = time.perf_counter() - started
    return result


def scheme_yaml(name: str, directions: np.ndarray, note: str) -> bytes:
    """A scheme file (docs/sampling-schemes.md) of explicit directions."""
    lines = [f"name: {name}", f"description: {note!r}", "directions:"]
    for theta, phi in directions:
        lines.append(f"  - {{theta: {float(theta)!r}, phi: {float(0.0 if theta == 0 else phi)!r}}}")
    return ("\n".join(lines) + "\n").encode()


def curve_svg(curve: list[dict], threshold: float, width: int = 480, height: int = 240) -> str:
    """The captures-vs-VDP-share curve as an inline SVG (the report stays self-contained)."""
    if not curve:
        return ""
    pad = 40
    xs = [c["captures"] for c in curve]
    top = max(threshold * 1.2, max(c["vdp_p75_share"] for c in curve), 1e-6)
    x_of = lambda n: pad + (width - 2 * pad) * (1 - (n - min(xs)) / max(max(xs) - min(xs), 1))  # noqa: E731
    y_of = lambda s: height - pad - (height - 2 * pad) * s / top  # noqa: E731
    points = " ".join(f"{x_of(c['captures']):.1f},{y_of(c['vdp_p75_share']):.1f}" for c in curve)
    return (f"<svg xmlns='http://www.w3.org/2000/svg' width='{width}' height='{height}' class='curve'>"
            f"<line x1='{pad}' y1='{y_of(threshold):.1f}' x2='{width - pad}' y2='{y_of(threshold):.1f}' "
            f"stroke='#c62828' stroke-dasharray='4 3'/>"
            f"<polyline fill='none' stroke='#1565c0' stroke-width='2' points='{points}'/>"
            f"<text x='{pad}' y='{height - 10}' font-size='12'>captures: {max(xs)} → {min(xs)}</text>"
            f"<text x='{pad}' y='14' font-size='12'>VDP share (P &gt; {SEEN_PROBABILITY}); dashed: threshold "
            f"{threshold}</text></svg>")
