"""predictor.data.eth_ucy: validation, tracks, the window rule, folds, cache."""
from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from crowdenv import trajectory_files as files
from predictor.data import eth_ucy as D
from predictor.data.eth_ucy import (
    FOLDS,
    RECORDINGS,
    SPLITS,
    DataConfig,
    DataFileError,
    WindowSet,
    load_files,
    load_split,
    read_trajectory_file,
    resolve_data_root,
    split_files,
)


def _write(path: Path, rows: list[tuple]) -> Path:
    path.write_text("".join("\t".join(str(v) for v in row) + "\n" for row in rows))
    return path


def _track(ped: int, frames: range, x0: float = 0.0) -> list[tuple]:
    return [(f, ped, x0 + f / 10.0, ped * 1.0) for f in frames]


def _tiny_rows() -> list[tuple]:
    """Frames 0..60 step 10. Ped 1: 0..60; ped 2: 10..40; ped 3: 30..50; ped 4: 0..10 (too short).
    With seq_len 3 the start frames (grid index) each track allows: ped 1 -> 0..4, ped 2 -> 1, 2,
    ped 3 -> 3, ped 4 -> none. Tracks per start: s0 {1}, s1 {1,2}, s2 {1,2}, s3 {1,3}, s4 {1}."""
    return (_track(1, range(0, 70, 10)) + _track(2, range(10, 50, 10)) + _track(3, range(30, 60, 10))
            + _track(4, range(0, 20, 10)))


SMALL = dict(obs_len=2, pred_len=1, cache_dir=None)


# ---------------------------------------------------------------------------------------------- config
def test_config_rejects_unknown_fold_naming_field_and_folds():
    with pytest.raises(ValueError, match=r"data\.fold.*'mars'.*eth.*hotel.*univ.*zara1.*zara2"):
        DataConfig(fold="mars")


@pytest.mark.parametrize("field,value", [("obs_len", 0), ("pred_len", -1), ("min_peds", 0), ("obs_len", 8.0),
                                         ("pred_len", True), ("dt", 0.0), ("dt", -0.4), ("dt", float("nan")),
                                         ("frame_step", 0)])
def test_config_rejects_bad_numbers(field, value):
    with pytest.raises(ValueError, match=f"data.{field}"):
        DataConfig(**{field: value})


def test_folds_match_data_md():
    assert set(FOLDS) == {"eth", "hotel", "univ", "zara1", "zara2"}
    assert FOLDS["univ"]["test"] == ["students001", "students003"]
    never_test = {"uni_examples", "crowds_zara03"}
    for spec in FOLDS.values():
        assert not never_test & set(spec["test"])
        assert set(spec["test"]) == set(spec["exclude"])


def test_all_scene_fold_trains_on_every_recording_and_tests_on_the_val_parts(tmp_path):
    for sub in ("all_data", "train", "val"):
        (tmp_path / sub).mkdir()
    for stem in RECORDINGS:
        for sub in ("train", "val"):
            (tmp_path / sub / f"{stem}_{sub}.txt").write_text("")
    train = split_files(tmp_path, "all", "train")
    test = split_files(tmp_path, "all", "test")
    assert [p.name for p in train] == [f"{stem}_train.txt" for stem in RECORDINGS]
    assert test == split_files(tmp_path, "all", "val") == [tmp_path / "val" / f"{s}_val.txt" for s in RECORDINGS]
    assert DataConfig(fold="all").fold == "all"


# ---------------------------------------------------------------------------------------------- root
def test_root_explicit_env_and_errors(tmp_path, monkeypatch):
    for sub in ("all_data", "train", "val"):
        (tmp_path / "ok" / sub).mkdir(parents=True)
    (tmp_path / "partial" / "train").mkdir(parents=True)
    assert resolve_data_root(str(tmp_path / "ok")) == (tmp_path / "ok").resolve()
    with pytest.raises(FileNotFoundError, match="data.root"):
        resolve_data_root(str(tmp_path / "nope"))
    with pytest.raises(FileNotFoundError, match=r"all_data.*val"):
        resolve_data_root(str(tmp_path / "partial"))
    monkeypatch.setenv("ETH_UCY_ROOT", str(tmp_path / "ok"))
    assert resolve_data_root(None) == (tmp_path / "ok").resolve()
    monkeypatch.setenv("ETH_UCY_ROOT", str(tmp_path / "nope"))
    with pytest.raises(FileNotFoundError, match="ETH_UCY_ROOT"):
        resolve_data_root(None)
    # nothing configured: the copy shipped inside the package, never a folder beside the checkout
    monkeypatch.delenv("ETH_UCY_ROOT")
    monkeypatch.chdir(tmp_path)
    for sub in ("all_data", "train", "val"):
        (tmp_path / "shared" / "data" / "eth_ucy" / sub).mkdir(parents=True)
    assert resolve_data_root(None) == D.SHIPPED_ROOT.resolve()
    assert D.SHIPPED_ROOT.is_relative_to(Path(D.__file__).resolve().parents[1])  # inside the predictor package


def test_shipped_copy_is_complete_and_md5_checked():
    sums = files._read_md5sums(D.SHIPPED_ROOT / files.MD5SUMS_NAME)
    # all_data, train and val of the 8 recordings; BIWI's ETH annotation and its three parts
    assert len(sums) == 3 * len(RECORDINGS) + 4
    for stem in RECORDINGS:
        assert {f"all_data/{stem}.txt", f"train/{stem}_train.txt", f"val/{stem}_val.txt"} <= set(sums)
    for split in ("train", "val", "test"):
        for fold in (*FOLDS, "all"):
            for version in ("sgan", "original"):
                assert all(p.is_file() for p in split_files(D.SHIPPED_ROOT, fold, split, version))
    # the test files are the ETH/UCY variant the literature scores, Social GAN's (independent of MD5SUMS)
    data_md = {"biwi_eth": "7a5fafac2b123df3453517dc617473bb", "biwi_hotel": "805aa9b770c2c0f0af1557f105eabedd",
               "crowds_zara01": "5b026fafe9061e4a5dc77fb27d7d58c3", "crowds_zara02": "34eee2af911c36933902da0de74615f2",
               "students001": "ec68548d4121e5679826d8b1d95adfc7", "students003": "40344c98f6b6dee5f06a836c42407f23"}
    for stem, digest in data_md.items():
        assert hashlib.md5((D.SHIPPED_ROOT / "all_data" / f"{stem}.txt").read_bytes()).hexdigest() == digest
    assert (D.SHIPPED_ROOT / "SOURCE.md").read_text().count("Pellegrini") == 1


def test_md5_check_names_the_changed_or_missing_file(tmp_path):
    copy = tmp_path / "eth_ucy"
    shutil.copytree(D.SHIPPED_ROOT, copy)
    assert D.verify_md5sums(copy) == copy.resolve()
    files._VERIFIED_ROOTS.discard(copy.resolve())
    victim = copy / "train" / "biwi_hotel_train.txt"
    data = bytearray(victim.read_bytes())
    data[100] = ord("9") if data[100] != ord("9") else ord("8")
    victim.write_bytes(bytes(data))
    with pytest.raises(DataFileError, match=r"biwi_hotel_train\.txt: md5 [0-9a-f]{32} differs"):
        D.verify_md5sums(copy)
    victim.unlink()
    with pytest.raises(DataFileError, match=r"biwi_hotel_train\.txt: missing"):
        D.verify_md5sums(copy)
    (copy / "MD5SUMS").write_text("not a sum line\n")
    with pytest.raises(DataFileError, match=r"MD5SUMS: row 1"):
        D.verify_md5sums(copy)


# ---------------------------------------------------------------------------------------------- reading
def test_read_valid_file_types_and_order(tmp_path):
    path = _write(tmp_path / "a.txt", [(0, 1, 1.5, 2.5), (0, 2, 3.0, 4.0), (10.0, 1.0, 1.6, 2.6)])
    df = read_trajectory_file(path)
    assert list(df.columns[:4]) == ["frame", "ped", "x", "y"]
    assert df["frame"].dtype == np.int64 and df["ped"].dtype == np.int64
    np.testing.assert_allclose(df[["x", "y"]].to_numpy(), [[1.5, 2.5], [3.0, 4.0], [1.6, 2.6]])
    assert df.attrs["frame_step"] == 10 and df.attrs["report"]["rows_out_of_order"] == 0


def test_space_separated_and_blank_lines_are_accepted(tmp_path):
    path = tmp_path / "s.txt"
    path.write_text("0 1 1.0 2.0\n\n10   1 1.1 2.1\n\n")
    df = read_trajectory_file(path)
    assert len(df) == 2 and df.attrs["report"]["blank_lines"] == 2
    assert df["row"].tolist() == [1, 3]


@pytest.mark.parametrize("body,row,problem", [
    ("0\t1\t1.0\t2.0\n10\t1\t1.1\n", 2, "expected 4 columns.*found 3"),
    ("0\t1\t1.0\t2.0\t7\n", 1, "expected 4 columns.*found 5"),
    ("0\t1\t1.0\t2.0\n10\t1\tabc\t2.1\n", 2, "non-numeric value 'abc' in column 'x'"),
    ("frame\tped\tx\ty\n0\t1\t1.0\t2.0\n", 1, "non-numeric value 'frame' in column 'frame'"),
    ("0\t1\t1.0\t2.0\n10\t1\t1.1\tnan\n", 2, "non-finite value 'nan' in column 'y'"),
    ("0\t1\t1.0\t2.0\n10\t1\t-inf\t2.0\n", 2, "non-finite value '-inf' in column 'x'"),
    ("0\t1\t1.0\t2.0\n10\t1\t1.1\t2.1\n0\t1\t5.0\t5.0\n", 3, r"duplicate \(frame, ped\) = \(0, 1\).*row 1$"),
    ("10\t2\t1\t1\n0\t1\t1\t1\n10\t3\t0\t0\n10\t3\t1\t1\n0\t1\t2\t2\n", 4,
     r"duplicate \(frame, ped\) = \(10, 3\), first seen at row 3$"),
    ("0\t1\t1.0\t2.0\n10\t1.5\t1.1\t2.1\n", 2, "ped id '1.5' is not an integer"),
    ("0\t1\t1.0\t2.0\n10\t1\t1.1\t2.1\n20\t1\t1.2\t2.2\n25\t2\t0.0\t0.0\n", 4,
     "frame id 25 is off the frame grid"),
])
def test_malformed_files_name_file_row_and_problem(tmp_path, body, row, problem):
    path = tmp_path / "bad_file.txt"
    path.write_text(body)
    with pytest.raises(DataFileError, match=rf"bad_file\.txt: row {row}: {problem}") as info:
        read_trajectory_file(path)
    assert isinstance(info.value, ValueError) and str(path) in str(info.value)


@pytest.mark.parametrize("body", ["", "\n\n  \n"])
def test_empty_file(tmp_path, body):
    path = tmp_path / "empty.txt"
    path.write_text(body)
    with pytest.raises(DataFileError, match=r"empty\.txt: empty file"):
        read_trajectory_file(path)


def test_configured_frame_step_must_match_inferred(tmp_path):
    path = _write(tmp_path / "f.txt", _track(1, range(0, 100, 10)))
    assert read_trajectory_file(path, frame_step=10).attrs["frame_step"] == 10
    with pytest.raises(DataFileError, match=r"f\.txt: inferred frame step 10 .*data\.frame_step=5"):
        read_trajectory_file(path, frame_step=5)


def test_step_inferred_despite_missing_global_frames(tmp_path):
    rows = _track(1, range(0, 50, 10)) + _track(2, range(200, 230, 10))  # frames 50..190 absent globally
    df = read_trajectory_file(_write(tmp_path / "g.txt", rows))
    assert df.attrs["frame_step"] == 10 and df.attrs["frame_origin"] == 0


# ---------------------------------------------------------------------------------------------- windows
def test_window_rule_on_hand_built_file(tmp_path):
    path = _write(tmp_path / "tiny.txt", _tiny_rows())
    ws = load_files([path], DataConfig(**SMALL))
    assert len(ws) == 3 and ws.n_trajectories == 6
    np.testing.assert_array_equal(ws.frame_ids, [10, 20, 30])
    np.testing.assert_array_equal(ws.window_start, [0, 2, 4, 6])
    np.testing.assert_array_equal(ws.window_index, [0, 0, 1, 1, 2, 2])
    np.testing.assert_array_equal(ws.ped_ids, [1, 2, 1, 2, 1, 3])
    assert ws.positions.dtype == np.float32 and ws.positions.shape == (6, 3, 2)
    # window at frame 30: ped 3 (x = f/10, y = 3) over frames 30, 40, 50
    np.testing.assert_allclose(ws.positions[5], [[3, 3], [4, 3], [5, 3]])
    np.testing.assert_allclose(ws.observed()[5], [[3, 3], [4, 3]])
    np.testing.assert_allclose(ws.future()[5], [[5, 3]])
    assert list(ws.file_stem) == ["tiny"] * 3
    report = ws.report["files"]["tiny"]
    assert report["rows"] == 16 and report["pedestrians"] == 4 and report["tracks"] == 4
    assert report["tracks_too_short"] == 1 and report["rows_in_short_tracks"] == 2
    assert report["windows_dropped_min_peds"] == 2  # starts 0 and 40 have only ped 1
    assert report["windows"] == 3 and report["trajectories"] == 6 and report["tracks_split_at_gaps"] == 0


@pytest.mark.parametrize("min_peds,windows,trajectories", [(1, 5, 8), (2, 3, 6), (3, 0, 0)])
def test_min_peds_rule(tmp_path, min_peds, windows, trajectories):
    path = _write(tmp_path / "tiny.txt", _tiny_rows())
    ws = load_files([path], DataConfig(**SMALL, min_peds=min_peds))
    assert (len(ws), ws.n_trajectories) == (windows, trajectories)
    counts = np.diff(ws.window_start)
    assert (counts >= min_peds).all()


def test_default_window_length_is_twenty_frames(tmp_path):
    rows = _track(1, range(0, 250, 10)) + _track(2, range(0, 200, 10)) + _track(3, range(50, 300, 10))
    ws = load_files([_write(tmp_path / "long.txt", rows)], DataConfig(cache_dir=None))
    # ped 1 grid 0..24 (starts 0..5), ped 2 grid 0..19 (start 0), ped 3 grid 5..29 (starts 5..10)
    assert ws.positions.shape[1:] == (20, 2) and ws.observed().shape[1] == 8 and ws.future().shape[1] == 12
    np.testing.assert_array_equal(ws.frame_ids, [0, 50])
    np.testing.assert_array_equal(ws.ped_ids, [1, 2, 1, 3])


def test_gap_splits_track_and_is_counted(tmp_path):
    rows = [r for r in _track(1, range(0, 70, 10)) if r[0] != 30] + _track(2, range(0, 70, 10))
    ws = load_files([_write(tmp_path / "gap.txt", rows)], DataConfig(**SMALL))
    report = ws.report["files"]["gap"]
    assert report["tracks_split_at_gaps"] == 1 and report["tracks"] == 3
    # ped 1 -> tracks 0..20 (start 0) and 40..60 (start 4); ped 2 starts 0..4; windows 0 and 4 keep 2 peds
    np.testing.assert_array_equal(ws.frame_ids, [0, 40])
    assert ws.n_trajectories == 4 and report["windows_dropped_min_peds"] == 3
    assert report["tracks_too_short"] == 0


def test_missing_global_frames_never_glue_a_window(tmp_path):
    # both peds have rows at 0,10,20 then 60,70,80: Social GAN's consecutive-unique-frame rule would
    # make windows across the hole; on the frame grid they are two tracks each (the hole is a gap)
    frames = [0, 10, 20, 60, 70, 80]
    rows = [(f, p, f / 10, p) for f in frames for p in (1, 2)]
    ws = load_files([_write(tmp_path / "hole.txt", rows)], DataConfig(**SMALL))
    np.testing.assert_array_equal(ws.frame_ids, [0, 60])
    assert ws.report["files"]["hole"]["tracks_split_at_gaps"] == 2


def test_unsorted_rows_are_sorted_and_counted(tmp_path):
    rows = sorted(_tiny_rows(), key=lambda r: (r[0], r[1]))  # _tiny_rows itself is ordered by ped
    shuffled = [rows[i] for i in np.random.default_rng(0).permutation(len(rows))]
    a = load_files([_write(tmp_path / "sorted.txt", rows)], DataConfig(**SMALL))
    b = load_files([_write(tmp_path / "shuffled.txt", shuffled)], DataConfig(**SMALL))
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.ped_ids, b.ped_ids)
    assert b.report["files"]["shuffled"]["rows_out_of_order"] > 0
    assert a.report["files"]["sorted"]["rows_out_of_order"] == 0


def test_several_files_and_window_set_helpers(tmp_path):
    p1 = _write(tmp_path / "one.txt", _tiny_rows())
    p2 = _write(tmp_path / "two.txt", _tiny_rows()[:11])  # peds 1 and 2 only: windows at 10, 20
    ws = load_files([p1, p2], DataConfig(**SMALL))
    w1 = ws.report["files"]["one"]["windows"]
    assert len(ws) == w1 + ws.report["files"]["two"]["windows"]
    assert list(ws.file_stem[:w1]) == ["one"] * w1 and set(ws.file_stem[w1:]) == {"two"}
    assert ws.report["totals"]["trajectories"] == ws.n_trajectories
    assert (ws.traj_file_stem == ws.file_stem[ws.window_index]).all()

    sub = ws.subset([len(ws) - 1, 0])
    assert len(sub) == 2 and list(sub.file_stem) == [ws.file_stem[-1], ws.file_stem[0]]
    np.testing.assert_array_equal(sub.positions[: sub.window_start[1]], ws.positions[ws.window_start[-2]:])
    with pytest.raises(IndexError):
        ws.subset([len(ws)])

    seen = []
    for idx in ws.batches(2):
        windows = np.unique(ws.window_index[idx])
        assert len(windows) <= 2
        for w in windows:  # whole windows only
            members = set(range(ws.window_start[w], ws.window_start[w + 1]))
            assert set(idx[ws.window_index[idx] == w]) == members
        seen.append(idx)
    np.testing.assert_array_equal(np.sort(np.concatenate(seen)), np.arange(ws.n_trajectories))
    shuffled_a = [i.tolist() for i in ws.batches(1, shuffle=True, rng=3)]
    shuffled_b = [i.tolist() for i in ws.batches(1, shuffle=True, rng=np.random.default_rng(3))]
    assert shuffled_a == shuffled_b and sorted(sum(shuffled_a, [])) == list(range(ws.n_trajectories))
    with pytest.raises(ValueError, match="batch_windows"):
        next(ws.batches(0))


def test_load_files_missing_path_and_repeated_stems(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.txt"):
        load_files([tmp_path / "nope.txt"], DataConfig(**SMALL))
    (tmp_path / "b").mkdir()
    paths = [_write(tmp_path / "a.txt", _tiny_rows()), _write(tmp_path / "b" / "a.txt", _tiny_rows())]
    with pytest.raises(ValueError, match=r"stems must be unique.*'a'"):
        load_files(paths, DataConfig(**SMALL))
    with pytest.raises(ValueError, match="split="):
        load_split(DataConfig(root=str(tmp_path)), "dev")


def test_window_set_rejects_inconsistent_arrays():
    with pytest.raises(ValueError):
        WindowSet(positions=np.zeros((2, 20, 2), np.float32), window_index=np.zeros(2, int),
                  window_start=np.array([0, 1]), file_stem=np.array(["a"]), frame_ids=np.zeros(1, int),
                  ped_ids=np.zeros(2, int))


# ---------------------------------------------------------------------------------------------- cache
def test_cache_round_trip_and_corrupt_entries_rebuilt(tmp_path, caplog):
    path = _write(tmp_path / "tiny.txt", _tiny_rows())
    cache = tmp_path / "cache"
    fresh = load_files([path], DataConfig(**{**SMALL, "cache_dir": None}))
    first = load_files([path], DataConfig(**{**SMALL, "cache_dir": str(cache)}))
    second = load_files([path], DataConfig(**{**SMALL, "cache_dir": str(cache)}))
    assert first.report["files"]["tiny"]["cache"] == "miss"
    assert second.report["files"]["tiny"]["cache"] == "hit"
    for ws in (first, second):
        for name in ("positions", "window_index", "window_start", "file_stem", "frame_ids", "ped_ids"):
            np.testing.assert_array_equal(getattr(ws, name), getattr(fresh, name))
    # other window config -> other entry
    load_files([path], DataConfig(**{**SMALL, "cache_dir": str(cache), "min_peds": 1}))
    entries = sorted(cache.glob("*.npz"))
    assert len(entries) == 2
    for garbage in (b"not a zip", entries[0].read_bytes()[:50]):
        for entry in entries:
            entry.write_bytes(garbage)
        again = load_files([path], DataConfig(**{**SMALL, "cache_dir": str(cache)}))
        assert again.report["files"]["tiny"]["cache"] == "rebuilt"
        np.testing.assert_array_equal(again.positions, fresh.positions)
    assert "rebuilding" in caplog.text
    # changed contents -> miss, not the stale entry
    _write(path, _tiny_rows()[:-1])
    changed = load_files([path], DataConfig(**{**SMALL, "cache_dir": str(cache)}))
    assert changed.report["files"]["tiny"]["cache"] == "miss"


# ---------------------------------------------------------------------------------------------- real data
def _real_root() -> Path:
    return resolve_data_root(None)  # the shipped copy: always there, never skipped


def _recording(stem: str) -> str:
    for suffix in ("_train", "_val"):
        if stem.endswith(suffix):
            return stem[: -len(suffix)]
    return stem


@pytest.fixture(scope="module")
def real_cache(tmp_path_factory):
    return str(tmp_path_factory.mktemp("window_cache"))


@pytest.mark.parametrize("fold", sorted(FOLDS))
def test_real_fold_splits_load_and_do_not_leak(fold, real_cache):
    root = _real_root()
    cfg = DataConfig(root=str(root), fold=fold, cache_dir=real_cache)
    recordings = {}
    for split in SPLITS:
        ws = load_split(cfg, split)
        assert len(ws) > 0 and ws.n_trajectories >= 2 * len(ws)
        assert np.isfinite(ws.positions).all() and ws.positions.dtype == np.float32
        assert ws.report["fold"] == fold and ws.report["split"] == split
        assert ws.report["totals"]["windows"] == len(ws)
        recordings[split] = {_recording(s) for s in ws.report["files"]}
    test = set(FOLDS[fold]["test"])
    assert recordings["test"] == test
    assert not test & recordings["train"] and not test & recordings["val"]
    assert len(recordings["train"]) == len(D.RECORDINGS) - len(test)


def test_real_cache_equals_fresh(tmp_path):
    root = _real_root()
    fresh = load_split(DataConfig(root=str(root), fold="univ", cache_dir=None), "test")
    cfg = DataConfig(root=str(root), fold="univ", cache_dir=str(tmp_path))
    cold = load_split(cfg, "test")
    warm = load_split(cfg, "test")
    assert warm.report["cache_hits"] == 2 and cold.report["cache_hits"] == 0
    np.testing.assert_array_equal(warm.positions, fresh.positions)
    np.testing.assert_array_equal(warm.window_start, fresh.window_start)
    np.testing.assert_array_equal(warm.ped_ids, fresh.ped_ids)
    np.testing.assert_array_equal(warm.file_stem, fresh.file_stem)
    assert os.listdir(tmp_path)
