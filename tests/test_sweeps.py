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


@pytest.mark.slow  # a local submitit multirun (~20 s)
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
    assert "TrajNet++ categories" in text and (sweep_dir / "report" / "results_per_type.csv").is_file()
    per_type = records[0]["per_type"]
    assert sum(per_type[t]["n"] for t in ("static", "linear", "interacting", "non_interacting")) == records[0][
        "n_trajectories"]


def test_config_errors_are_refused_before_work(tmp_path: Path) -> None:
    result = run(["-m", "pipelines.stage2_predict", "data.fold=mars", f"hydra.run.dir={tmp_path / 'run'}"],
                 cwd=tmp_path, timeout=120)
    assert result.returncode != 0
    assert "data.fold" in (result.stderr + result.stdout)
    assert not (tmp_path / "run" / "metrics.json").exists()


@pytest.mark.slow  # two local submitit multiruns (~20 s)
def test_a_rerun_sweep_skips_finished_runs_and_refuses_another_config(tmp_path: Path) -> None:
    """resume=true on a finished run returns its metrics.json without any work; another config is refused."""
    sweep_dir = tmp_path / "sweep"
    args = ["-m", "pipelines.stage2_predict", "-m", "hydra/launcher=local", "predictor=constant_velocity",
            "data=synthetic", "data.fold=eth,hotel", f"data.root={tmp_path / 'synthetic'}",
            f"data.cache_dir={tmp_path / 'cache'}", f"hydra.sweep.dir={sweep_dir}", "resume=true",
            "hydra.sweep.subdir=${data.fold}"]  # the run folders do not depend on eval.per_type below
    first = run([*args, "eval.per_type=false"], cwd=tmp_path)
    assert first.returncode == 0, first.stdout[-3000:] + first.stderr[-3000:]
    paths = sorted(sweep_dir.rglob("metrics.json"))
    stamps = [p.stat().st_mtime_ns for p in paths]
    again = run(args, cwd=tmp_path)  # per_type on: a key that only adds figures, the runs are still finished
    assert again.returncode == 0, again.stdout[-3000:] + again.stderr[-3000:]
    assert [p.stat().st_mtime_ns for p in paths] == stamps  # nothing rewritten
    logs = "".join(p.read_text() for p in sweep_dir.rglob("stage2_predict.log"))
    assert logs.count("already finished") == 2


def test_finished_record_refuses_a_different_config(tmp_path: Path) -> None:
    from omegaconf import OmegaConf

    from predictor.training.run_record import RunConflictError, finished_record, write_json

    cfg = OmegaConf.create({"seed": 0, "resume": True, "data": {"fold": "eth"}})
    assert finished_record(tmp_path, cfg) is None
    write_json(tmp_path / "metrics.json", {"ade": 0.5, "config": {"seed": 0, "resume": False, "data": {"fold": "eth"}}})
    assert finished_record(tmp_path, cfg)["ade"] == 0.5  # resume itself does not count
    with pytest.raises(RunConflictError, match="another config"):
        finished_record(tmp_path, OmegaConf.create({"seed": 1, "resume": True, "data": {"fold": "eth"}}))
    assert not list(tmp_path.glob(".*.tmp"))
