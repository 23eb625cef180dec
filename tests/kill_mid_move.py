"""`python -m tests.kill_mid_move ARGS...`: the `btfrig` command (ARGS as for it), killed
outright (SIGKILL, nothing said) right after the first line of a turntable move has
gone to the board, so the journal holds the `move` record and not its `move_sent`.

A fault injector for tests/test_session_turntable_resume.py: the link, the engine and
the board are the real ones; only the moment of the kill is chosen.
"""

from __future__ import annotations

import os
import signal
import sys

from btfrig.link import riglink

_send = riglink.RigLink.send
_last_z: list[str] = []


def _send_then_die(self, line: str, *args, **kwargs):
    reply = _send(self, line, *args, **kwargs)
    words = line.split()
    if words and words[0] == "G1":
        z = next((w for w in words[1:] if w.startswith("Z")), None)
        if z is not None:
            if _last_z and _last_z[-1] != z:
                os.kill(os.getpid(), signal.SIGKILL)
            _last_z.append(z)
    return reply


riglink.RigLink.send = _send_then_die

if __name__ == "__main__":
    from btfrig.cli import main

    sys.exit(main(sys.argv[1:]))
