"""The sampling study (thesis §5.2, §5.4): a pre-scan against its reduced databases.

Before the full acquisition of a new fabric, the technician captures the 22 × 22
pre-scan; the study derives BTF-A, -B, -C and -R from it (`candidates`), renders each
with the same scene (`btfrig.render`), judges each against the pre-scan's render with
the VDP, VABIQM and SSIM (`compare`), names the smallest database that shows no visible
difference (`runner`) and writes a report (`report`) that `btfrig plan --from-study`
plans from. docs/study.md says how and why.
"""

from .candidates import CANDIDATES, Candidate, StudyError
from .runner import DEFAULT_THRESHOLD, StudyResult, run_study

__all__ = ["CANDIDATES", "Candidate", "StudyError", "DEFAULT_THRESHOLD", "StudyResult", "run_study"]
