"""Interactive calibration sessions: `btfrig calibrate KIND --device PORT|sim --out CAL`.

A `CalibrationPlan` (plan.py) says what the technician places, which rig poses are shot
and how many frames; a `CalibrationRunner` (runner.py) does it over the rig link and a
frame source, asking the technician through a `Prompter` (prompter.py: the console here,
the daemon's prompt board in `btfrig serve`), then makes the part from the frames it shot
(parts.py, the same code as `btfrig calibrate --frames`). See docs/processing.md.
"""

from .parts import make_part
from .plan import KINDS, CalibrationPlan, Step, plan_for
from .prompter import Aborted, ConsolePrompter, Prompter
from .runner import CalibrationRunner, CalibrationResult

__all__ = ["KINDS", "Aborted", "CalibrationPlan", "CalibrationResult", "CalibrationRunner", "ConsolePrompter",
           "Prompter", "Step", "make_part", "plan_for"]
