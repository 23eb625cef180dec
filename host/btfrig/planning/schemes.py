"""Sampling schemes (sets of directions) and BTF products (light scheme × view scheme).

The named schemes are the thesis's tables 5.1 to 5.3 (docs/sampling-schemes.md): rings
of constant θ with evenly spaced φ starting at 0°. A user scheme is a YAML file holding
either an explicit list of directions or rings.

A product is written ``LIGHT:VIEW`` (each side a named scheme or a scheme file) or by
one of the product names of `PRODUCTS`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from btfrig.config_yaml import read_bytes, validate_yaml
from btfrig.errors import ConfigError

# θ (degrees) and φ count per ring.
RINGS: dict[str, tuple[tuple[float, int], ...]] = {
    "ubo81": ((0, 1), (15, 6), (30, 12), (45, 18), (60, 20), (75, 24)),
    "azari22": ((0, 1), (15, 2), (30, 4), (45, 4), (60, 5), (75, 6)),
    "filipA": ((0, 1), (15, 1), (30, 2), (45, 2), (60, 2), (75, 3)),
    "filipB": ((0, 1), (18.75, 1), (37.5, 2), (56.25, 3), (75, 4)),
}

# Named products: (light scheme, view scheme, note).
PRODUCTS: dict[str, tuple[str, str, str]] = {
    "full": ("ubo81", "ubo81", "the full Bonn set, 81 × 81 = 6561 images"),
    "btf-a": ("filipA", "filipA", "BTF-A of the thesis"),
    "btf-b": ("filipB", "filipB", "BTF-B of the thesis"),
    "btf-c": ("azari22", "filipB", "BTF-C: azari22 lights, filipB views"),
    "btf-r": (
        "azari22",
        "azari22",
        "BTF-R: azari22² at half texture resolution; the resolution is a processing "
        "setting, so for planning it is the same as azari22:azari22",
    ),
}


@dataclass(frozen=True)
class Scheme:
    """A named set of directions: `directions` is (N, 2) of (θ, φ) in degrees."""

    name: str
    directions: np.ndarray

    def __len__(self) -> int:
        return len(self.directions)


@dataclass(frozen=True)
class Product:
    """A BTF plan's sampling: every light direction with every view direction."""

    name: str
    light: Scheme
    view: Scheme
    note: str = ""

    def pairs(self) -> np.ndarray:
        """(N, 4) of (θi, φi, θo, φo), light-major: the naive shooting order."""
        nl, nv = len(self.light), len(self.view)
        return np.hstack([np.repeat(self.light.directions, nv, axis=0), np.tile(self.view.directions, (nl, 1))])


def rings_to_directions(rings) -> np.ndarray:
    """Rings of (θ, φ count[, φ start]) to (θ, φ) rows; φ evenly spaced from the start."""
    rows = []
    for ring in rings:
        theta, count = float(ring[0]), int(ring[1])
        start = float(ring[2]) if len(ring) > 2 else 0.0
        for k in range(count):
            rows.append((theta, (start + 360.0 * k / count) % 360.0))
    return np.array(rows, float).reshape(-1, 2)


def named_scheme(name: str) -> Scheme:
    if name not in RINGS:
        raise ConfigError(f"unknown sampling scheme {name!r}: known are {', '.join(RINGS)} (or a scheme .yaml file)")
    return Scheme(name, rings_to_directions(RINGS[name]))


# --- user schemes --------------------------------------------------------------------

# Bounds (docs/sampling-schemes.md, "Bounds"): checked on the file's numbers before any
# direction is generated, so a scheme can never ask for more memory than these allow.
MAX_SCHEME_DIRECTIONS = 1000  # ubo81, the densest published scheme, has 81
MAX_PRODUCT_PAIRS = 100_000  # 15 times the full Bonn set (6561)

Theta = Annotated[float, Field(ge=0, le=90)]
Phi = Annotated[float, Field(ge=0, lt=360)]


class _Strict(BaseModel):
    model_config = ConfigDict(strict=True, extra="forbid", allow_inf_nan=False)


class Direction(_Strict):
    theta: Theta
    phi: Phi


class Ring(_Strict):
    theta: Theta
    phi_count: Annotated[int, Field(ge=1, le=MAX_SCHEME_DIRECTIONS)]
    phi_start: Phi = 0.0


class SchemeFile(_Strict):
    """A user scheme: exactly one of `directions` or `rings`."""

    name: Annotated[str, Field(max_length=200)]
    description: Annotated[str, Field(max_length=10_000)] = ""
    directions: Annotated[list[Direction], Field(max_length=MAX_SCHEME_DIRECTIONS)] | None = None
    rings: Annotated[list[Ring], Field(max_length=MAX_SCHEME_DIRECTIONS)] | None = None

    @field_validator("rings")
    @classmethod
    def _bounded(cls, rings: list[Ring] | None) -> list[Ring] | None:
        total = sum(r.phi_count for r in rings or [])
        if total > MAX_SCHEME_DIRECTIONS:
            raise ValueError(f"the rings give {total} directions; a scheme has at most {MAX_SCHEME_DIRECTIONS}")
        return rings

    @model_validator(mode="after")
    def _one_form(self) -> "SchemeFile":
        if (self.directions is None) == (self.rings is None):
            raise ValueError("give exactly one of `directions` (a list of {theta, phi}) or `rings` (a list of {theta, phi_count})")
        if self.directions is not None and not self.directions:
            raise ValueError("`directions` is empty")
        if self.rings is not None and not self.rings:
            raise ValueError("`rings` is empty")
        return self


def load_scheme_file(path: str | Path) -> Scheme:
    """A user-defined scheme from YAML (docs/sampling-schemes.md); ConfigError on bad input."""
    p = Path(path)
    return scheme_from_model(validate_yaml(read_bytes(p, "scheme file"), p, SchemeFile, what="scheme file"), source=str(p))


def scheme_from_model(model: SchemeFile, *, source: str) -> Scheme:
    """The directions of a validated scheme (from a file, or a body sent over the daemon's API);
    `source` names it in errors."""
    if model.directions is not None:
        dirs = np.array([(d.theta, 0.0 if d.theta == 0 else d.phi) for d in model.directions], float)
    else:
        dirs = rings_to_directions([(r.theta, r.phi_count, r.phi_start) for r in model.rings or []])
    # At the pole φ is meaningless: several φ at θ = 0 are one direction.
    dirs[dirs[:, 0] == 0, 1] = 0.0
    _, first = np.unique(np.round(dirs, 9), axis=0, return_index=True)
    if len(first) != len(dirs):
        dup = sorted(set(range(len(dirs))) - set(first.tolist()))
        raise ConfigError(f"{source}: scheme {model.name!r} repeats a direction (entry {dup[0]} is a duplicate)")
    return Scheme(model.name, dirs)


def scheme(spec: str, *, files: bool = True, defined: Mapping[str, Scheme] | None = None) -> Scheme:
    """A named scheme, one of `defined` (schemes given by the caller, by name), or, with
    `files`, a scheme file when `spec` names one (.yaml/.yml or an existing path).

    Without `files` nothing on disk is looked at: the daemon plans for callers who must
    not name, or learn anything of, files on its machine.
    """
    if defined and spec in defined:
        return defined[spec]
    if spec in RINGS:
        return named_scheme(spec)
    if files and (spec.endswith((".yaml", ".yml")) or Path(spec).exists()):
        return load_scheme_file(spec)
    if not files:
        given = f" (sent: {', '.join(sorted(defined))})" if defined else ""
        raise ConfigError(f"unknown sampling scheme {spec!r}: known are {', '.join(RINGS)}, or a scheme sent with "
                          f"the request{given}")
    return named_scheme(spec)


def product(spec: str, *, files: bool = True, defined: Mapping[str, Scheme] | None = None) -> Product:
    """Resolve a product name (`PRODUCTS`) or ``LIGHT:VIEW``; ConfigError if unknown.
    `files` and `defined` are as for `scheme`, for each side."""
    if spec in PRODUCTS:
        light, view, note = PRODUCTS[spec]
        return Product(spec, named_scheme(light), named_scheme(view), note)
    if ":" in spec:
        if spec.count(":") > 1:
            raise ConfigError(f"scheme {spec!r}: a product is LIGHT:VIEW, with exactly one ':'")
        light, view = spec.split(":", 1)
        if not light or not view:
            raise ConfigError(f"scheme {spec!r}: write LIGHT:VIEW with both sides named")
        prod = Product(spec, scheme(light, files=files, defined=defined), scheme(view, files=files, defined=defined))
        pairs = len(prod.light) * len(prod.view)
        if pairs > MAX_PRODUCT_PAIRS:
            raise ConfigError(f"scheme {spec!r}: {len(prod.light)} light × {len(prod.view)} view directions = {pairs} "
                              f"pairs; a plan takes at most {MAX_PRODUCT_PAIRS}")
        return prod
    sides = "scheme .yaml files" if files else "a scheme sent with the request"
    raise ConfigError(
        f"unknown scheme {spec!r}: use one of {', '.join(PRODUCTS)} or LIGHT:VIEW with LIGHT, VIEW among "
        f"{', '.join(RINGS)} or {sides}"
    )
