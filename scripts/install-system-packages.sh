#!/usr/bin/env bash
# Installs the Debian packages btfrig builds and tests with. Everything comes from
# Debian's archive: the AVR toolchain (gcc-avr 5.4, avr-libc), simavr for firmware in
# the loop, doctest for the firmware's native unit tests, clang's libFuzzer for the
# parser fuzz run, socat for pty plumbing, chromium for the browser test of the daemon's
# page (Playwright drives it; no browser is ever downloaded).
set -euo pipefail
packages=(
  gcc-avr avr-libc binutils-avr
  simavr libsimavr-dev libelf-dev pkg-config
  doctest-dev clang libclang-rt-14-dev
  socat python3-venv
  chromium
)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi
if [ "$(id -u)" -ne 0 ]; then
  echo "install-system-packages: missing Debian packages: ${missing[*]}" >&2
  echo "install-system-packages: run as root, or: sudo apt-get install ${missing[*]}" >&2
  exit 1
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -q
apt-get install -y -q --no-install-recommends "${missing[@]}"
