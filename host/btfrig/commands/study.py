"""`btfrig study DATASET`: which reduced sampling shows no visible difference (thesis §5.2, §5.4).

    btfrig study DATASET [--scene sphere|patch|SCENE.yaml] [--threshold P] [--out REPORT_DIR] [--truth DIR]

Derives BTF-A, BTF-B, BTF-C and BTF-R from an azari22 × azari22 pre-scan, renders the
pre-scan and each of them with the same scene, compares them with the VDP, VABIQM and
SSIM, and names the smallest one whose VDP share (surface pixels with P > 0.75) stays
under the threshold. Writes REPORT_DIR (default DATASET/study): index.html, report.json
and the images. `btfrig plan --from-study REPORT_DIR` plans the full acquisition from it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from btfrig.errors import BtfrigError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("study", help="the sampling study: a pre-scan against BTF-A/B/C/R, judged by the VDP",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dataset", type=Path, metavar="DATASET", help="the processed pre-scan (or a ground truth folder)")
    p.add_argument("--scene", default="sphere", metavar="sphere|patch|FILE",
                   help="the thesis's section of a sphere (default), a flat patch in perspective, or a scene .yaml")
    p.add_argument("--threshold", type=float, default=None, metavar="P",
                   help="largest VDP share a reduction may show (default 0.01, docs/study.md)")
    p.add_argument("--out", type=Path, default=None, metavar="REPORT_DIR", help="report folder, must not exist "
                                                                              "(default DATASET/study)")
    p.add_argument("--truth", type=Path, default=None, metavar="DIR",
                   help="a dense ground truth of the fabric (btfrig sim truth): compare every database with it too")
    p.add_argument("--rig", type=Path, default=None, metavar="FILE",
                   help="rig file for the acquisition times when DATASET has no rig.yaml (default rig)")
    p.add_argument("--search", action="store_true",
                   help="also remove the pre-scan's light or view directions one at a time while the VDP share stays "
                        "under the threshold; writes REPORT_DIR/search-lights.yaml and search-views.yaml")
    p.add_argument("--search-budget", type=float, default=None, metavar="S",
                   help="seconds the search may take (default 600)")
    p.add_argument("--json", action="store_true", help="print report.json's summary instead of a table")
    p.set_defaults(func=run)


def _progress(enabled: bool):
    from contextlib import nullcontext

    if not enabled:
        return None, nullcontext()
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    bar = Progress(TextColumn("{task.description:<42}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                   TimeElapsedColumn(), console=Console(stderr=True), transient=True)
    task = bar.add_task("study", total=None)

    def update(step: str, done: int, total: int) -> None:
        bar.update(task, description=step, completed=done, total=total)

    return update, bar


def run(args: argparse.Namespace) -> int:
    from btfrig.study import DEFAULT_THRESHOLD, run_study
    from btfrig.study.report import report_dict

    update, shown = _progress(not args.json and sys.stderr.isatty())
    try:
        with shown:
            result = run_study(args.dataset, scene=args.scene, out=args.out, truth=args.truth, rig=args.rig,
                               threshold=DEFAULT_THRESHOLD if args.threshold is None else args.threshold,
                               progress=update, search=args.search, search_budget_s=args.search_budget)
    except BtfrigError as exc:
        print(f"btfrig study: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"btfrig study: error: cannot write {exc.filename or 'the report'}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    out = args.out or args.dataset / "study"
    if args.json:
        summary = report_dict(result)
        print(json.dumps({"report": str(out), "chosen": summary["chosen"], "databases": summary["databases"]}))
        return 0
    for d in result.databases:
        f = d.figures
        print(f"{d.name:6} {d.light_scheme}×{d.view_scheme:8} {d.texture_shape[0]:4}² {d.captures:4} captures "
              f"({d.reconstructed} reconstructed)  VDP {f['vdp_p75_share']:.4f}  VABIQM {f['vabiqm_p75_share']:.4f}  "
              f"SSIM {f['ssim']:.4f}  saves {d.saved_time_s / 3600:.2f} h" + ("  <- chosen" if d.name == result.chosen else ""))
    if result.search:
        found = result.search
        print(f"search: {found['lights']} lights × {found['views']} views = {found['captures']} captures, VDP share "
              f"{found['vdp_p75_share']:.4f} ({found['stopped']}); plan it with: btfrig plan --scheme "
              f"{out}/search-lights.yaml:{out}/search-views.yaml")
    print(f"report written to {out}/index.html; plan it with: btfrig plan --from-study {out}")
    return 0
