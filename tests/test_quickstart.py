"""pipelines.quickstart: overrides go to the stage that has the key; the closing table reads both runs."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from pipelines import quickstart
from pipelines.config import UserError


def test_overrides_are_routed_to_the_stage_that_has_the_key(tmp_path):
    routed, out = quickstart.route_overrides(
        ["seed=1", "data.fold=hotel", "env.human_num=3", "stage2.train.epochs=1", f"out={tmp_path}"])
    assert routed == {"stage1": ["seed=1", "env.human_num=3"],
                      "stage2": ["seed=1", "data.fold=hotel", "train.epochs=1"]}
    assert out == tmp_path


@pytest.mark.parametrize("arg, words", [
    ("nonsense=1", ["nonsense", "neither stage"]),
    ("hydra.run.dir=x", ["out=DIR"]),
])
def test_bad_overrides_are_refused_before_any_work(arg, words):
    with pytest.raises(UserError) as info:
        quickstart.route_overrides([arg])
    assert all(word in str(info.value) for word in words), str(info.value)


def test_output_folder_must_be_writable(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("a file, not a folder")
    with pytest.raises(UserError, match="out=.*not writable"):
        quickstart.check_output_folder(blocker / "run")
    quickstart.check_output_folder(tmp_path / "new" / "run")
    assert (tmp_path / "new" / "run").is_dir() and not list((tmp_path / "new" / "run").iterdir())


def test_summary_table_reads_both_runs(tmp_path: Path):
    (tmp_path / "s1").mkdir()
    (tmp_path / "s2").mkdir()
    (tmp_path / "s1" / "stage1_metrics.json").write_text(json.dumps({
        "scenario": "circle_crossing", "human_num": 5,
        "test": {"sarl": {"success_rate": 0.9, "collision_rate": 0.05},
                 "orca_demonstrator": {"success_rate": 0.95, "collision_rate": 0.0}}}))
    (tmp_path / "s2" / "metrics.json").write_text(json.dumps({
        "fold": "eth", "model": "social_lstm", "fusion": "embed", "n_trajectories": 181, "ade": 0.61, "fde": 1.2,
        "baselines": {"constant_velocity": {"ade": 0.995, "fde": 2.234}, "linear": {"ade": 1.02, "fde": 2.18}}}))
    table = quickstart.summary_table(tmp_path / "s1", tmp_path / "s2").splitlines()
    assert len(table) == 2 + 2 + 3
    assert "| sarl | 0.900 | 0.050 |" in table[2] and "orca_demonstrator | 0.950 | 0.000" in table[3]
    assert "social_lstm (embed) | | | 0.610 | 1.200 |" in table[4]
    assert "constant_velocity | | | 0.995 | 2.234 |" in table[5] and "linear | | | 1.020 | 2.180 |" in table[6]
