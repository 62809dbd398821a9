"""Hydra multirun through the submitit launcher (the SLURM code path, run locally), then the report."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from pipelines.report import make_report

REPO = Path(__file__).resolve().parent.parent


def run(args: list[str], cwd: Path, timeout: int = 300) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO), HYDRA_FULL_ERROR="1")
    return subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)


def test_submitit_local_sweep_then_report(tmp_path: Path) -> None:
    sweep_dir = tmp_path / "sweep"
    result = run(["-m", "pipelines.stage2_predict", "-m", "hydra/launcher=local",
                  "predictor=constant_velocity,linear", "data=synthetic", "data.fold=eth,hotel",
                  f"data.root={tmp_path / 'synthetic'}", f"data.cache_dir={tmp_path / 'cache'}",
                  f"hydra.sweep.dir={sweep_dir}"], cwd=tmp_path)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    records = [json.loads(p.read_text()) for p in sweep_dir.rglob("metrics.json")]
    assert sorted((r["fold"], r["model"]) for r in records) == [
        ("eth", "constant_velocity"), ("eth", "linear"), ("hotel", "constant_velocity"), ("hotel", "linear")]
    # submitit wrote its own job logs: the jobs really went through the launcher.
    assert list(sweep_dir.rglob("*_log.out")) or list(sweep_dir.rglob(".submitit"))
    written = make_report(sweep_dir)
    text = written["markdown"].read_text()
    assert "Constant velocity" in text and "Linear" in text and "HOTEL" in text


def test_config_errors_are_refused_before_work(tmp_path: Path) -> None:
    result = run(["-m", "pipelines.stage2_predict", "data.fold=mars", f"hydra.run.dir={tmp_path / 'run'}"],
                 cwd=tmp_path, timeout=120)
    assert result.returncode != 0
    assert "data.fold" in (result.stderr + result.stdout)
    assert not (tmp_path / "run" / "metrics.json").exists()
