"""The one rule for the names a client gives or uses: sessions (dataset folders),
calibrations, plans, prompts and the schemes sent with a plan.

A name is a folder name inside --data that every route can carry: 1 to 64 letters,
digits, `-` and `_`, with single dots between them (``velvet-01``, ``d750.105mm``), so
never ``..``, a leading or trailing dot, or a separator. A few words are taken, because
a route or a folder of the daemon already has them: ``current`` (``GET
/api/sessions/current``, ``GET /api/calibrations/current``), ``plans``,
``calibrations`` and ``studies`` (folders of --data), ``rejected`` and ``incoming``
(frames the daemon sets aside or receives). The request bodies (models.py, as a pattern and a check) and the
path parameters (`check_name`) use this module, so a name accepted once is found by
every later call.
"""

from __future__ import annotations

import re

NAME_PATTERN = r"^[A-Za-z0-9_-]+(\.[A-Za-z0-9_-]+)*$"
NAME_MAX = 64
RESERVED = frozenset({"current", "plans", "calibrations", "studies", "rejected", "incoming"})
_NAME = re.compile(NAME_PATTERN)


def name_problem(name: str) -> str | None:
    """Why `name` is not a valid name, or None when it is."""
    if not 1 <= len(name) <= NAME_MAX:
        return f"a name has 1 to {NAME_MAX} characters, got {len(name)}"
    if not _NAME.fullmatch(name):
        return (f"{name!r} is not a name: use letters, digits, '-' and '_', with single dots between "
                f"them (no '..', no dot first or last, no '/')")
    if name.lower() in RESERVED:
        return f"{name!r} is a word the daemon's routes or folders use ({', '.join(sorted(RESERVED))}): choose another"
    return None
