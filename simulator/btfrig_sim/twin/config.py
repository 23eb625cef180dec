"""The firmware's fixed sizes and rates (firmware/src/core/config.h) in the twin's units,
derived from the generated facts (btfrig.firmware_facts, from firmware/facts.yaml)."""

from __future__ import annotations

from btfrig import firmware_facts as facts

from .stepmath import MICRO

FIRMWARE_VERSION = facts.FIRMWARE_VERSION
PLANNER_BLOCKS = facts.PLANNER_BLOCKS
BUSY_INTERVAL_S = facts.BUSY_INTERVAL_MS / 1000.0
LINE_END_TIMEOUT_S = facts.LINE_END_TIMEOUT_MS / 1000.0
STEP_TICK_HZ = facts.STEP_TICK_HZ
MIN_STEP_RATE = facts.MIN_STEP_RATE
DEFAULT_FEED_UDEG_MIN = facts.DEFAULT_FEED_DEG_MIN * MICRO
SHUTTER_MAX_ENTRIES = facts.SHUTTER_MAX_ENTRIES
ALLOWED_WHEN_STOPPED = facts.ALLOWED_WHEN_STOPPED
CAPABILITIES = facts.CAPABILITIES
HOMING_BACKOFF_UDEG = facts.HOMING_BACK_OFF_DEG * MICRO
HOMING_APPROACH_SPEED_DIVISOR = float(facts.HOMING_APPROACH_SPEED_DIVISOR)
HOMING_REBUMP_SPEED_DIVISOR = float(facts.HOMING_REBUMP_SPEED_DIVISOR)
RANGES = facts.SETTINGS_RANGES
