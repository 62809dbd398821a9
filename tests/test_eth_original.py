"""BIWI's ETH annotation beside Social GAN's file: what the two are, how the parts are cut, and the reader's grid
that changes phase. Reference values are computed here from the raw files, not from the project's own cut."""
from __future__ import annotations

import hashlib
import shutil

import numpy as np
import pandas as pd
import pytest

from crowdenv.trajectory_files import DataFileError, frame_grid, read_trajectory_file
from predictor.data import eth_original as E
from predictor.data.eth_ucy import SHIPPED_ROOT, DataConfig, load_files, load_split, split_files
from predictor.data.own_files import FilesConfig, read_file

ORIGINAL = SHIPPED_ROOT / E.ORIGINAL_DIR
OBSMAT_MD5 = "7c1428ba1ff1563a704f26f6e885a189"  # the public copy in crowdbotp/OpenTraj, datasets/ETH/seq_eth/


@pytest.fixture(scope="module")
def obsmat() -> np.ndarray:
    return np.loadtxt(ORIGINAL / E.OBSMAT_NAME)


@pytest.fixture(scope="module")
def sgan() -> np.ndarray:
    return np.loadtxt(SHIPPED_ROOT / "all_data" / "biwi_eth.txt")


def test_obsmat_is_the_public_copy(obsmat):
    assert hashlib.md5((ORIGINAL / E.OBSMAT_NAME).read_bytes()).hexdigest() == OBSMAT_MD5
    assert obsmat.shape == (8908, 8)
    assert "obsmat.txt" in (SHIPPED_ROOT / "SOURCE.md").read_text()


def test_both_versions_hold_the_same_pedestrians_and_sgan_resamples_every_10_frames(obsmat, sgan):
    assert set(np.unique(obsmat[:, 1])) == set(np.unique(sgan[:, 1])) and np.unique(sgan[:, 1]).size == 360
    one = obsmat[obsmat[:, 1] == 1]
    at_790 = sgan[(sgan[:, 1] == 1) & (sgan[:, 0] == 790)][0, 2:]
    between = [np.interp(790, one[:, 0], one[:, 2]), np.interp(790, one[:, 0], one[:, 4])]
    np.testing.assert_allclose(at_790, between, atol=0.006)  # Social GAN rounds to 2 decimals
    assert np.median(np.diff(np.unique(obsmat[:, 0]))) == 6 and np.median(np.diff(np.unique(sgan[:, 0]))) == 10


def test_the_velocity_columns_say_six_frames_are_0_4_s(obsmat):
    """Position plus velocity x dt against the next annotated position: 0.4 s fits, 0.24 s and 0.67 s do not."""
    table = pd.DataFrame(obsmat[:, [0, 1, 2, 4, 5, 7]], columns=["f", "p", "x", "y", "vx", "vy"])
    table = table.sort_values(["p", "f"])
    nxt = table.groupby("p")[["f", "x", "y"]].shift(-1)
    step = (nxt["f"] - table["f"]) == 6
    residual = {dt: float(np.median(np.hypot(nxt["x"] - table["x"] - table["vx"] * dt,
                                             nxt["y"] - table["y"] - table["vy"] * dt)[step]))
                for dt in (6 / 25, 0.4, 10 / 15)}
    assert residual[0.4] < 0.06 and residual[0.4] * 4 < min(residual[6 / 25], residual[10 / 15])


def test_parts_cover_social_gan_time_ranges_and_every_row_once(obsmat):
    sgan_val = np.loadtxt(SHIPPED_ROOT / "val" / "biwi_eth_val.txt")
    sgan_train = np.loadtxt(SHIPPED_ROOT / "train" / "biwi_eth_train.txt")
    parts = {p: np.loadtxt(ORIGINAL / name) for p, name in E.PARTS.items()}
    assert parts["test"].shape[0] == obsmat.shape[0]
    assert parts["train"][:, 0].max() < sgan_val[:, 0].min() <= parts["val"][:, 0].min()
    assert parts["train"][:, 0].min() == sgan_train[:, 0].min()
    assert parts["train"].shape[0] + parts["val"].shape[0] == obsmat.shape[0]
    by_frame = obsmat[np.lexsort((obsmat[:, 1], obsmat[:, 0]))]
    np.testing.assert_array_equal(parts["test"][:, :2], by_frame[:, :2])
    np.testing.assert_allclose(parts["test"][:, 2:], by_frame[:, [2, 4]], atol=1e-7)


def test_conversion_reproduces_the_shipped_parts(tmp_path):
    root = tmp_path / "root"
    for name in E.PARTS.values():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(SHIPPED_ROOT / name, root / name)
    (root / E.ORIGINAL_DIR).mkdir()
    shutil.copy(ORIGINAL / E.OBSMAT_NAME, root / E.ORIGINAL_DIR / E.OBSMAT_NAME)
    sums = E.write_original(root)
    for name in E.PARTS.values():
        assert (root / E.ORIGINAL_DIR / name).read_bytes() == (ORIGINAL / name).read_bytes()
    shipped = {name: digest for digest, name in (line.split("  ") for line in
                                                 (SHIPPED_ROOT / "MD5SUMS").read_text().splitlines())}
    assert all(shipped[name] == digest for name, digest in sums.items()) and len(sums) == 3


def test_malformed_obsmat_row_is_named(tmp_path):
    bad = tmp_path / "obsmat.txt"
    bad.write_text("780 1 8.4 0 3.5 1.6 0 0.1\n786 1 9.1 0 3.6\n")
    with pytest.raises(DataFileError, match=r"obsmat\.txt: row 2: expected 8 columns"):
        E.read_obsmat(bad)
    assert E.main(["--root", str(tmp_path / "nowhere")]) == 2


def test_eth_version_picks_the_files_and_refuses_unknown_values():
    sgan_paths = split_files(SHIPPED_ROOT, "hotel", "train", "sgan")
    original_paths = split_files(SHIPPED_ROOT, "hotel", "train", "original")
    changed = [(a.name, b.relative_to(SHIPPED_ROOT).as_posix()) for a, b in zip(sgan_paths, original_paths) if a != b]
    assert changed == [("biwi_eth_train.txt", "eth_original/train/biwi_eth_train.txt")]
    assert split_files(SHIPPED_ROOT, "eth", "test", "original") == [ORIGINAL / "all_data" / "biwi_eth.txt"]
    with pytest.raises(ValueError, match=r"data\.eth_version='true' is not one of \['sgan', 'original'\]"):
        DataConfig(eth_version="true")


def test_original_test_scene_windows(obsmat):
    """The same window rule on the true clock: 603 windows of 2,313 trajectories (Social GAN's file: 70 / 181)."""
    windows = load_split(DataConfig(fold="eth", eth_version="original", cache_dir=None), "test")
    assert (len(windows), windows.n_trajectories) == (603, 2313)
    assert windows.report["files"]["biwi_eth"]["frame_phase_changes"] == 2
    # every window starts on an annotated frame, and its 20 steps are 6 frame ids (0.4 s) apart in the raw rows
    assert np.isin(windows.frame_ids, obsmat[:, 0]).all()
    k = int(np.flatnonzero(windows.frame_ids > 4163)[0])  # a window after the first phase change
    first = windows.window_start[k]
    ped, frame0 = windows.ped_ids[first], windows.frame_ids[k]
    rows = obsmat[(obsmat[:, 1] == ped) & (obsmat[:, 0] >= frame0)][:20]
    np.testing.assert_array_equal(rows[:, 0], frame0 + 6 * np.arange(20))
    np.testing.assert_allclose(windows.positions[first], rows[:, [2, 4]], atol=1e-6)


def test_frame_grid_restarts_at_a_phase_change_and_never_joins_across_it():
    grid, off = frame_grid(np.array([0, 6, 12, 25, 31, 37]), 6)
    assert off.size == 0 and grid.tolist() == [0, 1, 2, 5, 6, 7]
    grid, off = frame_grid(np.array([0, 6, 16, 22]), 6)  # one empty step, new phase: index jumps >= 2
    assert grid.tolist() == [0, 1, 3, 4] and off.size == 0
    assert frame_grid(np.array([0, 6, 9, 12]), 6)[1].tolist() == [2, 3]  # 3 ids apart: off the grid


def test_reader_accepts_a_phase_change_and_splits_the_track(tmp_path):
    lines = [f"{f}\t{p}\t{x:.2f}\t0.0\n" for f in list(range(0, 60, 6)) + list(range(63, 123, 6))
             for p, x in ((1, f * 0.1), (2, f * 0.1 + 1.0))]
    path = tmp_path / "phase.txt"
    path.write_text("".join(lines))
    table = read_trajectory_file(path)
    assert table.attrs["frame_step"] == 6 and table.attrs["report"]["frame_phase_changes"] == 1
    config = DataConfig(obs_len=3, pred_len=2, cache_dir=None)
    windows = load_files([path], config)
    # 10 frames in each phase, one track each side: 6 windows per phase, none across the change
    assert len(windows) == 12 and windows.report["files"]["phase"]["tracks_split_at_gaps"] == 2
    assert sorted(windows.frame_ids.tolist()) == [*range(0, 36, 6), *range(63, 99, 6)]
    off = tmp_path / "off.txt"
    off.write_text("0\t1\t0\t0\n6\t1\t1\t0\n12\t1\t2\t0\n15\t1\t3\t0\n")
    with pytest.raises(DataFileError, match=r"off\.txt: row 4: frame id 15 is off the frame grid"):
        read_trajectory_file(off)


def test_resampling_needs_no_grid(tmp_path):
    """Jittered frame ids (no grid at all) resample by time; the original ETH file resamples to itself."""
    path = tmp_path / "jitter.txt"
    frames = [0, 6, 13, 19, 24, 31, 37]
    path.write_text("".join(f"{f}\t1\t{f / 15:.6f}\t0.0\n" for f in frames))
    with pytest.raises(DataFileError, match="off the frame grid"):
        read_trajectory_file(path)
    table = read_file(path, FilesConfig(dir=str(tmp_path), frame_dt=1 / 15, resample_dt=0.4))
    np.testing.assert_allclose(table["x"].to_numpy(), np.arange(table.shape[0]) * 0.4, atol=1e-5)
    eth = read_file(ORIGINAL / "all_data" / "biwi_eth.txt",
                    FilesConfig(dir=str(ORIGINAL), frame_dt=1 / 15, resample_dt=0.4))
    assert eth.attrs["report"]["resample"]["rows_in"] == 8908


def test_replay_reads_either_version_on_its_clock():
    from crowdenv.recordings import ReplayConfig, load_recording

    sgan, original = (load_recording("biwi_eth", eth_version=v) for v in ("sgan", "original"))
    assert sgan.positions.shape[1] == original.positions.shape[1] == 360
    # the same stretch of time on both clocks (0.4 s a frame step), the original with 5/3 as many frames
    assert original.duration == pytest.approx((12381 - 780) / 15, abs=0.5)
    assert sgan.duration == pytest.approx((12380 - 780) / 25, abs=0.5)
    with pytest.raises(ValueError, match=r"replay\.eth_version must be one of \['sgan', 'original'\]"):
        ReplayConfig(eth_version="old", recordings=["uni_examples"])
