#!/usr/bin/env bash
# btf-extractor (PyPI), the reader our UBO2003 export is tested against, in its own venv:
# its 1.7.0 sdist pins numpy < 2 (btfrig runs on numpy 2) and only builds without build
# isolation, with Cython < 3 and poetry-core present. The test suite runs it as a
# separate interpreter (tests/test_processing_sim.py).
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=build/btf-extractor-venv
if "$VENV/bin/python" -c "import btf_extractor" 2>/dev/null; then
    exit 0
fi
rm -rf "$VENV"
python3 -m venv "$VENV"
"$VENV/bin/pip" install -q "numpy==1.26.*" "Cython<3" poetry-core setuptools wheel
"$VENV/bin/pip" install -q --no-build-isolation "btf-extractor==1.7.0"
"$VENV/bin/python" -c "import btf_extractor"
