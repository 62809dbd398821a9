"""Artifacts (scorer, stage 2 checkpoints, stage 1 checkpoints): every broken file is refused with a
message naming the file and what is wrong; a file carrying code is refused and the code never runs."""

from __future__ import annotations

import os
import pickle
from collections.abc import Callable
from pathlib import Path

import pytest
import torch
from _rel import examples, tiny_windows
from hypothesis import given
from hypothesis import strategies as st

from attention_rl import training
from attention_rl.features import FeatureSpec
from attention_rl.networks import ValueNetwork
from attention_rl.rl import RLTrainer, make_logger
from attention_rl.scorer import FORMAT_VERSION, ScorerFormatError, export_scorer, load_scorer
from pipelines.config import ResumeError, compose_stage
from pipelines.settings import stage1_settings
from predictor.model.network import ModelConfig
from predictor.training.checkpoint import CHECKPOINT_VERSION, CheckpointError, load_checkpoint
from predictor.training.config import TrainConfig
from predictor.training.loop import train

SMALL = dict(mlp1_dims=(16, 16), mlp2_dims=(16, 8), attention_dims=(16, 1), mlp3_dims=(16, 1))


class CarriesCode:
    """Unpickling this runs a shell command (what a malicious artifact would do)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def assert_refused_code(load, path: Path, marker: Path, error: type[Exception]) -> None:
    with pytest.raises(error) as info:
        load(path)
    assert str(path) in str(info.value) and "refused" in str(info.value), str(info.value)
    assert "system" in str(info.value), "the message should name the refused global"
    assert not marker.exists(), "the code in the file ran"


def corrupt_copies(raw: bytes, cut: float, flip: float) -> tuple[bytes, bytes]:
    """A truncated copy and one with a single byte flipped."""
    n = int(cut * len(raw))
    i = int(flip * len(raw))
    flipped = bytearray(raw)
    flipped[i] ^= 0xFF
    return raw[:n], bytes(flipped)


def assert_corrupt_refused_or_identical(load_state: Callable[[Path], dict[str, torch.Tensor]],
                                        error: type[Exception], good: Path, bad: Path,
                                        expected: dict[str, torch.Tensor], cut: float, flip: float) -> None:
    """A truncated copy of ``good`` (written to ``bad``) is refused with a message naming the file;
    a copy with one byte flipped is refused too, or (the flip hit padding) loads to exactly ``expected``."""
    truncated, flipped = corrupt_copies(good.read_bytes(), cut, flip)
    bad.write_bytes(truncated)
    with pytest.raises(error) as info:
        load_state(bad)
    assert str(bad) in str(info.value)
    bad.write_bytes(flipped)
    try:
        loaded = load_state(bad)
    except error as refused:
        assert str(bad) in str(refused)
    else:
        for key, value in expected.items():
            assert torch.equal(loaded[key], value), key


# ----------------------------------------------------------------------------------------------
# the scorer
# ----------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def scorer_file(tmp_path_factory):
    torch.manual_seed(0)
    net = ValueNetwork(FeatureSpec(), **SMALL)
    path = tmp_path_factory.mktemp("scorer") / "scorer.pt"
    export_scorer(net, path, {"note": "reliability"})
    return path, net


@examples(25)
@given(cut=st.floats(0, 1, exclude_max=True), flip=st.floats(0, 1, exclude_max=True))
def test_truncated_or_flipped_scorer_is_refused_or_identical(scorer_file, scratch, cut, flip):
    path, net = scorer_file
    assert_corrupt_refused_or_identical(lambda p: load_scorer(p).scorer.state_dict(), ScorerFormatError,
                                        path, scratch("scorer.pt"), net.scorer.state_dict(), cut, flip)


def test_every_byte_of_the_scorer_zip_directory_flipped_is_refused_or_identical(scorer_file, tmp_path):
    """Each byte of the zip's central directory and end record (the last 2 KB) flipped in turn: refused, or the
    very same weights (a flip there once made torch read another record's bytes as a weight, silently; the
    file's weights_sha256 now catches it)."""
    path, net = scorer_file
    raw = path.read_bytes()
    expected = net.scorer.state_dict()
    bad = tmp_path / "flipped.pt"
    for i in range(max(0, len(raw) - 2048), len(raw)):
        flipped = bytearray(raw)
        flipped[i] ^= 0xFF
        bad.write_bytes(bytes(flipped))
        try:
            loaded = load_scorer(bad).scorer.state_dict()
        except ScorerFormatError as refused:
            assert str(bad) in str(refused)
        else:
            for key, value in expected.items():
                assert torch.equal(loaded[key], value), (i, key)


def test_scorer_with_another_format_version(scorer_file, tmp_path):
    path, _ = scorer_file
    payload = torch.load(path, weights_only=True)
    payload["format_version"] = FORMAT_VERSION + 1
    torch.save(payload, tmp_path / "v2.pt")
    with pytest.raises(ScorerFormatError, match=rf"format_version differs: file has {FORMAT_VERSION + 1}"):
        load_scorer(tmp_path / "v2.pt")


@pytest.mark.parametrize("field, value", [("cell_count", 6), ("cell_size", 0.5), ("default_radius", 0.25),
                                          ("channels", ("occupancy",)), ("speed_eps", 0.1)])
def test_scorer_whose_feature_spec_differs(scorer_file, field, value):
    path, _ = scorer_file
    expected = FeatureSpec(**{field: value})
    with pytest.raises(ScorerFormatError) as info:
        load_scorer(path, expected_spec=expected)
    assert str(path) in str(info.value) and f"feature_spec.{field} differs" in str(info.value)


def test_scorer_carrying_code_is_refused(scorer_file, tmp_path):
    path, _ = scorer_file
    payload = torch.load(path, weights_only=True)
    marker = tmp_path / "ran"
    payload["provenance"] = {"evil": CarriesCode(marker)}
    torch.save(payload, tmp_path / "evil.pt")
    assert_refused_code(load_scorer, tmp_path / "evil.pt", marker, ScorerFormatError)


@pytest.mark.parametrize("payload, words", [([1, 2], "expected a dict"), ({"format_version": 1}, "missing fields")])
def test_scorer_that_is_not_a_scorer(tmp_path, payload, words):
    torch.save(payload, tmp_path / "x.pt")
    with pytest.raises(ScorerFormatError, match=words):
        load_scorer(tmp_path / "x.pt")


def test_scorer_missing_file_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="nothing.pt"):
        load_scorer(tmp_path / "nothing.pt")


# ----------------------------------------------------------------------------------------------
# stage 2 checkpoints
# ----------------------------------------------------------------------------------------------
TINY_MODEL = ModelConfig(fusion="none", embedding_dim=4, hidden_dim=8)


def tiny_train_config(run_dir: Path, epochs: int = 1) -> TrainConfig:
    return TrainConfig(epochs=epochs, batch_windows=4, num_threads=1, attention_cache_dir=None,
                       checkpoint_dir=str(run_dir / "checkpoints"), eval_batch_windows=8)


@pytest.fixture(scope="module")
def stage2_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("stage2")
    train(TINY_MODEL, tiny_train_config(run_dir), tiny_windows([3, 2, 4, 2]), tiny_windows([2, 3], seed=1), None,
          run_dir)
    return run_dir


@examples(25)
@given(cut=st.floats(0, 1, exclude_max=True), flip=st.floats(0, 1, exclude_max=True))
def test_truncated_or_flipped_checkpoint_is_refused_or_identical(stage2_run, scratch, cut, flip):
    good = stage2_run / "checkpoints" / "last.pt"
    model, _ = load_checkpoint(good)
    assert_corrupt_refused_or_identical(lambda p: load_checkpoint(p)[0].state_dict(), CheckpointError,
                                        good, scratch("last.pt"), model.state_dict(), cut, flip)


def test_resume_from_a_truncated_checkpoint_names_it(stage2_run, tmp_path):
    run_dir = tmp_path / "run"
    (run_dir / "checkpoints").mkdir(parents=True)
    last = run_dir / "checkpoints" / "last.pt"
    last.write_bytes((stage2_run / "checkpoints" / "last.pt").read_bytes()[:500])
    with pytest.raises(CheckpointError, match=str(last)):
        train(TINY_MODEL, tiny_train_config(run_dir, epochs=2), tiny_windows([3, 2]), tiny_windows([2]), None,
              run_dir, resume=True)


def checkpoint_dict(stage2_run) -> dict:
    return torch.load(stage2_run / "checkpoints" / "last.pt", weights_only=True)


@pytest.mark.parametrize("edit, words", [
    (lambda c: c.update(format_version=CHECKPOINT_VERSION + 1), "format_version differs: file has 2"),
    (lambda c: c.pop("model"), "missing fields ['model']"),
    (lambda c: c["model_config"].update(hidden_dim=16), "do not fit its model_config"),
    (lambda c: c["model_config"].update(fusion="magic"), "bad model_config"),
])
def test_checkpoint_with_wrong_contents(stage2_run, tmp_path, edit, words):
    ckpt = checkpoint_dict(stage2_run)
    edit(ckpt)
    torch.save(ckpt, tmp_path / "bad.pt")
    with pytest.raises(CheckpointError) as info:
        load_checkpoint(tmp_path / "bad.pt")
    assert str(tmp_path / "bad.pt") in str(info.value) and words in str(info.value), str(info.value)


def test_checkpoint_carrying_code_is_refused(stage2_run, tmp_path):
    ckpt = checkpoint_dict(stage2_run)
    marker = tmp_path / "ran"
    ckpt["history"] = [CarriesCode(marker)]
    torch.save(ckpt, tmp_path / "evil.pt")
    assert_refused_code(load_checkpoint, tmp_path / "evil.pt", marker, CheckpointError)


def test_checkpoint_pickled_without_torch_zip_is_refused(tmp_path):
    (tmp_path / "raw.pt").write_bytes(pickle.dumps({"format_version": 1}))
    with pytest.raises(CheckpointError, match="not a complete stage 2 checkpoint"):
        load_checkpoint(tmp_path / "raw.pt")


# ----------------------------------------------------------------------------------------------
# stage 1 checkpoints (RLTrainer state, as the pipeline writes and resumes it)
# ----------------------------------------------------------------------------------------------
STAGE1_TINY = ["preset=quick", "env.human_num=2", "env.max_humans=3", "env.time_limit=3.0", "eval.val_episodes=1",
               "algo.rl.capacity=400", "algo.rl.batch_size=8", "algo.rl.batches_per_episode=1",
               "network.mlp1_dims=[16,16]", "network.mlp2_dims=[16,8]", "network.attention_dims=[16,1]",
               "network.mlp3_dims=[16,1]"]


def tiny_settings(*overrides: str):
    return stage1_settings(compose_stage("stage1", STAGE1_TINY + list(overrides)))


def run_rl_phase(settings, run_dir: Path, net=None):
    """Stage 1's RL loop on its own (no imitation) in ``run_dir``."""
    env, eval_env = training.make_env(settings), training.make_env(settings)
    return training.rl_phase(settings, env, eval_env, net or training.make_network(settings), None, run_dir,
                             run_dir / "checkpoints", make_logger(None), training.RunClock())


@pytest.fixture(scope="module")
def stage1_checkpoint(tmp_path_factory):
    """rl.pt as the loop writes it after one episode."""
    settings = tiny_settings("algo.rl.episodes=1")
    torch.manual_seed(0)
    run_dir = tmp_path_factory.mktemp("stage1")
    run_rl_phase(settings, run_dir)
    return settings, run_dir / "checkpoints" / "rl.pt"


RL_KEYS = training.RL_STATE_KEYS


def resume_state(settings, path):
    return training.load_resume_state(path, settings, training.make_network(settings), RL_KEYS)


def test_stage1_checkpoint_round_trip(stage1_checkpoint):
    settings, path = stage1_checkpoint
    state = resume_state(settings, path)
    trainer = RLTrainer(training.make_env(settings), training.make_network(settings), settings.rl)
    trainer.load_state_dict(state)
    assert trainer.episode == 1 and len(trainer.history) == 1


@examples(15)
@given(cut=st.floats(0, 1, exclude_max=True))
def test_truncated_stage1_checkpoint_is_refused(stage1_checkpoint, scratch, cut):
    settings, path = stage1_checkpoint
    raw = path.read_bytes()
    bad = scratch("rl.pt")
    bad.write_bytes(raw[: int(cut * len(raw))])
    with pytest.raises(ResumeError) as info:
        resume_state(settings, bad)
    assert str(bad) in str(info.value)


@pytest.mark.parametrize("edit, words", [
    (lambda s: s.update(format_version=2), "format_version differs: file has 2, expected 1"),
    (lambda s: s["feature_spec"].update(cell_size=2.0), "feature_spec.cell_size differs: file has 2.0"),
    (lambda s: s["net_sizes"].update(mlp3_dims=[32, 1]), "net_sizes.mlp3_dims differs"),
    (lambda s: s.update(seed=5), "seed differs: file has 5, this run has 0"),
    (lambda s: s.pop("format_version"), "missing fields ['format_version']"),
    (lambda s: s.pop("memory"), "missing fields ['memory']"),
])
def test_stage1_checkpoint_that_does_not_fit_this_run(stage1_checkpoint, tmp_path, edit, words):
    settings, path = stage1_checkpoint
    state = torch.load(path, weights_only=True)
    edit(state)
    torch.save(state, tmp_path / "rl.pt")
    with pytest.raises(ResumeError) as info:
        resume_state(settings, tmp_path / "rl.pt")
    assert str(tmp_path / "rl.pt") in str(info.value) and words in str(info.value), str(info.value)


def test_stage1_checkpoint_whose_memory_does_not_fit(stage1_checkpoint, tmp_path):
    settings, path = stage1_checkpoint
    state = torch.load(path, weights_only=True)
    state["memory"]["capacity"] = 999
    torch.save(state, tmp_path / "rl.pt")
    checked = resume_state(settings, tmp_path / "rl.pt")
    trainer = RLTrainer(training.make_env(settings), training.make_network(settings), settings.rl)
    with pytest.raises(ResumeError, match="cannot restore the RL trainer.*capacity 999"):
        training.restore(tmp_path / "rl.pt", "the RL trainer", lambda: trainer.load_state_dict(checked))


def test_stage1_checkpoint_carrying_code_is_refused(stage1_checkpoint, tmp_path):
    settings, path = stage1_checkpoint
    state = torch.load(path, weights_only=True)
    marker = tmp_path / "ran"
    state["history"] = [CarriesCode(marker)]
    torch.save(state, tmp_path / "evil.pt")
    assert_refused_code(lambda p: resume_state(settings, p), tmp_path / "evil.pt", marker, ResumeError)


def resumed_run_dir(tmp_path: Path, stage1_checkpoint, edit) -> Path:
    """A run folder whose rl.pt is the fixture's checkpoint after ``edit(raw bytes) -> bytes``."""
    _, path = stage1_checkpoint
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "rl.pt").write_bytes(edit(path.read_bytes()))
    return tmp_path


def resave(change):
    def edit(raw: bytes) -> bytes:
        import io

        state = torch.load(io.BytesIO(raw), weights_only=True)
        change(state)
        out = io.BytesIO()
        torch.save(state, out)
        return out.getvalue()
    return edit


@pytest.mark.parametrize("edit, words", [
    (lambda raw: raw[:1000], "not a complete stage 1 checkpoint"),
    (resave(lambda s: s.update(format_version=99)), "format_version differs: file has 99"),
    (resave(lambda s: s.update(history=[CarriesCode(Path("/nonexistent/ran"))])), "carries objects other than"),
])
def test_resumed_rl_loop_refuses_a_broken_checkpoint(tmp_path, stage1_checkpoint, edit, words):
    """The loop's own resume path (rl_phase with resume=true) refuses the file before restoring anything."""
    run_dir = resumed_run_dir(tmp_path, stage1_checkpoint, edit)
    with pytest.raises(ResumeError) as info:
        run_rl_phase(tiny_settings("algo.rl.episodes=2", "resume=true"), run_dir)
    assert str(run_dir / "checkpoints" / "rl.pt") in str(info.value) and words in str(info.value), str(info.value)


def test_resumed_rl_loop_with_other_network_sizes_names_the_field(tmp_path, stage1_checkpoint):
    run_dir = resumed_run_dir(tmp_path, stage1_checkpoint, lambda raw: raw)
    settings = tiny_settings("algo.rl.episodes=2", "resume=true", "network.mlp3_dims=[32,1]")
    with pytest.raises(ResumeError, match="net_sizes.mlp3_dims differs"):
        run_rl_phase(settings, run_dir)


def test_resumed_rl_loop_continues_from_the_checkpoint(tmp_path, stage1_checkpoint):
    run_dir = resumed_run_dir(tmp_path, stage1_checkpoint, lambda raw: raw)
    trainer, validations = run_rl_phase(tiny_settings("algo.rl.episodes=2", "resume=true"), run_dir)
    assert trainer.episode == 2 and [h["episode"] for h in trainer.history] == [1.0, 2.0]
    assert [v["episode"] for v in validations] == [1.0, 2.0]
