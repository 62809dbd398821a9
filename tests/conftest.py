"""Fixtures shared by every test module (tests/reliability adds its own in its conftest.py).

* ``compose``: ``compose(stage, overrides)`` is the job config ``python -m pipelines.<stage> <overrides>``
  would see, ``${hydra:...}`` resolvable (:func:`pipelines.quickstart.compose_stage`; in-process, no run
  directory).

Small ETH/UCY-like windows without data files come from one factory, ``_stage2_synth.synthetic_windows``
(tests/ is on ``sys.path`` through this file; the reliability suite's ``tiny_windows`` calls it).

The slowest tests carry ``@pytest.mark.slow`` (declared in pyproject.toml); they still run by default,
``-m "not slow"`` leaves them out while iterating.
"""

from __future__ import annotations

from typing import Any, Callable

import pytest


@pytest.fixture(scope="session")
def compose() -> Callable[[str, list[str]], Any]:
    from pipelines.quickstart import compose_stage

    return compose_stage
