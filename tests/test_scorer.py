"""The scorer artifact: round trip, safe loading, clear errors."""

import pickle
from pathlib import Path

import numpy as np
import pytest
import torch

from attention_rl.features import FeatureSpec
from attention_rl.networks import ValueNetwork
from attention_rl.scorer import (
    FORMAT_VERSION,
    FrozenScorer,
    ScorerFormatError,
    export_scorer,
    load_scorer,
    random_scorer,
)


def scene(T=6, P=5, seed=0):
    g = torch.Generator().manual_seed(seed)
    pos = torch.rand(T, P, 2, generator=g) * 6 - 3
    vel = torch.rand(T, P, 2, generator=g) * 2 - 1
    pres = torch.rand(T, P, generator=g) > 0.25
    pres[0] = torch.tensor([True] + [False] * (P - 1))  # frame 0: a pedestrian alone
    return pos, vel, pres


@pytest.fixture()
def exported(tmp_path):
    torch.manual_seed(3)
    net = ValueNetwork()
    path = tmp_path / "scorer.pt"
    provenance = {"config": {"lr": 0.01, "dims": (1, 2)}, "metrics": {"success": np.float32(0.9)}}
    export_scorer(net, path, provenance)
    return net, path


def test_round_trip_identical_attention(exported):
    net, path = exported
    fs = load_scorer(path, expected_spec=FeatureSpec())
    pos, vel, pres = scene()
    w = fs.attention(pos, vel, pres)
    ref = FrozenScorer(net.scorer).attention(pos, vel, pres)
    assert torch.equal(w, ref)
    assert fs.provenance["config"]["dims"] == [1, 2]
    assert "code_revision" in fs.provenance
    assert isinstance(fs.provenance["metrics"]["success"], float)


def test_weights_only_load_of_the_raw_file(exported):
    _, path = exported
    payload = torch.load(path, weights_only=True)
    assert payload["format_version"] == FORMAT_VERSION
    assert payload["feature_spec"] == FeatureSpec().to_dict()
    assert payload["network"]["mlp1_dims"] == [150, 100]


def test_attention_rows_and_masks(exported):
    fs = load_scorer(exported[1])
    pos, vel, pres = scene()
    w, logits = fs.attention(pos, vel, pres, radii=torch.full((5,), 0.25), return_logits=True)
    assert w.shape == logits.shape == (6, 5, 5) and not w.requires_grad
    assert torch.all(w[0] == 0)  # alone
    assert torch.all(w.diagonal(dim1=1, dim2=2) == 0)
    mask = pres[:, :, None] & pres[:, None, :] & ~torch.eye(5, dtype=torch.bool)
    assert torch.all(w[~mask] == 0)
    rows = mask.any(-1)
    assert torch.allclose(w.sum(-1)[rows], torch.ones(int(rows.sum())), atol=1e-5)
    # one frame at a time == all frames at once; numpy accepted
    w2 = fs.attention(pos[3].numpy(), vel[3].numpy(), pres[3].numpy())
    assert w2.shape == (5, 5) and torch.allclose(w2, fs.attention(pos, vel, pres)[3], atol=1e-6)


def test_chunking_does_not_change_results(exported, monkeypatch):
    import attention_rl.scorer as mod

    fs = load_scorer(exported[1])
    pos, vel, pres = scene(T=9)
    full = fs.attention(pos, vel, pres)
    monkeypatch.setattr(mod, "PAIRS_PER_CHUNK", 50)  # 2 frames a chunk
    assert torch.allclose(fs.attention(pos, vel, pres), full, atol=1e-6)


def test_spec_mismatch_names_the_field(exported):
    with pytest.raises(ScorerFormatError, match="cell_size"):
        load_scorer(exported[1], expected_spec=FeatureSpec(cell_size=0.5))
    with pytest.raises(ScorerFormatError, match="channels"):
        load_scorer(exported[1], expected_spec=FeatureSpec(channels=("occupancy",)))


def test_format_version_mismatch(exported, tmp_path):
    payload = torch.load(exported[1], weights_only=True)
    payload["format_version"] = FORMAT_VERSION + 1
    bad = tmp_path / "v2.pt"
    torch.save(payload, bad)
    with pytest.raises(ScorerFormatError, match="format_version"):
        load_scorer(bad)


def test_truncated_file_names_path(exported, tmp_path):
    data = exported[1].read_bytes()
    bad = tmp_path / "truncated.pt"
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(ScorerFormatError, match="truncated.pt"):
        load_scorer(bad)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a torch file")
    with pytest.raises(ScorerFormatError, match="junk.pt"):
        load_scorer(junk)


class _Evil:
    def __init__(self, flag: Path) -> None:
        self.flag = flag

    def __reduce__(self):
        return (exec, (f"open({str(self.flag)!r}, 'w').write('pwned')",))


def test_pickle_carrying_code_is_refused(exported, tmp_path):
    flag = tmp_path / "flag.txt"
    payload = torch.load(exported[1], weights_only=True)
    payload["provenance"] = {"x": _Evil(flag)}
    bad = tmp_path / "evil.pt"
    torch.save(payload, bad, pickle_module=pickle)
    with pytest.raises(ScorerFormatError, match="evil.pt"):
        load_scorer(bad)
    assert not flag.exists()


def test_random_scorer_seeded_and_global_rng_untouched():
    torch.manual_seed(0)
    before = torch.rand(1)
    torch.manual_seed(0)
    a = random_scorer(5)
    after = torch.rand(1)
    assert torch.equal(before, after)
    b, c = random_scorer(5), random_scorer(6)
    pos, vel, pres = scene()
    assert torch.equal(a.attention(pos, vel, pres), b.attention(pos, vel, pres))
    assert not torch.equal(a.attention(pos, vel, pres), c.attention(pos, vel, pres))
    assert a.provenance["kind"] == "random"


def test_bad_shapes_named(exported):
    fs = load_scorer(exported[1])
    pos, vel, pres = scene()
    with pytest.raises(ValueError, match="velocities"):
        fs.attention(pos, vel[:, :3], pres)
