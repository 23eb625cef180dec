"""The renderer's error: bad input (a dataset, a scene) named in one line."""

from btfrig.errors import BtfrigError


class RenderError(BtfrigError):
    """A BTF or a scene the renderer cannot use; the message says what and where."""
