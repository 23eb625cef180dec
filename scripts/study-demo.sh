#!/usr/bin/env bash
# The sampling study end to end on the simulator, at the camera's full resolution: an
# azari22 x azari22 pre-scan (484 captures) planned, captured with `btfrig session run`
# on the real firmware in simavr with the synthetic camera, processed (scripts/demo.py),
# then `btfrig study` on it and `btfrig plan --from-study` from its report. Writes
# build/study-demo/ (dataset/, study/index.html, full-plan.yaml). Extra arguments go to
# scripts/demo.py (e.g. --twin).
set -euo pipefail
cd "$(dirname "$0")/.."
out=build/study-demo
.venv/bin/python scripts/demo.py --scheme azari22:azari22 --out "$out" "$@"
rm -rf "$out/study" "$out/full-plan.yaml"
.venv/bin/btfrig study "$out/dataset" --out "$out/study"
.venv/bin/btfrig plan --from-study "$out/study" --out "$out/full-plan.yaml"
echo "study-demo: report $out/study/index.html, plan $out/full-plan.yaml"
