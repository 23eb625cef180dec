#!/usr/bin/env bash
# Build the firmware offline through PlatformIO (env mega2560_offline) and leave
# build/firmware.elf and build/firmware.hex. Everything PlatformIO writes stays in
# build/ (core dir build/pio-core, build dir build/pio).
#
#   scripts/build-firmware.sh                          the default rig (rig_defaults.h as committed)
#   scripts/build-firmware.sh --rig FILE --out DIR     a firmware for another rig file: the
#       sources are copied to DIR/project, rig_defaults.h is generated there from FILE, and
#       DIR/firmware.elf and DIR/firmware.hex are left; the tree is not touched.
set -euo pipefail
cd "$(dirname "$0")/.."
RIG="" OUT=""
while [ $# -gt 0 ]; do
    case "$1" in
        --rig) RIG="$2"; shift 2 ;;
        --out) OUT="$2"; shift 2 ;;
        *) echo "build-firmware.sh: unknown option $1 (use --rig FILE --out DIR)" >&2; exit 2 ;;
    esac
done
if { [ -n "$RIG" ] && [ -z "$OUT" ]; } || { [ -z "$RIG" ] && [ -n "$OUT" ]; }; then
    echo "build-firmware.sh: --rig and --out go together" >&2
    exit 2
fi
source firmware/tools/pio-env.sh
PIO="$(cd "$(dirname "$PIO")" && pwd)/$(basename "$PIO")"
if [ -z "$RIG" ]; then
    "$PIO" run -e mega2560_offline
    cp build/pio/mega2560_offline/firmware.elf build/firmware.elf
    cp build/pio/mega2560_offline/firmware.hex build/firmware.hex
    avr-size -C --mcu=atmega2560 build/firmware.elf
    exit 0
fi
[ -f "$RIG" ] || { echo "build-firmware.sh: rig file $RIG: no such file" >&2; exit 2; }
mkdir -p "$OUT"
OUT="$(cd "$OUT" && pwd)"
PROJECT="$OUT/project"
rm -rf "$PROJECT"
mkdir -p "$PROJECT/firmware"
cp platformio.ini "$PROJECT/"
cp -r firmware/src firmware/boards firmware/pio "$PROJECT/firmware/"
.venv/bin/python firmware/tools/gen_rig_defaults.py --rig "$RIG" --header "$PROJECT/firmware/src/core/rig_defaults.h"
(cd "$PROJECT" && "$PIO" run -e mega2560_offline)
cp "$PROJECT/build/pio/mega2560_offline/firmware.elf" "$OUT/firmware.elf"
cp "$PROJECT/build/pio/mega2560_offline/firmware.hex" "$OUT/firmware.hex"
avr-size -C --mcu=atmega2560 "$OUT/firmware.elf"
