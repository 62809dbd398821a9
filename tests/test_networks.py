"""Attention scorer, value network and SB3 extractor: shapes, masking, no NaN."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from attention_rl.features import frame_features
from attention_rl.networks import AttentionExtractor, AttentionScorer, ValueNetwork, masked_softmax
from attention_rl.obs import observation_features

MAX_H = 4


def scene(T=3, P=5, seed=0, goals=True):
    g = torch.Generator().manual_seed(seed)
    pos = torch.rand(T, P, 2, generator=g) * 6 - 3
    vel = torch.rand(T, P, 2, generator=g) * 2 - 1
    pres = torch.rand(T, P, generator=g) > 0.2
    kw = dict(goals=torch.rand(T, P, 2, generator=g) * 8 - 4, v_pref=torch.ones(T, P)) if goals else {}
    return frame_features(pos, vel, None, pres, **kw)


def test_masked_softmax_rows_and_empty_rows():
    logits = torch.tensor([[1.0, 2.0, 3.0], [5.0, -1.0, 0.0]], requires_grad=True)
    mask = torch.tensor([[True, False, True], [False, False, False]])
    w = masked_softmax(logits, mask)
    expected = torch.softmax(torch.tensor([1.0, 3.0]), 0)
    assert torch.allclose(w[0], torch.tensor([expected[0], 0.0, expected[1]]))
    assert torch.equal(w[1], torch.zeros(3))
    w.sum().backward()
    assert torch.isfinite(logits.grad).all()


def test_scorer_shapes_and_rows_sum_to_one():
    f = scene()
    scorer = AttentionScorer()
    w, logits, h = scorer(f)
    assert w.shape == (3, 5, 5) and logits.shape == (3, 5, 5) and h.shape == (3, 5, 5, 50)
    has = f.pair_mask.any(-1)
    assert torch.allclose(w.sum(-1)[has], torch.ones(int(has.sum())), atol=1e-5)
    assert torch.all(w[~f.pair_mask] == 0) and torch.all(logits[~f.pair_mask] == 0)


def test_lone_pedestrian_zero_weights_no_nan_in_grad():
    pos = torch.tensor([[0.0, 0.0], [1.0, 1.0]])
    f = frame_features(pos, torch.zeros(2, 2), None, torch.tensor([True, False]), goals=pos,
                       v_pref=torch.ones(2))
    net = ValueNetwork()
    v, w = net(f)
    assert torch.equal(w, torch.zeros(2, 2)) and torch.isfinite(v).all()
    v.sum().backward()
    assert all(torch.isfinite(p.grad).all() for p in net.parameters() if p.grad is not None)


def test_neighbour_permutation_equivariance():
    pos = torch.randn(5, 2)
    vel = torch.randn(5, 2)
    pres = torch.ones(5, dtype=torch.bool)
    scorer = AttentionScorer()
    w0, _, _ = scorer(frame_features(pos, vel, None, pres, targets=[0]))
    perm = torch.tensor([0, 3, 1, 4, 2])
    w1, _, _ = scorer(frame_features(pos[perm], vel[perm], None, pres, targets=[0]))
    assert torch.allclose(w0[0, perm], w1[0], atol=1e-6)


def test_value_network_sizes_configurable_and_goal_required():
    net = ValueNetwork(mlp1_dims=(32, 16), mlp2_dims=(16, 8), attention_dims=(16, 1), mlp3_dims=(20, 1))
    v, w = net(scene())
    assert v.shape == (3, 5) and w.shape == (3, 5, 5)
    assert net.joint_dim == 4 + 2 + 8
    assert net.sizes()["mlp3_dims"] == [20, 1]
    with pytest.raises(ValueError, match="goal"):
        net(scene(goals=False))
    with pytest.raises(ValueError, match="end with 1"):
        ValueNetwork(mlp3_dims=(10, 2))


def obs_space():
    return gym.spaces.Dict({
        "ego": gym.spaces.Box(-np.inf, np.inf, (9,), np.float32),
        "humans": gym.spaces.Box(-np.inf, np.inf, (MAX_H, 5), np.float32),
        "mask": gym.spaces.MultiBinary(MAX_H),
    })


def sample_obs(B, seed=0):
    rng = np.random.default_rng(seed)
    ego = rng.uniform(-3, 3, (B, 9)).astype(np.float32)
    ego[:, 4] = 0.3
    ego[:, 7] = 1.0
    humans = rng.uniform(-3, 3, (B, MAX_H, 5)).astype(np.float32)
    humans[..., 4] = 0.3
    mask = (rng.uniform(size=(B, MAX_H)) > 0.3).astype(np.int8)
    humans[mask == 0] = 0
    return {"ego": ego, "humans": humans, "mask": mask}


def test_observation_features_ego_target():
    obs = sample_obs(6)
    f = observation_features(obs)
    assert f.pair_feats.shape == (6, 1, MAX_H + 1, 7) and f.goal_feats.shape == (6, 1, 4)
    assert torch.equal(f.pair_mask[:, 0, 1:], torch.from_numpy(obs["mask"] == 1))
    assert not f.pair_mask[:, 0, 0].any()
    single = observation_features({k: v[2] for k, v in obs.items()})
    assert single.pair_feats.shape == (1, MAX_H + 1, 7)
    assert torch.allclose(single.pair_feats, f.pair_feats[2]) and torch.allclose(single.maps, f.maps[2])
    # ego standing still: its theta orients the frame
    o = {k: v[0].copy() for k, v in obs.items()}
    o["ego"][:] = [0, 0, 0, 0, 0.3, 0, 5, 1.0, np.pi / 2]
    o["humans"][0] = [0, 2, 1, 0, 0.3]
    o["mask"][:] = [1, 0, 0, 0]
    g = observation_features(o)
    assert torch.allclose(g.pair_feats[0, 1, :4], torch.tensor([2.0, 0.0, 0.0, -1.0]), atol=1e-6)
    # standing still: no velocity along or across the goal direction
    assert torch.allclose(g.goal_feats[0], torch.tensor([5.0, 0.0, 0.0, 1.0]), atol=1e-6)
    o["ego"][2:4] = [0.6, 0.8]  # walking: goal (0, 5) straight up -> along 0.8, across -0.6
    h = observation_features(o)
    assert torch.allclose(h.goal_feats[0], torch.tensor([5.0, 0.8, -0.6, 1.0]), atol=1e-6)


def test_attention_extractor_matches_value_network_joint_state():
    space = obs_space()
    ext = AttentionExtractor(space)
    assert ext.features_dim == 56
    obs = sample_obs(4)
    # SB3 hands the extractor float tensors (MultiBinary preprocessed to float)
    t_obs = {k: torch.as_tensor(v, dtype=torch.float32) for k, v in obs.items()}
    out = ext(t_obs)
    assert out.shape == (4, 56) and torch.isfinite(out).all()
    net = ValueNetwork()
    net.scorer.load_state_dict(ext.scorer.state_dict())
    joint, _ = net.joint_state(observation_features(obs))
    assert torch.allclose(joint[:, 0], out, atol=1e-6)
    with pytest.raises(ValueError, match="ego/humans/mask"):
        AttentionExtractor(gym.spaces.Dict({"ego": space["ego"]}))


def test_drop_absent_and_compact_keep_values():
    obs = sample_obs(7, seed=4)
    obs["mask"][:, -1] = 0  # a slot that is padding everywhere
    net = ValueNetwork().eval()
    with torch.no_grad():
        v_full, w_full = net(observation_features(obs))
        f = observation_features(obs, drop_absent=True)
        assert f.pair_feats.shape[-2] == MAX_H  # ego + the 3 slots used somewhere
        v, w = net(f.compact())
    assert torch.allclose(v, v_full, atol=1e-6)
    assert torch.allclose(w.sum(-1), w_full.sum(-1), atol=1e-6)


def test_weights_and_logits_equal_the_full_forward_with_maps_per_pair_or_per_neighbour():
    """The exported path (split first layer, no mlp2) is the same function as forward's weights."""
    import torch

    from attention_rl.features import FeatureSpec, frame_features
    from attention_rl.networks import AttentionScorer

    torch.manual_seed(0)
    scorer = AttentionScorer(FeatureSpec()).eval()
    pos = torch.rand(3, 9, 2) * 6
    vel = torch.randn(3, 9, 2)
    present = torch.rand(3, 9) > 0.25
    present[2] = False
    present[2, 4] = True  # a pedestrian alone: no weights
    with torch.no_grad():
        full = frame_features(pos, vel, None, present)
        by_neighbour = frame_features(pos, vel, None, present, maps_by_neighbour=True)
        assert by_neighbour.maps.shape == (3, 1, 9, full.maps.shape[-1])
        weights, logits, _ = scorer(full)
        for feats in (full, by_neighbour):
            w, logit = scorer.weights_and_logits(feats)
            torch.testing.assert_close(w, weights, atol=1e-6, rtol=1e-5)
            torch.testing.assert_close(logit, logits, atol=1e-5, rtol=1e-5)
    assert torch.all(weights[2] == 0)
