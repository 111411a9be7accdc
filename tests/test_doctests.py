"""Every module's ``>>>`` examples run (they document the workflow, so they must stay true)."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import shoulder_drake
import shoulder_drake.analysis
import shoulder_drake.systems


def _modules():
    names = {"shoulder_drake"}
    for package in (shoulder_drake, shoulder_drake.systems, shoulder_drake.analysis):
        for info in pkgutil.walk_packages(package.__path__, package.__name__ + "."):
            names.add(info.name)
    return sorted(names)


@pytest.mark.parametrize("name", _modules())
def test_doctests(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS)
    assert result.failed == 0, f"{result.failed} doctest(s) failed in {name}"
