"""The `btfrig` command line: one subcommand per module in `btfrig.commands`.

Each command module exposes ``register(subparsers)``, which adds its parser and sets
``func`` to a callable taking the parsed arguments and returning an exit code.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# Order is the order of `btfrig --help`.
COMMAND_MODULES = ("plan", "session", "serve", "sim", "iqm")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="btfrig", description=__doc__.splitlines()[0])
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        module = importlib.import_module(f"btfrig.commands.{name}")
        module.register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
