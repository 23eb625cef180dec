"""The `btfrig` command line: one subcommand per module in `btfrig.commands`.

Each command module exposes ``register(subparsers)``, which adds its parser and sets
``func`` to a callable taking the parsed arguments and returning an exit code.
Distributions outside the host package (the simulator's `btfrig sim`) add subcommands
through the ``btfrig.commands`` entry-point group, which names such a ``register``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from importlib.metadata import entry_points

# Order is the order of `btfrig --help`; entry-point commands follow, by name.
COMMAND_MODULES = ("plan", "session", "rig", "camera", "serve", "calibrate", "process", "export", "iqm", "study")
ENTRY_POINT_GROUP = "btfrig.commands"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="btfrig", description=__doc__.splitlines()[0])
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        module = importlib.import_module(f"btfrig.commands.{name}")
        module.register(subparsers)
    plugins = {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}  # one per name, if installed twice
    for name in sorted(plugins):
        plugins[name].load()(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
