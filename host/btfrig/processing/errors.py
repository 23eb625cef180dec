"""Errors of the processing pipeline: each names the file (or field) and what was wrong."""

from __future__ import annotations

from btfrig.errors import BtfrigError


class ProcessingError(BtfrigError):
    """A frame, calibration or dataset that processing cannot use."""


class NotARawError(ProcessingError):
    """A file that rawpy (LibRaw) cannot decode as a camera RAW."""


class CalibrationRefused(ProcessingError):
    """A calibration whose quality figures are too poor to use; the message says why."""
