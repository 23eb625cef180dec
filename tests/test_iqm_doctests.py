"""The numpydoc Examples of btfrig.iqm run as doctests (they must stay true)."""

import doctest
import importlib
import pkgutil

import pytest

import btfrig.iqm

MODULES = sorted(f"btfrig.iqm.{info.name}" for info in pkgutil.iter_modules(btfrig.iqm.__path__))


@pytest.mark.parametrize("name", MODULES)
def test_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE, verbose=False)
    assert result.failed == 0, f"{name}: {result.failed} of {result.attempted} examples failed (run python -m doctest)"


def test_the_public_functions_have_examples():
    missing = [name for name in btfrig.iqm.__all__ if ">>>" not in (getattr(btfrig.iqm, name).__doc__ or "")]
    assert not missing, f"public functions without a runnable Examples section: {missing}"
