# btfrig: one entry point for setting up, building and testing on a fresh Debian machine.
#   make demo   set everything up, then run the main job (see README)
#   make test   set everything up, then run every test tier CI runs
SHELL := /bin/bash
VENV  ?= .venv
PY    := $(VENV)/bin/python
PIP   := $(VENV)/bin/pip
PIO   := $(VENV)/bin/pio
STAMP := build/.stamp

.PHONY: setup system venv octoprint firmware firmware-test fuzz-smoke harness btf-extractor test test-python demo study-demo bench clean

setup: system venv

system: $(STAMP)/system
$(STAMP)/system: scripts/install-system-packages.sh
	scripts/install-system-packages.sh
	@mkdir -p $(STAMP) && touch $@

venv: $(STAMP)/venv
$(STAMP)/venv: pyproject.toml | $(STAMP)/system
	test -x $(PY) || python3 -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q -e '.[dev]'
	# Printrun's host core (printcore) is used headless; its GUI deps are not wanted.
	$(PIP) install -q --no-deps Printrun
	@mkdir -p $(STAMP) && touch $@

# OctoPrint from PyPI in its own venv (it pins its own Flask/Tornado), for the OctoPrint
# test (tests/test_octoprint.py): build/octoprint-venv.
octoprint: $(STAMP)/octoprint
$(STAMP)/octoprint: scripts/install-octoprint.sh | $(STAMP)/system
	scripts/install-octoprint.sh
	@mkdir -p $(STAMP) && touch $@

# The firmware, built offline through PlatformIO with our local platform (see
# firmware/README.md); the result lands at build/firmware.elf and build/firmware.hex.
firmware: setup
	scripts/build-firmware.sh

# Native unit tests of the firmware's pure logic (doctest, host compiler).
firmware-test: setup
	scripts/test-firmware-native.sh

# A short libFuzzer run over the G-code parser and line protocol.
fuzz-smoke: setup
	scripts/fuzz-firmware.sh --smoke

# The simavr harness that runs the real firmware ELF.
harness: setup
	$(MAKE) -C simulator/simavr

# The reader the UBO2003 export is checked against, in its own venv (it pins numpy < 2).
btf-extractor: setup
	scripts/install-btf-extractor.sh

test-python: setup firmware harness octoprint btf-extractor
	$(PY) -m pytest -q tests --ignore=tests/bench

test: firmware-test fuzz-smoke test-python

demo: setup firmware harness
	scripts/demo.sh

# The sampling study on an azari22 x azari22 pre-scan captured and processed on the
# simulator at full camera resolution (docs/study.md; about half an hour here).
study-demo: setup firmware harness
	scripts/study-demo.sh

bench: setup firmware harness
	$(PY) -m pytest -q tests/bench -p no:cacheprovider -s

clean:
	rm -rf build .pio
