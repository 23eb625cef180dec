"""`btfrig export DATASET --format ubo2003|npz|tiff -o PATH`: the processed textures for other tools.

ubo2003: the Bonn database's zip layout (btf-extractor reads it); npz: `images` and
`angles` arrays; tiff: one 16-bit linear TIFF per capture into the folder PATH.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("export", help="export a processed dataset (UBO2003 zip, .btf.npz, TIFFs)", description=__doc__)
    p.add_argument("dataset", type=Path, metavar="DATASET")
    p.add_argument("--format", required=True, choices=("ubo2003", "npz", "tiff"))
    p.add_argument("-o", "--out", required=True, type=Path, metavar="PATH")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from btfrig.commands.process import progress_bar
    from btfrig.processing.exports import EXPORTERS

    update, shown = progress_bar(not args.quiet, f"export {args.format}")
    with shown:
        n = EXPORTERS[args.format](args.dataset, args.out, progress=update)
    print(f"{args.format}: {n} captures -> {args.out}")
    return 0
