"""`btfrig process DATASET`: every stored capture to a normtexture in DATASET/textures.zarr.

    btfrig process DATASET --calibration CALIBRATION_DIR [--scheduler ADDRESS] [--workers N] [--follow]
                           [--redo all|CAPTURES]

Idempotent (a capture done with the same calibration, and held by the store, is not
redone), resumes after a crash, and reprocesses everything given another calibration.
A capture the processing journal calls done but textures.zarr does not hold is redone,
and the command says so. `--redo` processes captures again on request (all, or a list
such as 3,7,10-12). `--follow` keeps going while the session captures, until its journal
says it stopped. `--scheduler` runs the frames on a Dask distributed cluster instead of
a local process pool (docs/processing.md, "On a Dask cluster").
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
    p.add_argument("--scheduler-timeout", type=float, default=10.0, metavar="S",
                   help="seconds the scheduler, then its first worker, may take to answer (default 10)")
    p.add_argument("--workers", type=int, default=None, help="local process pool size (default: CPU count)")
    p.add_argument("--redo", type=redo_captures, default=None, metavar="all|CAPTURES",
                   help="process these captures again: 'all', or indices and ranges such as 3,7,10-12")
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


def redo_captures(text: str):
    """`--redo`'s value: "all", or capture indices and inclusive ranges ("3,7,10-12")."""
    if text.strip().lower() == "all":
        return "all"
    out: set[int] = set()
    for part in text.split(","):
        lo, sep, hi = part.strip().partition("-")
        try:
            first, last = int(lo), int(hi) if sep else int(lo)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{part.strip()!r} is not a capture index or range (give 'all', "
                                             "or e.g. 3,7,10-12)") from None
        if first < 0 or last < first:
            raise argparse.ArgumentTypeError(f"{part.strip()!r}: give a range as LOW-HIGH of indices from 0")
        out.update(range(first, last + 1))
    return sorted(out)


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

    if not args.scheduler_timeout > 0:
        raise BtfrigError(f"--scheduler-timeout must be above 0 s, got {args.scheduler_timeout:g}")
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
                                      size=args.size, tile_size=args.tile_size, follow=args.follow, progress=update,
                                      wake=wake, on_calibration=on_calibration, redo=args.redo,
                                      scheduler_timeout_s=args.scheduler_timeout)
    except BtfrigError as exc:  # a calibration or dataset it cannot use: one line, not a traceback
        print(f"btfrig process: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    report = {"processed": len(summary.processed), "already_done": len(summary.skipped),
              "redone": {str(k): v for k, v in sorted(summary.redone.items())},
              "failed": {str(k): v for k, v in summary.failed.items()}}
    if args.json:
        print(json.dumps(report))
    else:
        print(f"processed {report['processed']}, already done {report['already_done']}, failed {len(summary.failed)}")
        for why, captures in _by_reason(summary.redone).items():
            print(f"  redone {len(captures)} the journal called done ({why}): captures {_ranges(captures)}")
        for capture, error in sorted(summary.failed.items()):
            print(f"  capture {capture}: {error}")
    return 1 if summary.failed else 0


def _by_reason(redone: dict[int, str]) -> dict[str, list[int]]:
    out: dict[str, list[int]] = {}
    for capture, why in sorted(redone.items()):
        out.setdefault(why, []).append(capture)
    return out


def _ranges(captures: list[int]) -> str:
    """[0, 1, 2, 5] -> '0-2,5'."""
    parts, start = [], None
    for i, c in enumerate(captures):
        start = c if start is None else start
        if i + 1 == len(captures) or captures[i + 1] != c + 1:
            parts.append(str(c) if c == start else f"{start}-{c}")
            start = None
    return ",".join(parts)
