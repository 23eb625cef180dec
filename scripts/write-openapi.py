#!/usr/bin/env python3
"""Writes the daemon's OpenAPI schema to docs/rest-api.json (a test checks it is current)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from btfrig.atomic_file import write_atomic
from btfrig.daemon.app import create_app


def main() -> int:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[1] / "docs" / "rest-api.json"
    schema = create_app(None, "unused").openapi()  # the schema needs no rig
    write_atomic(out, (json.dumps(schema, indent=2, sort_keys=True) + "\n").encode())
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
