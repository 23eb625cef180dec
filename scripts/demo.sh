#!/usr/bin/env bash
# The main job: an end-to-end capture on the simulator. Plans filipA x filipA (121
# captures) on the default rig, captures it with `btfrig session run` on the real
# firmware in simavr with the synthetic camera, decodes every RAW with rawpy, and writes
# build/demo/ (plan.yaml, plan.png, dataset/ with raw/*.dng, contact-sheet.png, summary.json).
# Extra arguments go to scripts/demo.py (e.g. --scheme btf-a, --twin).
set -euo pipefail
cd "$(dirname "$0")/.."
exec .venv/bin/python scripts/demo.py "$@"
