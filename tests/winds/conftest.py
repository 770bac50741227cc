"""Fixtures of the wind-import tests: the data folder and the generator's analytic fields."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import pytest

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="session")
def data_dir() -> Path:
    return DATA


@pytest.fixture(scope="session")
def make_data() -> ModuleType:
    """The module that wrote the test files: its analytic fields are the reference for the grid tests."""
    spec = importlib.util.spec_from_file_location("winds_make_data", DATA / "make_data.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
