"""Kill -9 and resume, and determinism, on the real entry points (subprocesses, shrunk quick presets).

Six runs start together (2 cores: they overlap well, most of each is single-threaded):

* stage 1 and stage 2, seed 0, uninterrupted (the references);
* the same, SIGKILLed as soon as their first checkpoint (``checkpoints/rl.pt`` / ``checkpoints/last.pt``)
  appears, then resumed with ``resume=true`` in the same ``hydra.run.dir``;
* the same, seed 1.

A resumed run must finish with the full episode / epoch count, keep every metrics.csv row written
before the kill unchanged, write each episode / epoch exactly once, and end with exactly the
reference's metrics (and scorer weights): the strongest check that resume restores everything and
that one seed fixes a run. Seed 1 must give different metrics.
"""

from __future__ import annotations

import io
import json
import os
import signal
import time
from pathlib import Path

import pandas as pd
import pytest
import torch
from _rel import PipelineRun

from attention_rl.features import FeatureSpec
from attention_rl.networks import ValueNetwork
from attention_rl.scorer import export_scorer, load_scorer
from pipelines.config import compose_stage
from pipelines.settings import stage2_settings
from predictor.data.synthetic import make_synthetic_dataset

# every test here shares one fixture that runs, kills and resumes both stages in subprocesses (~1 min)
pytestmark = pytest.mark.slow

RL_EPISODES, EPOCHS = 8, 4
STAGE1 = ["preset=quick", "env.human_num=3", "algo.imitation.episodes=10", "algo.imitation.epochs=2",
          f"algo.rl.episodes={RL_EPISODES}", "algo.rl.batches_per_episode=5", "algo.rl.batch_size=32",
          "algo.rl.checkpoint_every_episodes=2", "eval.every_episodes=4", "eval.val_episodes=2",
          "eval.test_episodes=3", "eval.attention_gif=false", "plots=false"]
SMALL = dict(mlp1_dims=(16, 16), mlp2_dims=(16, 8), attention_dims=(16, 1))
TIMEOUT_S = 220


def stage2_overrides(root: Path) -> list[str]:
    return ["preset=quick", "data=synthetic", f"data.root={root}/synthetic", "data.cache_dir=null",
            "data.synthetic.scenes_per_file=3", "data.synthetic.humans_per_scene=4", "data.synthetic.val_scenes=1",
            "predictor.fusion=embed", "predictor.hidden_dim=16", "predictor.embedding_dim=8",
            f"scorer.path={root}/scorer.pt", f"train.epochs={EPOCHS}", "train.batch_windows=32",
            "train.num_threads=1", "train.attention_cache_dir=null", "eval.n_samples=3", "eval.plots=false"]


def read_csv_text(path: Path) -> str:
    return path.read_text() if path.exists() else ""


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    torch.manual_seed(0)  # a small random scorer: stage 2 runs the attention path without stage 1's output
    export_scorer(ValueNetwork(FeatureSpec(), **SMALL, mlp3_dims=(16, 1)), root / "scorer.pt", {"kind": "test"})
    s2 = stage2_overrides(root)
    settings = stage2_settings(compose_stage("stage2", s2))
    make_synthetic_dataset(settings.data.root, settings.synthetic)  # once, before the parallel runs

    def run(module, overrides, name, seed):
        return PipelineRun(module, overrides + [f"seed={seed}"], root / name, name)

    all_runs = {
        "s1_ref": run("stage1_rl", STAGE1, "s1_ref", 0), "s1_kill": run("stage1_rl", STAGE1, "s1_kill", 0),
        "s1_seed1": run("stage1_rl", STAGE1, "s1_seed1", 1),
        "s2_ref": run("stage2_predict", s2, "s2_ref", 0), "s2_kill": run("stage2_predict", s2, "s2_kill", 0),
        "s2_seed1": run("stage2_predict", s2, "s2_seed1", 1),
    }
    for r in all_runs.values():
        r.start()
    first_checkpoint = {"s1_kill": "checkpoints/rl.pt", "s2_kill": "checkpoints/last.pt"}
    killed: dict[str, dict] = {}
    deadline = time.monotonic() + TIMEOUT_S
    try:
        while len(killed) < len(first_checkpoint):
            for name, rel in first_checkpoint.items():
                r = all_runs[name]
                if name in killed:
                    continue
                if (r.run_dir / rel).exists():
                    was_running = r.running()
                    os.kill(r.proc.pid, signal.SIGKILL)
                    r.proc.wait(timeout=30)
                    ckpt = torch.load(io.BytesIO((r.run_dir / rel).read_bytes()), weights_only=True)
                    killed[name] = {"was_running": was_running, "returncode": r.proc.returncode,
                                    "csv": read_csv_text(r.run_dir / "metrics.csv"),
                                    "at": int(ckpt.get("episode", ckpt.get("epoch", -1))),
                                    "elapsed": ckpt.get("elapsed_seconds")}
                    r.start(["resume=true"])
                elif not r.running():
                    pytest.fail(f"{name} ended before writing {rel}:\n{r.tail()}")
            if time.monotonic() > deadline:
                pytest.fail("no checkpoint appeared in time:\n" + "\n".join(r.tail(10) for r in all_runs.values()))
            time.sleep(0.05)
        for r in all_runs.values():
            r.wait(max(1.0, deadline - time.monotonic()))
    finally:
        for r in all_runs.values():
            if r.running():
                r.proc.kill()
    return {"runs": {k: r.run_dir for k, r in all_runs.items()}, "killed": killed, "objects": all_runs}


def metrics(run_dir: Path) -> pd.DataFrame:
    return pd.read_csv(run_dir / "metrics.csv")


def without_timings(df: pd.DataFrame) -> pd.DataFrame:
    return df.drop(columns=[c for c in df.columns if c.startswith("seconds")])


def assert_kept_before_kill(killed: dict, final: pd.DataFrame, key: str) -> None:
    """Rows on disk at the kill are a prefix of the final file, unchanged (timings included)."""
    if not killed["csv"]:
        return
    before = pd.read_csv(io.StringIO(killed["csv"]))
    assert len(before) >= 1
    pd.testing.assert_frame_equal(final.iloc[: len(before)].reset_index(drop=True), before, check_dtype=False)
    assert before[key].tolist() == list(range(1, len(before) + 1))


def scorer_state(path: Path) -> dict:
    return load_scorer(path).scorer.state_dict()


# ----------------------------------------------------------------------------------------------
# stage 1
# ----------------------------------------------------------------------------------------------
def test_stage1_killed_run_resumes_to_the_full_episode_count(runs):
    killed = runs["killed"]["s1_kill"]
    assert killed["was_running"] and killed["returncode"] == -signal.SIGKILL
    assert 1 <= killed["at"] < RL_EPISODES, f"killed at episode {killed['at']}: resume not exercised"
    run_dir = runs["runs"]["s1_kill"]
    final = metrics(run_dir)
    assert final["episode"].tolist() == list(range(1, RL_EPISODES + 1))  # each episode exactly once
    assert_kept_before_kill(killed, final, "episode")
    log = runs["objects"]["s1_kill"].tail(400)
    assert f"resume: RL continues at episode {killed['at']} of {RL_EPISODES}" in log
    assert "resume: imitation restored" in log
    validation = pd.read_csv(run_dir / "validation.csv")
    assert validation["episode"].tolist() == [4, 8]
    assert (run_dir / "scorer.pt").is_file()
    # wall time counts across the kill: the seconds the checkpoint held plus the resumed process's own
    record = json.loads((run_dir / "stage1_metrics.json").read_text())
    assert record["resumed"] is True and killed["elapsed"] > 0
    assert record["wall_seconds"] == pytest.approx(killed["elapsed"] + record["wall_seconds_this_process"], abs=1e-2)
    reference = json.loads((runs["runs"]["s1_ref"] / "stage1_metrics.json").read_text())
    assert reference["resumed"] is False
    assert reference["wall_seconds"] == pytest.approx(reference["wall_seconds_this_process"], abs=1e-2)


def test_report_tables_the_real_stage1_runs(runs, tmp_path):
    """The report reads what stage 1 really writes: three runs of one setting and schedule (seed 0 twice,
    seed 1 once), the trained policy and the demonstrator, and the validation curves."""
    from attention_rl.report import make_stage1_report

    root = runs["runs"]["s1_ref"].parent
    markdown, written = make_stage1_report(root, tmp_path)
    table = pd.read_csv(written["stage1_results"])
    assert list(table.policy) == ["sarl", "orca_demonstrator"]
    assert set(table.n_runs) == {3} and set(table.seeds) == {"0,1"}
    assert set(table.schedule) == {f"10 demos x 2 epochs, {RL_EPISODES} RL episodes x 5 batches, target every 10"}
    assert written["plot_stage1_validation"].stat().st_size > 0
    assert "circle_crossing" in markdown


def test_stage1_resumed_run_equals_the_uninterrupted_run(runs):
    ref, resumed = runs["runs"]["s1_ref"], runs["runs"]["s1_kill"]
    pd.testing.assert_frame_equal(without_timings(metrics(ref)), without_timings(metrics(resumed)))
    pd.testing.assert_frame_equal(pd.read_csv(ref / "validation.csv"), pd.read_csv(resumed / "validation.csv"))
    test_ref = json.loads((ref / "stage1_metrics.json").read_text())["test"]
    test_resumed = json.loads((resumed / "stage1_metrics.json").read_text())["test"]
    assert test_ref == test_resumed
    a, b = scorer_state(ref / "scorer.pt"), scorer_state(resumed / "scorer.pt")
    assert all(torch.equal(a[k], b[k]) for k in a), "the exported scorers differ"


def test_stage1_another_seed_gives_other_results(runs):
    ref, other = runs["runs"]["s1_ref"], runs["runs"]["s1_seed1"]
    assert metrics(other)["episode"].tolist() == list(range(1, RL_EPISODES + 1))
    assert not without_timings(metrics(ref)).equals(without_timings(metrics(other)))
    a, b = scorer_state(ref / "scorer.pt"), scorer_state(other / "scorer.pt")
    assert not all(torch.equal(a[k], b[k]) for k in a)


# ----------------------------------------------------------------------------------------------
# stage 2
# ----------------------------------------------------------------------------------------------
def result(run_dir: Path) -> dict:
    record = json.loads((run_dir / "metrics.json").read_text())
    return {k: v for k, v in record.items() if k not in ("wall_seconds", "config", "code_revision")}


def test_stage2_killed_run_resumes_to_the_full_epoch_count(runs):
    killed = runs["killed"]["s2_kill"]
    assert killed["was_running"] and killed["returncode"] == -signal.SIGKILL
    assert 1 <= killed["at"] < EPOCHS, f"killed at epoch {killed['at']}: resume not exercised"
    final = metrics(runs["runs"]["s2_kill"])
    assert final["epoch"].tolist() == list(range(1, EPOCHS + 1))
    assert_kept_before_kill(killed, final, "epoch")
    assert f"'resumed_from_epoch': {killed['at']}" in runs["objects"]["s2_kill"].tail(400)
    assert result(runs["runs"]["s2_kill"])["epochs"] == EPOCHS


def test_stage2_resumed_run_equals_the_uninterrupted_run(runs):
    ref, resumed = runs["runs"]["s2_ref"], runs["runs"]["s2_kill"]
    pd.testing.assert_frame_equal(without_timings(metrics(ref)), without_timings(metrics(resumed)))
    assert result(ref) == result(resumed)


def test_stage2_another_seed_gives_other_results(runs):
    ref, other = result(runs["runs"]["s2_ref"]), result(runs["runs"]["s2_seed1"])
    assert other["seed"] == 1 and other["epochs"] == EPOCHS
    assert (ref["ade"], ref["fde"]) != (other["ade"], other["fde"])
    assert ref["baselines"] == other["baselines"]  # same windows: only the model changed
