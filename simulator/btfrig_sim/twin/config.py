"""The firmware's fixed sizes and rates (firmware/src/core/config.h)."""

from __future__ import annotations

from .stepmath import MICRO

FIRMWARE_VERSION = "0.1.0"
PLANNER_BLOCKS = 16
BUSY_INTERVAL_S = 2.0
STEP_TICK_HZ = 40000
MIN_STEP_RATE = 100.0
DEFAULT_FEED_UDEG_MIN = 6000 * MICRO
SHUTTER_MAX_ENTRIES = 16
