"""The docstring examples run (xarray/GSW practice: examples are tests)."""

import doctest
import importlib

import pytest

MODULES = ["adcpkit.timeutil", "adcpkit.combine", "adcpkit.watertrack", "adcpkit.heading",
           "adcpkit.bottomtrack", "adcpkit.navigation", "adcpkit.rotation", "adcpkit.schema", "adcpkit.summary"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.failed == 0


def test_examples_exist():
    """At least the decimal-day and combination examples are there to run."""
    n = sum(doctest.testmod(importlib.import_module(m)).attempted for m in ("adcpkit.timeutil", "adcpkit.combine"))
    assert n >= 3
