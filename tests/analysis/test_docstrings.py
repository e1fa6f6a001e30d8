"""The Examples sections of the statistics modules run as doctests."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = ["io", "anova", "outliers", "agreement", "posthoc"]


@pytest.mark.filterwarnings("ignore:The inplace keyword")  # pingouin 0.7.0 under pandas 3.1
@pytest.mark.parametrize("name", MODULES)
def test_examples_run(name):
    module = importlib.import_module(f"analysis.{name}")
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0
