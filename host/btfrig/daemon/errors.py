"""The daemon's refusals, in one module every part imports (so no part imports another
for its errors): `Conflict` becomes a 409, `NotFound` a 404, `BadField` a 422 naming
the field (btfrig.daemon.app)."""

from __future__ import annotations

from btfrig.errors import BtfrigError


class Conflict(BtfrigError):
    """The call cannot be done now (a session runs, the board is lent, the state forbids it)."""


class NotFound(BtfrigError):
    """No such plan, session, calibration, prompt or dataset."""


class BadField(ValueError):
    """A well-formed request whose value the rig cannot take (a 422 naming the field)."""

    def __init__(self, field: str, reason: str) -> None:
        super().__init__(reason)
        self.field = field
