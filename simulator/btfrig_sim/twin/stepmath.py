"""The firmware's integer arithmetic: exact step ratios, micro-degrees, half-away rounding.

Mirrors docs/firmware-protocol.md "Units and numbers" (and firmware/src/core/step_ratio.cpp)
so the twin and the firmware agree to the step and to the printed digit.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import gcd

MICRO = 1_000_000
INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1
INT64_MAX = 2**63 - 1


@dataclass(frozen=True)
class StepRatio:
    """Steps per degree as the reduced fraction num / den."""

    num: int
    den: int

    @classmethod
    def reduced(cls, num: int, den: int) -> "StepRatio":
        g = gcd(num, den)
        return cls(num // g, den // g)

    @classmethod
    def from_gear(cls, full_steps: int, microsteps: int, driven: int, pinion: int) -> "StepRatio":
        return cls.reduced(full_steps * microsteps * driven, 360 * pinion)

    @classmethod
    def from_micro(cls, micro: int) -> "StepRatio | None":
        """M92's value in micro-steps per degree; None for a value the firmware refuses."""
        if micro <= 0 or micro > 4_000_000_000:
            return None
        return cls.reduced(micro, MICRO)


def div_round_half_away(a: int, b: int) -> int:
    """round_half_away_from_zero(a / b) for b > 0, with C's truncating division."""
    q = abs(a) // b
    r = abs(a) - q * b
    if 2 * r >= b:
        q += 1
    return -q if a < 0 else q


def udeg_to_steps(udeg: int, r: StepRatio) -> int | None:
    """Micro-degrees to steps with one rounding; None if it does not fit an int32."""
    limit = INT64_MAX // r.num
    if udeg > limit or udeg < -limit:
        return None
    s = div_round_half_away(udeg * r.num, r.den * MICRO)
    if s > INT32_MAX or s < INT32_MIN:
        return None
    return s


def _c_divmod(a: int, b: int) -> tuple[int, int]:
    """C's integer division (truncating towards zero) and remainder."""
    q = abs(a) // abs(b)
    if (a < 0) != (b < 0):
        q = -q
    return q, a - q * b


def c_trunc_div(a: int, b: int) -> int:
    """C's integer division a / b (truncating towards zero)."""
    return _c_divmod(a, b)[0]


def _scaled(steps: int, r: StepRatio, scale: int) -> int:
    whole, rest = _c_divmod(steps * r.den, r.num)
    return whole * scale + div_round_half_away(rest * scale, r.num)


def steps_to_udeg(steps: int, r: StepRatio) -> int:
    return _scaled(steps, r, MICRO)


def steps_to_deg_e4(steps: int, r: StepRatio) -> int:
    return _scaled(steps, r, 10_000)


def ratio_micro(r: StepRatio) -> int:
    return div_round_half_away(r.num * MICRO, r.den)


def format_fixed(v: int, decimals: int) -> str:
    """An integer in units of 10^-decimals printed with exactly `decimals` decimals."""
    scale = 10**decimals
    m = abs(v)
    text = str(m // scale)
    if decimals:
        text += "." + str(m % scale).zfill(decimals)
    return ("-" if v < 0 else "") + text


def format_micro(v: int) -> str:
    """Micro-units printed with trailing zeros dropped (118.5, 10, -0.25)."""
    m = abs(v)
    text = str(m // MICRO)
    frac = m % MICRO
    if frac:
        digits = str(frac).zfill(6).rstrip("0")
        text += "." + digits
    return ("-" if v < 0 else "") + text


def parse_micro(text: str) -> int | None:
    """A decimal number exactly as the firmware reads it: at most 6 decimals kept,
    further digits dropped; None when the text is not a number."""
    max_micro = 10**18
    i, n = 0, len(text)
    negative = False
    if i < n and text[i] in "+-":
        negative = text[i] == "-"
        i += 1
    value = 0
    int_digits = frac_digits = 0
    while i < n and text[i].isdigit() and text[i].isascii():
        if value > max_micro // 10:
            return None
        value = value * 10 + int(text[i])
        int_digits += 1
        i += 1
    if value > max_micro // MICRO:
        return None
    value *= MICRO
    if i < n and text[i] == ".":
        i += 1
        place = 100_000
        while i < n and text[i].isdigit() and text[i].isascii():
            if frac_digits < 6:
                value += int(text[i]) * place
            place //= 10
            frac_digits += 1
            i += 1
    if i != n or (int_digits == 0 and frac_digits == 0):
        return None
    return -value if negative else value
