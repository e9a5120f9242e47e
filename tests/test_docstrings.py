"""The docstring examples run (xarray/GSW practice: examples are tests)."""

import doctest
import importlib

import pytest

MODULES = ["adcpkit.core.timeutil", "adcpkit.stages.combine", "adcpkit.stages.watertrack", "adcpkit.stages.heading",
           "adcpkit.stages.bottomtrack", "adcpkit.core.navigation", "adcpkit.core.rotation", "adcpkit.core.schema", "adcpkit.report.summary"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.failed == 0


def test_examples_exist():
    """At least the decimal-day and combination examples are there to run."""
    n = sum(doctest.testmod(importlib.import_module(m)).attempted for m in ("adcpkit.core.timeutil", "adcpkit.stages.combine"))
    assert n >= 3
