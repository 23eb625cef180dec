"""`btfrig process DATASET`: every stored capture to a normtexture in DATASET/textures.zarr.

    btfrig process DATASET --calibration CALIBRATION_DIR [--scheduler ADDRESS] [--workers N] [--follow]

Idempotent (a capture done with the same calibration is not redone), resumes after a
crash, and reprocesses everything given another calibration. `--follow` keeps going
while the session captures, until its journal says it stopped. `--scheduler` runs the
frames on a Dask distributed cluster instead of a local process pool (docs/processing.md).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from btfrig.errors import BtfrigError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("process", help="process a dataset's RAW frames into registered normtextures (textures.zarr)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dataset", type=Path, metavar="DATASET")
    p.add_argument("--calibration", type=Path, default=None, metavar="DIR", help="calibration directory (default: the one used last time)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="Dask distributed scheduler, e.g. tcp://10.0.0.5:8786")
    p.add_argument("--workers", type=int, default=None, help="local process pool size (default: CPU count)")
    p.add_argument("--size", type=int, default=None,
                   help="normtexture side in texels (default: as the plan asks, else 1024)")
    p.add_argument("--tile-size", type=int, default=None,
                   help="side of the tileable crop in texels (default: as the plan asks, else 256)")
    p.add_argument("--follow", action="store_true", help="keep processing while the session captures, until it stops")
    p.add_argument("--feed", action="store_true",
                   help="(for `btfrig session run --process`) look again at each line on stdin, end at its EOF; "
                        "print the calibration as a JSON line first")
    p.add_argument("--json", action="store_true", help="print a JSON summary instead of a progress bar")
    p.set_defaults(func=run)


def progress_bar(enabled: bool, label: str):
    """A rich progress bar as a (done, total) callback, and the context that shows it."""
    from contextlib import nullcontext

    if not enabled:
        return None, nullcontext()
    from rich.progress import Progress

    bar = Progress(transient=False)
    task = bar.add_task(label, total=None)

    def update(done: int, total: int) -> None:
        bar.update(task, completed=done, total=total)

    return update, bar


def _stdin_wake() -> bool:
    """Blocks until the session runner says a frame was stored (a line; True), or that
    none more will be (EOF; False). Lines already waiting are read too: one pass takes
    every frame stored so far."""
    import select
    import sys

    if not sys.stdin.readline():
        return False
    while select.select([sys.stdin], [], [], 0)[0]:
        if not sys.stdin.readline():
            return False
    return True


def run(args: argparse.Namespace) -> int:
    from btfrig.processing.pipeline import process_dataset

    if args.workers is not None and args.workers < 1:
        raise BtfrigError(f"--workers must be at least 1, got {args.workers}")
    wake = on_calibration = None
    if args.feed:
        args.json = True
        wake = _stdin_wake

        def on_calibration(cal: dict) -> None:
            print(json.dumps({"calibration": cal}), flush=True)

    update, shown = progress_bar(not args.json, f"processing {args.dataset}")
    try:
        with shown:
            summary = process_dataset(args.dataset, args.calibration, scheduler=args.scheduler, workers=args.workers,
                                      size=args.size, tile_size=args.tile_size, follow=args.follow, progress=update, wake=wake,
                                      on_calibration=on_calibration)
    except BtfrigError as exc:  # a calibration or dataset it cannot use: one line, not a traceback
        print(f"btfrig process: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    report = {"processed": len(summary.processed), "already_done": len(summary.skipped),
              "failed": {str(k): v for k, v in summary.failed.items()}}
    if args.json:
        print(json.dumps(report))
    else:
        print(f"processed {report['processed']}, already done {report['already_done']}, failed {len(summary.failed)}")
        for capture, error in sorted(summary.failed.items()):
            print(f"  capture {capture}: {error}")
    return 1 if summary.failed else 0
