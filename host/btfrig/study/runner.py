"""`run_study`: the pre-scan and its reduced databases rendered and judged (thesis §5.2, §5.4).

1. Open the pre-scan (a processed dataset or a ground truth of the same layout) and the
   rig file it was captured with (the dataset's own rig.yaml; else the given or the
   default rig), and plan the pre-scan's product and each reduction on that rig: the
   plans give each database's acquisition time by the plan model
   (`btfrig.planning.planner.build_plan`) and, for a captured pre-scan, the achieved
   direction pairs it would have (a ground truth's are the schemes' own).
2. Refuse what cannot be judged, before anything is rendered or written: a report
   folder that exists, a pre-scan too sparse for a reduction, a scene that misses the
   sample.
3. Render the pre-scan and each reduction with the same scene; compare each with the
   pre-scan's render (`compare.compare`). With a ground truth, render it too and compare
   every database with it.
4. Choose: the smallest database whose VDP share stays under the threshold
   (`choose`), and write the report (`report.write_report`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from btfrig.errors import BtfrigError

from .candidates import (CANDIDATES, MATCH_TOLERANCE_DEG, PRESCAN_PRODUCT, Candidate, StudyError, check_prescan, derive,
                         nominal_pairs, planned_pairs)
from .compare import compare

# The default threshold on the VDP share (docs/study.md, "The threshold"): the thesis
# judged figure 5.9 by eye as "no significant perceivable difference" and states no
# number; 1 % of the surface's pixels seen with P > 0.75 is our reading of it.
DEFAULT_THRESHOLD = 0.01
# A scene whose surface fills less of the frame than this judges too few pixels.
MIN_SURFACE_SHARE = 0.01

Progress = Callable[[str, int, int], None]  # (what is being done, steps done, steps in all)


@dataclass
class Database:
    """One database of the study and its figures."""

    name: str
    product: str
    light_scheme: str
    view_scheme: str
    texture_shape: tuple[int, int]
    captures: int
    captured: int
    reconstructed: int
    acquisition_time_s: float
    saved_time_s: float = 0.0
    figures: dict = field(default_factory=dict)        # against the pre-scan's render
    truth_figures: dict | None = None                  # against the ground truth's render
    passes: bool | None = None
    texels: int = 0

    def as_dict(self) -> dict:
        return {"name": self.name, "product": self.product, "light_scheme": self.light_scheme,
                "view_scheme": self.view_scheme, "texture_shape": list(self.texture_shape), "captures": self.captures,
                "captured": self.captured, "reconstructed": self.reconstructed, "texels": self.texels,
                "acquisition_time_s": round(self.acquisition_time_s, 3), "saved_time_s": round(self.saved_time_s, 3),
                "figures": self.figures, "truth_figures": self.truth_figures, "passes": self.passes}


@dataclass
class StudyResult:
    """Everything the report shows: the databases, the chosen one, the pictures."""

    dataset: str
    scene: dict
    threshold: float
    tolerance_deg: float
    databases: list[Database]
    chosen: str
    renders: dict[str, np.ndarray]            # name -> displayed uint8 (H, W, 3)
    probability_maps: dict[str, np.ndarray]   # name -> VDP float32 (H, W) against the pre-scan
    truth_maps: dict[str, np.ndarray]         # name -> VDP float32 (H, W) against the truth
    mask: np.ndarray
    timings_s: dict[str, float]
    truth: str | None = None
    rig: str = ""
    search: dict | None = None                     # --search: the curve, the kept directions
    search_files: dict[str, bytes] = field(default_factory=dict)  # its scheme files

    def chosen_database(self) -> Database:
        return next(d for d in self.databases if d.name == self.chosen)


def choose(databases: list[Database], threshold: float) -> str:
    """The smallest database (fewest texels, then least acquisition time) whose VDP share
    stays under `threshold`; the pre-scan itself (the first) when none does.

    Examples
    --------
    >>> full = Database("BTF", "azari22:azari22", "azari22", "azari22", (256, 256), 484, 484, 0, 3600.0)
    >>> a = Database("BTF-A", "btf-a", "filipA", "filipA", (256, 256), 121, 100, 21, 900.0)
    >>> for d, share in ((full, 0.0), (a, 0.004)):
    ...     d.texels, d.figures = d.captures * 256 * 256, {"vdp_p75_share": share}
    >>> choose([full, a], 0.01), choose([full, a], 0.001)
    ('BTF-A', 'BTF')
    """
    for d in databases:
        d.passes = bool(d.figures.get("vdp_p75_share", np.inf) < threshold) if d is not databases[0] else True
    passing = [d for d in databases if d.passes]
    return min(passing, key=lambda d: (d.texels, d.acquisition_time_s)).name


def _quiet(step: str, done: int, total: int) -> None:
    pass


def _open(path: Path, what: str):
    from btfrig.render.btf import open_btf

    try:
        return open_btf(path)
    except BtfrigError as exc:
        text = " ".join(str(exc).split())
        raise StudyError(f"{what}: {text}" if str(path) in text else f"{what} {path}: {text}") from None
    except (OSError, ValueError, KeyError) as exc:
        raise StudyError(f"{what} {path}: cannot be read as a BTF ({type(exc).__name__}: {exc})") from None


def _rig(dataset: Path, rig_path: str | Path | None):
    from btfrig.rig import load_rig

    own = dataset / "rig.yaml" if dataset is not None else None
    return load_rig(own if own is not None and own.is_file() and rig_path is None else rig_path)


def _scene(scene):
    from btfrig.render.scene import Scene, load_scene

    if scene is None or scene == "sphere":
        return Scene.sphere()
    if scene == "patch":
        return Scene.patch()
    if isinstance(scene, (str, Path)):
        return load_scene(scene)
    return scene


def run_study(dataset: str | Path, *, scene=None, threshold: float = DEFAULT_THRESHOLD, out: str | Path | None = None,
              truth: str | Path | None = None, rig: str | Path | None = None,
              tolerance_deg: float = MATCH_TOLERANCE_DEG, candidates: tuple[Candidate, ...] = CANDIDATES,
              progress: Progress | None = None, write: bool = True, search: bool = False,
              search_budget_s: float | None = None, search_steps: int | None = None) -> StudyResult:
    """Run the sampling study on a pre-scan and write its report.

    Parameters
    ----------
    dataset : path
        The pre-scan: a processed dataset (textures.zarr) or a ground truth of that layout,
        best captured as azari22:azari22.
    scene : "sphere", "patch", a scene file or a `btfrig.render.scene.Scene`, keyword-only
        Default the thesis's section of a sphere at 1920 × 1080.
    threshold : float, keyword-only
        The largest VDP share (P > 0.75, surface pixels) a reduction may show; default
        `DEFAULT_THRESHOLD`.
    out : path, keyword-only
        The report folder; it must not exist. Default DATASET/study.
    truth : path, keyword-only
        A dense ground truth of the same fabric: every database is also compared with it.
    rig : path, keyword-only
        The rig file for the plans when the dataset carries none (a ground truth).
    progress : callable(step, done, total), keyword-only
    search : bool, keyword-only
        Also remove the pre-scan's directions one at a time while the VDP share stays
        under the threshold (`btfrig.study.search`); `search_budget_s` bounds its time,
        `search_steps` its removals.

    Returns
    -------
    StudyResult

    References
    ----------
    Azari, B. (2018). PhD thesis, §5.2 and §5.4, table 5.3 and figure 5.9.
    """
    from btfrig.planning.planner import build_plan
    from btfrig.render import render
    from btfrig.render.geometry import default_texture_scale

    from .report import check_out, write_report

    progress = progress or _quiet
    in_memory = hasattr(dataset, "light_dirs")  # a BTF already open (tests, the daemon's search)
    if in_memory and out is None and write:
        raise StudyError("a study of a BTF in memory needs an explicit report folder (out=...)")
    out = Path(out) if out is not None else Path(dataset) / "study"
    if not 0 < threshold < 1:
        raise StudyError(f"--threshold {threshold}: the VDP share threshold is a fraction between 0 and 1")
    if write:
        check_out(out)
    timings: dict[str, float] = {}
    started = time.perf_counter()
    total = 3 + 2 * len(candidates) + (1 + len(candidates) + 1 if truth else 0)
    step = 0

    def advance(what: str) -> None:
        nonlocal step
        progress(what, step, total)
        step += 1

    advance("planning")
    prescan = dataset if in_memory else _open(Path(dataset), "pre-scan")
    truth_btf = None if truth is None else truth if hasattr(truth, "light_dirs") else _open(Path(truth), "ground truth")
    the_rig = _rig(None if in_memory else Path(dataset), rig)
    the_scene = _scene(scene)
    base_scale = the_scene.texture_scale or default_texture_scale(the_scene)
    plans = {p: build_plan(the_rig, p) for p in [PRESCAN_PRODUCT, *[c.product for c in candidates]]}
    # Reductions are sampled as the pre-scan was: by the rig (achieved directions of their
    # plans) for a captured dataset or a BTF in memory, at the schemes' own directions for
    # a ground truth, which has no rig file.
    nominal = not in_memory and not (Path(dataset) / "rig.yaml").is_file()
    wanted = {c.name: nominal_pairs(c.product) if nominal else planned_pairs(plans[c.product]) for c in candidates}
    for c in candidates:
        check_prescan(prescan, *wanted[c.name], name=c.name, tolerance_deg=tolerance_deg)
        if c.texture_factor > 1 and min(prescan.texture_shape) // c.texture_factor < 16:
            raise StudyError(f"the pre-scan's textures are {prescan.texture_shape[0]}×{prescan.texture_shape[1]}; "
                             f"{c.name} divides them by {c.texture_factor}, leaving fewer than 16 texels a side")
    timings["plan_s"] = time.perf_counter() - started

    advance("rendering the pre-scan")
    t0 = time.perf_counter()
    reference = render(prescan, the_scene)
    mask = np.asarray(reference.mask, bool)
    if mask.mean() < MIN_SURFACE_SHARE:
        raise StudyError(f"the scene misses the sample: {mask.mean():.2%} of its {mask.shape[1]}×{mask.shape[0]} "
                         f"pixels show the surface (at least {MIN_SURFACE_SHARE:.0%} needed); aim the camera at it")
    renders = {"BTF": reference.srgb()}
    timings["render_s"] = time.perf_counter() - t0
    prescan_plan = plans[PRESCAN_PRODUCT]
    full = Database("BTF", PRESCAN_PRODUCT, prescan_plan.light_scheme, prescan_plan.view_scheme,
                    tuple(prescan.texture_shape), len(prescan.light_dirs), len(prescan.light_dirs), 0,
                    prescan_plan.total_time_s, figures={"vdp_p75_share": 0.0, "vdp_p95_share": 0.0,
                                                       "vabiqm_p75_share": 0.0, "ssim": 1.0})
    databases = [full]
    maps: dict[str, np.ndarray] = {}
    timings["derive_s"] = timings["compare_s"] = 0.0
    for c in candidates:
        advance(f"rendering {c.name}")
        t0 = time.perf_counter()
        btf, match = derive(prescan, *wanted[c.name], texture_factor=c.texture_factor, tolerance_deg=tolerance_deg)
        timings["derive_s"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        # The same fabric on the same surface: fewer texels each cover more of it.
        scene_c = the_scene.model_copy(update={"texture_scale": base_scale / c.texture_factor})
        renders[c.name] = render(btf, scene_c).srgb()
        timings["render_s"] += time.perf_counter() - t0
        advance(f"comparing {c.name}")
        t0 = time.perf_counter()
        result = compare(renders["BTF"], renders[c.name], mask)
        timings["compare_s"] += time.perf_counter() - t0
        plan = plans[c.product]
        databases.append(Database(c.name, c.product, plan.light_scheme, plan.view_scheme, tuple(btf.texture_shape),
                                  len(plan.captures), match.captured, match.reconstructed, plan.total_time_s,
                                  prescan_plan.total_time_s - plan.total_time_s, figures=result.figures()))
        maps[c.name] = result.probability_map
    for d in databases:
        d.texels = d.captures * int(np.prod(d.texture_shape))

    truth_maps: dict[str, np.ndarray] = {}
    if truth_btf is not None:
        advance("rendering the ground truth")
        t0 = time.perf_counter()
        truth_render = render(truth_btf, the_scene)
        truth_mask = np.asarray(truth_render.mask, bool)
        renders["truth"] = truth_render.srgb()
        timings["render_s"] += time.perf_counter() - t0
        for d in databases:
            advance(f"comparing {d.name} with the ground truth")
            t0 = time.perf_counter()
            result = compare(renders["truth"], renders[d.name], truth_mask & mask)
            d.truth_figures = result.figures()
            truth_maps[d.name] = result.probability_map
            timings["compare_s"] += time.perf_counter() - t0

    search_result, search_files = None, {}
    if search:
        t0 = time.perf_counter()
        search_result, search_files = _search(prescan, plans[PRESCAN_PRODUCT], nominal, reference=renders["BTF"],
                                              mask=mask, scene=the_scene, threshold=threshold,
                                              tolerance_deg=tolerance_deg, budget_s=search_budget_s,
                                              steps=search_steps, progress=progress)
        timings["search_s"] = time.perf_counter() - t0

    chosen = choose(databases, threshold)
    result = StudyResult("(in memory)" if in_memory else str(dataset), the_scene.model_dump(mode="json"), threshold,
                         tolerance_deg, databases, chosen, renders, maps, truth_maps, mask, timings,
                         None if truth is None else "(in memory)" if hasattr(truth, "light_dirs") else str(truth),
                         str(the_rig.path), search_result, search_files)
    advance("writing the report")
    timings["total_s"] = time.perf_counter() - started
    if write:
        t0 = time.perf_counter()
        write_report(result, out)
        timings["report_s"] = time.perf_counter() - t0
    timings["total_s"] = time.perf_counter() - started
    progress("done", total, total)
    return result


def _search(prescan, prescan_plan, nominal: bool, *, reference, mask, scene, threshold, tolerance_deg, budget_s, steps,
            progress):
    """Run `search.search` on the pre-scan's own images; (report entry, scheme files)."""
    from btfrig.planning.schemes import product
    from btfrig.render import render

    from .search import DEFAULT_BUDGET_S, image_indices, scheme_yaml, search

    prod = product(PRESCAN_PRODUCT)
    if nominal:
        light, view = nominal_pairs(PRESCAN_PRODUCT)
        nl, nv = len(prod.light), len(prod.view)
        light_index, view_index = np.repeat(np.arange(nl), nv), np.tile(np.arange(nv), nl)
    else:
        light, view = planned_pairs(prescan_plan)
        light_index = np.array([c.light_index for c in prescan_plan.captures])
        view_index = np.array([c.view_index for c in prescan_plan.captures])
    images, light_of, view_of = image_indices(prescan, light_index, view_index, light, view,
                                              tolerance_deg=tolerance_deg)

    def share_of(indices) -> float:
        return compare(reference, render(prescan.subset(indices), scene).srgb(), mask, metrics=("vdp",)).vdp_p75_share

    found = search(prescan, images, light_of, view_of, share_of=share_of, threshold=threshold,
                   budget_s=DEFAULT_BUDGET_S if budget_s is None else budget_s, max_steps=steps,
                   progress=lambda what, done, total: progress(what, done, total))
    note = (f"found by btfrig study --search: {len(found.lights)} of the {len(prod.light)} {prod.light.name} "
            "lights")
    files = {"search-lights.yaml": scheme_yaml("search-lights", prod.light.directions[found.lights], note),
             "search-views.yaml": scheme_yaml("search-views", prod.view.directions[found.views],
                                              note.replace("lights", "views").replace(prod.light.name, prod.view.name))}
    entry = {"product": "search-lights.yaml:search-views.yaml", "lights": len(found.lights), "views": len(found.views),
             "captures": found.curve[-1]["captures"], "vdp_p75_share": found.curve[-1]["vdp_p75_share"],
             "curve": found.curve, "images": found.images, "stopped": found.stopped, "evaluations": found.evaluations,
             "seconds": round(found.seconds, 1)}
    return entry, files
