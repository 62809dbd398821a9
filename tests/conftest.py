"""Fixtures shared by every test module (tests/reliability adds its own in its conftest.py).

* ``compose``: ``compose(stage, overrides)`` is the job config ``python -m pipelines.<stage> <overrides>``
  would see, ``${hydra:...}`` resolvable (:func:`pipelines.config.compose_stage`; in-process, no run
  directory).

Small ETH/UCY-like windows without data files come from one factory, ``_stage2_synth.synthetic_windows``
(tests/ is on ``sys.path`` through this file; the reliability suite's ``tiny_windows`` calls it).

The slowest tests carry ``@pytest.mark.slow`` (declared in pyproject.toml); they still run by default,
``-m "not slow"`` leaves them out while iterating.

Every in-process test runs on one torch thread, set here once for the whole suite (subprocesses get
``OMP_NUM_THREADS=1`` or ``num_threads=1`` from their tests).
"""

from __future__ import annotations

from typing import Any, Callable

import pytest
import torch

# One torch thread for the whole suite, set at import (before any test module runs). The tests' tensors
# are tiny: a second thread only adds contention (on a loaded shared machine one DQN test took 190-290 s
# on two threads against 13 s on one), and a fixed thread count keeps each test's float round-off the
# same from run to run on one machine.
torch.set_num_threads(1)


@pytest.fixture(scope="session")
def compose() -> Callable[[str, list[str]], Any]:
    from pipelines.config import compose_stage

    return compose_stage
