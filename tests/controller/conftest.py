"""Fixtures of the controller tests."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest

from tests.session_cache import session_dir

from .synthesis_memo import shared_synthesize


@pytest.fixture(scope="session")
def session_synthesize(tmp_path_factory: pytest.TempPathFactory) -> Callable[..., Any]:
    """``synthesize`` solved once per test session for each problem (synthesis_memo.shared_synthesize):
    for the designs that tests of several files only read (the paper's casadi design, the
    three-dimensional chain's), whichever xdist worker runs them."""
    root = session_dir(tmp_path_factory)

    def solve(*args: Any, **kwargs: Any) -> Any:
        return shared_synthesize(root, *args, **kwargs)

    return solve
