"""Sampling schemes and products: the thesis's counts, user scheme files, bad names."""

from __future__ import annotations

import numpy as np
import pytest

from btfrig.errors import ConfigError
from btfrig.planning.schemes import PRODUCTS, load_scheme_file, named_scheme, product


@pytest.mark.parametrize("name, count", [("ubo81", 81), ("azari22", 22), ("filipA", 11), ("filipB", 11)])
def test_named_scheme_counts(name, count):
    s = named_scheme(name)
    assert len(s) == count
    assert np.all((s.directions[:, 0] >= 0) & (s.directions[:, 0] <= 90))
    assert np.all((s.directions[:, 1] >= 0) & (s.directions[:, 1] < 360))
    assert len(np.unique(s.directions, axis=0)) == count


def test_rings_start_at_zero_and_are_evenly_spaced():
    d = named_scheme("ubo81").directions
    ring = d[d[:, 0] == 60, 1]
    assert len(ring) == 20 and ring[0] == 0.0
    assert np.allclose(np.diff(ring), 18.0)
    fb = named_scheme("filipB").directions
    assert sorted(set(fb[:, 0].tolist())) == [0, 18.75, 37.5, 56.25, 75]
    assert fb[fb[:, 0] == 56.25, 1].tolist() == [0.0, 120.0, 240.0]


@pytest.mark.parametrize(
    "spec, light, view, pairs",
    [("full", "ubo81", "ubo81", 6561), ("btf-a", "filipA", "filipA", 121), ("btf-b", "filipB", "filipB", 121),
     ("btf-c", "azari22", "filipB", 242), ("btf-r", "azari22", "azari22", 484), ("azari22:ubo81", "azari22", "ubo81", 1782)],
)
def test_products(spec, light, view, pairs):
    p = product(spec)
    assert (p.light.name, p.view.name) == (light, view)
    assert len(p.pairs()) == pairs


def test_pairs_are_light_major_the_naive_order():
    p = product("filipA:azari22").pairs()
    assert p.shape == (242, 4)
    assert np.all(p[:22, :2] == p[0, :2])  # the first light with every view
    assert np.array_equal(p[:22, 2:], named_scheme("azari22").directions)


def test_btf_r_says_resolution_is_not_a_sampling_matter():
    assert "half texture resolution" in PRODUCTS["btf-r"][2]


@pytest.mark.parametrize("spec", ["ubo80", "full:", ":ubo81", "ubo81:nope", "fulll"])
def test_unknown_schemes_are_rejected(spec):
    with pytest.raises(ConfigError):
        product(spec)


def test_user_scheme_with_rings(tmp_path):
    path = tmp_path / "rings.yaml"
    path.write_text("name: coarse\nrings:\n  - {theta: 0, phi_count: 1}\n  - {theta: 40, phi_count: 4, phi_start: 45}\n")
    s = load_scheme_file(path)
    assert s.name == "coarse" and len(s) == 5
    assert s.directions[1:, 1].tolist() == [45.0, 135.0, 225.0, 315.0]
    p = product(f"ubo81:{path}")
    assert len(p.pairs()) == 81 * 5


def test_user_scheme_with_directions(tmp_path):
    path = tmp_path / "list.yaml"
    path.write_text("name: three\ndirections:\n  - {theta: 0, phi: 0}\n  - {theta: 30, phi: 90}\n  - {theta: 60, phi: 270.5}\n")
    s = load_scheme_file(path)
    assert s.directions.tolist() == [[0, 0], [30, 90], [60, 270.5]]


def test_bad_user_scheme_names_file_key_and_line(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("name: bad\ndirections:\n  - {theta: 0, phi: 0}\n  - {theta: 95, phi: 10}\n")
    with pytest.raises(ConfigError) as err:
        load_scheme_file(path)
    assert f"{path}:4: directions[1].theta" in str(err.value)
    path.write_text("name: both\ndirections:\n  - {theta: 0, phi: 0}\nrings:\n  - {theta: 10, phi_count: 2}\n")
    with pytest.raises(ConfigError, match="exactly one of"):
        load_scheme_file(path)
    path.write_text("name: dup\ndirections:\n  - {theta: 0, phi: 0}\n  - {theta: 0, phi: 90}\n")
    with pytest.raises(ConfigError, match="repeats a direction"):
        load_scheme_file(path)


def test_a_product_with_more_than_one_colon_is_named_as_such():
    with pytest.raises(ConfigError, match=r"'ubo81:azari22:filipA': a product is LIGHT:VIEW, with exactly one ':'"):
        product("ubo81:azari22:filipA")
