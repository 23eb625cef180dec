#!/usr/bin/env bash
# Installs OctoPrint from PyPI into its own venv under build/ (it pins its own versions
# of Flask, Tornado and friends, so it must not share btfrig's venv). The OctoPrint test
# (tests/test_octoprint.py) runs it headless against the simulated rigs.
#   scripts/install-octoprint.sh [VENV]     default: build/octoprint-venv
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${1:-build/octoprint-venv}"
version_spec='OctoPrint>=1.11,<1.12'
if [ -x "$venv/bin/octoprint" ] && "$venv/bin/python" -c 'import octoprint' 2>/dev/null; then
  exit 0
fi
python3 -m venv "$venv"
"$venv/bin/pip" install -q --upgrade pip
"$venv/bin/pip" install -q "$version_spec"
"$venv/bin/octoprint" --version
