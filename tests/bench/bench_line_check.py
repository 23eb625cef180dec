"""False accepts of the line check (issue 17): 10^6 numbered lines of the filipA x filipA
session, each byte flipped in one random bit with probability p (the corrupting relay's
model), framed by the twin's line codec (`btfrig_sim.twin.lineproto`, which the
conformance suite holds to the firmware's), once with Marlin's XOR and once with the
CRC-32 a host asks for. A false accept is a line the codec takes as line n whose text is
not what was sent; "would run" counts those the firmware also understands (a garble
that does not parse is asked for again).

Rerun: `nice -n 10 .venv/bin/python -m pytest -q -s tests/bench/bench_line_check.py`
(BTFRIG_LINE_CHECK_LINES sets the number of lines; 10^6 by default, a tenth of them for
the XOR, whose rate is large; about 10 minutes on a loaded machine).
"""

from __future__ import annotations

import math
import os
import re
import time
from pathlib import Path

import numpy as np

from btfrig.link.line_protocol import numbered
from btfrig.link.plan_gcode import session_gcode
from btfrig_sim.twin.lineproto import LineReader, LineState, LineStatus, frame_line
from btfrig_sim.twin.machine import understood
from tests.bench.report import write_section
from tests.simrun import quick_filipA_plan

LINES = int(os.environ.get("BTFRIG_LINE_CHECK_LINES", 1_000_000))
RATES = (0.01, 0.05)
CHUNK = 50_000


_ENDS = re.compile(r"[\r\n]")


def _pieces(text: str) -> list[tuple[str, bool]]:
    """The lines LineReader makes of the bytes (the fast way when no ';', NUL or long piece
    asks for its rules; the piece after the last line end is still incomplete)."""
    if ";" in text or "\0" in text or len(text) > 96:
        reader, out = LineReader(), []
        for ch in text:
            done = reader.feed(ch)
            if done is not None:
                out.append(done)
        return out
    return [(piece, False) for piece in _ENDS.split(text)[:-1]]


def _frames(text: str, n: int, crc: bool) -> list[tuple[bool, LineStatus, str]]:
    """What the firmware makes of one line's bytes, each piece a line end cuts off, and
    whether the piece was a numbered line."""
    out = []
    for line, too_long in _pieces(text):
        state = LineState(last_n=n - 1, crc=crc)
        out.append((line.lstrip(" \t").startswith("N"), *frame_line(line, too_long, state)))
    return out


def measure(commands: list[str], rate: float, *, crc: bool, lines: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    damaged = accepted_wrong = would_run = fragments = fragments_run = flipped = total_bytes = 0
    for start in range(0, lines, CHUNK):
        count = min(CHUNK, lines - start)
        ns = range(start + 1, start + 1 + count)
        cmds = [commands[n % len(commands)] for n in ns]
        texts = [numbered(n, c, crc=crc) + "\n" for n, c in zip(ns, cmds)]
        raw = np.frombuffer("".join(texts).encode("ascii"), dtype=np.uint8).copy()
        hit = rng.random(raw.size) < rate
        raw[hit] ^= (1 << rng.integers(0, 8, int(hit.sum()))).astype(np.uint8)
        flipped += int(hit.sum())
        total_bytes += raw.size
        ends = np.cumsum([len(t) for t in texts])
        starts = ends - np.array([len(t) for t in texts])
        per_line = np.add.reduceat(hit, starts)
        for k in np.nonzero(per_line)[0]:
            damaged += 1
            got = raw[starts[k]:ends[k]].tobytes().decode("latin-1")
            for was_numbered, status, cmd in _frames(got, start + 1 + int(k), crc):
                if status is not LineStatus.COMMAND or cmd == cmds[k]:
                    continue
                if was_numbered:
                    accepted_wrong += 1
                    would_run += understood(cmd)
                else:
                    # A piece a flipped line end cut off the end (the check's digits: '*'
                    # is one flip from '\n'): a plain line, which needs no check; it is
                    # refused unless it parses into a command.
                    fragments += 1
                    fragments_run += understood(cmd)
    return {"rate": rate, "crc": crc, "lines": lines, "damaged": damaged, "accepted_wrong": accepted_wrong,
            "would_run": would_run, "fragments": fragments, "fragments_run": fragments_run, "flip_rate": flipped / total_bytes, "mean_len": total_bytes / lines}


def p_at_least(k: int, n: int, p: float) -> float:
    return 1.0 - sum(math.comb(n, i) * p**i * (1 - p) ** (n - i) for i in range(k))


def p_xor_passes(n: int, p: float) -> float:
    """A damaged line whose XOR still holds: every one of the 8 bit columns flipped an
    even number of times (each damaged byte has one uniformly chosen bit flipped)."""
    total = 0.0
    for k in range(2, n + 1):
        even = sum(math.comb(8, j) * (1 - j / 4) ** k for j in range(9)) / 256
        total += math.comb(n, k) * p**k * (1 - p) ** (n - k) * even
    return total


def test_line_check_false_accepts(rig_path: Path, tmp_path: Path) -> None:
    rig, plan = quick_filipA_plan(rig_path, tmp_path)
    commands = session_gcode(plan, rig)
    rows, results = [], []
    t0 = time.monotonic()
    for rate in RATES:
        for crc in (False, True):
            # The XOR's rate is large enough to see in a tenth of the lines.
            r = measure(commands, rate, crc=crc, lines=LINES if crc else LINES // 10, seed=17)
            results.append(r)
            length = round(r["mean_len"])
            analytic = (p_at_least(5, length, rate) * 2.0**-32) if crc else p_xor_passes(length, rate)
            rows.append(f"| {'CRC-32' if crc else 'XOR'} | {rate:.0%} | {r['lines']:,} | {r['damaged']:,} | "
                        f"{r['accepted_wrong']} | {r['would_run']} | {analytic:.2g} | {r['fragments']} | {r['fragments_run']} |")
            print(r, f"analytic {analytic:.3g}", flush=True)
    wall = time.monotonic() - t0
    write_section("line-check", "\n".join([
        "## Line check: false accepts (`tests/bench/bench_line_check.py`)", "",
        f"{LINES:,} numbered lines (a tenth of them for the XOR) of the filipA x filipA session (mean {results[0]['mean_len']:.0f} bytes with "
        f"the XOR and the line end, {results[1]['mean_len']:.0f} with the CRC-32), each byte given one flipped bit with the rate's probability (the corrupting relay's "
        "model), framed by the twin's line codec with the line before taken. 'Checked wrong' counts lines "
        "the check passed whose text is not what was sent; 'would run' those the firmware also understands "
        "(the rest it asks for again). Analytic, per line: for the XOR the probability that every bit "
        "column of a damaged line is flipped an even number of times (the check passes; most of those "
        "no longer parse); for the CRC-32 the bound P(at least 5 flips) x 2^-32 (its Hamming distance is 5 "
        "for 268 to 2974 bits; Koopman, DSN 2002). Same seed for both checks.", "",
        "| check | flipped bytes | lines | damaged | checked wrong | would run | analytic rate per line | "
        "plain fragments | of which commands |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|", *rows, "",
        "Plain fragments: a flipped byte that became a line end (`*` is one flip from `\\n`, `M` and `-` "
        "from `\\r`) leaves the piece after it as a plain line, which Marlin's protocol runs without a check; "
        "the pieces are the check's digits, refused as unknown commands, and our host takes such an answer "
        "for a fragment. 'Of which commands' counts pieces that would parse into a command: none.", "",
        f"Wall time {wall:.0f} s (load {os.getloadavg()[0]:.1f}). Rerun: "
        "`nice -n 10 .venv/bin/python -m pytest -q -s tests/bench/bench_line_check.py`.", ""]))
    for r in results:
        assert r["fragments_run"] == 0, r
        if r["crc"]:
            assert r["accepted_wrong"] == 0, r
