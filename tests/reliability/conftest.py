"""Shared fixtures of the reliability suite (tests/reliability)."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest

_counter = itertools.count()


@pytest.fixture(scope="module")
def scratch(tmp_path_factory: pytest.TempPathFactory):
    """A function giving a fresh file path per call (hypothesis examples cannot use tmp_path)."""
    root = tmp_path_factory.mktemp("scratch")

    def new(name: str = "file.txt") -> Path:
        folder = root / f"ex{next(_counter)}"
        folder.mkdir()
        return folder / name

    return new
