"""TrajNet-style test files ('?' for the positions to predict): filled by the shipped model, not refused."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipelines.config import ConfigError
from predictor.data.eth_ucy import DataFileError, read_trajectory_file, resolve_data_root
from predictor.use.api import Predictor
from predictor.use.trajnet import NUMBER_FORMAT, fill_unknown

REPO = Path(__file__).resolve().parent.parent
ENV = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}
OBS, PRED = 8, 12
EXTRA = 2  # ped TARGETS[0] gets 14 '?' rows: the rollout must go past data.pred_len


@pytest.fixture(scope="module")
def predictor() -> Predictor:
    return Predictor.load(None)  # predictor/assets/all_scenes.pt and its shipped scorer


@pytest.fixture(scope="module")
def window() -> dict:
    """The first 20-frame window of biwi_hotel with at least 4 pedestrians present in all 20 frames."""
    df = read_trajectory_file(resolve_data_root(None) / "all_data" / "biwi_hotel.txt")
    step = int(df.attrs["frame_step"])
    frames = np.unique(df["frame"].to_numpy())
    for first in frames:
        inside = df[(df["frame"] >= first) & (df["frame"] < first + 20 * step)]
        per_ped = inside.groupby("ped")["frame"].nunique()
        if (per_ped == 20).sum() >= 4:
            break
    targets = sorted(per_ped.index[per_ped == 20].tolist())
    observed = inside[inside["frame"] < first + OBS * step][["frame", "ped", "x", "y"]].reset_index(drop=True)
    return {"first": int(first), "step": step, "targets": targets, "observed": observed}


def trajnet_rows(window: dict) -> list[tuple[int, int, str, str]]:
    """Every pedestrian's known rows of the 8 observed frames; the targets' next 12 frames as '?'
    (14 for the first target), ordered by pedestrian then frame as TrajNet files are (not by frame)."""
    first, step = window["first"], window["step"]
    rows = [(int(r.frame), int(r.ped), repr(float(r.x)), repr(float(r.y)))
            for r in window["observed"].itertuples()]
    for i, ped in enumerate(window["targets"]):
        n = PRED + (EXTRA if i == 0 else 0)
        rows += [(first + (OBS + k) * step, ped, "?", "?") for k in range(n)]
    return sorted(rows, key=lambda r: (r[1], r[0]))


def write_lines(path: Path, rows, sep: str = " ", header: str | None = None, newline: str = "\n",
                blank_after: int | None = None) -> Path:
    lines = [sep.join(map(str, r)) for r in rows]
    if blank_after is not None:
        lines.insert(blank_after, "")
    if header is not None:
        lines.insert(0, header)
    path.write_bytes((newline.join(lines) + newline).encode())
    return path


def test_filled_positions_equal_predict_and_known_rows_are_echoed(tmp_path, window, predictor):
    rows = trajnet_rows(window)
    source = write_lines(tmp_path / "hotel_test.txt", rows)
    result = fill_unknown(predictor, source)
    filled = result.filled()
    n_unknown = len(window["targets"]) * PRED + EXTRA
    assert result.report["unknown_rows"] == result.report["filled_by_model"] == len(filled) == n_unknown
    assert result.report["filled_by_cv"] == 0 and result.report["model_calls"] == 1
    assert result.report["pedestrians_by_model"] == len(window["targets"])

    # the model's predict on the 8 observed frames: same pedestrians, same steps, same positions
    expected = predictor.predict_result(window["observed"], pred_len=PRED + EXTRA).predictions
    pd.testing.assert_frame_equal(expected[expected["step"] <= PRED].reset_index(drop=True),
                                  predictor.predict(window["observed"]))  # pred_len only extends the rollout
    got = filled.merge(expected, on=["ped", "step"], how="left", suffixes=("", "_predict"))
    assert got["x_predict"].notna().all() and sorted(got["ped"].unique()) == window["targets"]
    assert (got["frame"] == window["first"] + (OBS - 1 + got["step"]) * window["step"]).all()
    np.testing.assert_allclose(got[["x", "y"]], got[["x_predict", "y_predict"]], atol=1e-6, rtol=0)

    out = result.write(tmp_path / "out" / "hotel_filled.txt")
    src_lines, out_lines = source.read_text().splitlines(), out.read_text().splitlines()
    assert len(out_lines) == len(src_lines)  # the input's rows, in the input's order
    unknown = np.array([line.endswith("? ?") for line in src_lines])
    assert np.array(src_lines)[~unknown].tolist() == np.array(out_lines)[~unknown].tolist()
    for a, b in zip(np.array(src_lines)[unknown], np.array(out_lines)[unknown]):
        assert b.split(" ")[:2] == a.split(" ")[:2] and len(b.split(" ")) == 4
    written = pd.read_csv(out, sep=" ", header=None, names=["frame", "ped", "x", "y"])[unknown]
    by_row = filled.set_index("row").sort_index()
    np.testing.assert_allclose(written[["x", "y"]].to_numpy(), by_row[["x", "y"]].to_numpy(), atol=5e-7,
                               rtol=0)
    assert out_lines[int(by_row.index[0]) - 1].split(" ")[2] == NUMBER_FORMAT % by_row["x"].iloc[0]


def test_comma_file_with_header_blank_line_and_crlf_is_kept(tmp_path, window, predictor):
    rows = trajnet_rows(window)
    space = fill_unknown(predictor, write_lines(tmp_path / "a.txt", rows))
    source = write_lines(tmp_path / "b.csv", rows, sep=",", header="frame,ped,x,y", newline="\r\n",
                         blank_after=5)
    result = fill_unknown(predictor, source)  # data.delimiter=auto: comma, header skipped
    np.testing.assert_array_equal(result.filled()[["ped", "step", "x", "y"]].to_numpy(),
                                  space.filled()[["ped", "step", "x", "y"]].to_numpy())
    out = result.write(tmp_path / "b_filled.csv").read_bytes().split(b"\r\n")
    src = source.read_bytes().split(b"\r\n")
    assert len(out) == len(src) and out[0] == b"frame,ped,x,y" and out[6] == b"" == src[6]
    for a, b in zip(src, out):
        if b"?" in a:
            assert b.count(b",") == 3 and b.split(b",")[:2] == a.split(b",")[:2] and b"?" not in b
        else:
            assert a == b


def test_short_track_is_an_error_or_constant_velocity(tmp_path, window, predictor):
    first, step = window["first"], window["step"]
    rows = trajnet_rows(window)
    t = lambda k: first + k * step  # noqa: E731
    short = [(t(5), 900, "1.0", "2.0"), (t(6), 900, "1.5", "2.25"), (t(7), 900, "2.25", "2.5")]
    short += [(t(8 + k), 900, "?", "?") for k in range(4)]
    single = [(t(7), 901, "3.0", "-1.0"), (t(8), 901, "?", "?"), (t(10), 901, "?", "?")]  # a frame skipped
    source = write_lines(tmp_path / "short.txt", rows + short + single)
    line_of = {(int(a), int(b)): n + 1 for n, (a, b, *_) in enumerate(rows + short + single)}
    message = rf"short.txt: row {line_of[(t(8), 900)]}: pedestrian 900 has 3 known.*fill_short=cv"
    with pytest.raises(DataFileError, match=message):
        fill_unknown(predictor, source)

    result = fill_unknown(predictor, source, fill_short="cv")
    filled = result.filled().set_index(["ped", "frame"])
    velocity = np.array([2.25 - 1.5, 2.5 - 2.25])  # the last known displacement per frame step
    for k in range(1, 5):
        np.testing.assert_allclose(filled.loc[(900, t(7 + k)), ["x", "y"]].to_numpy(dtype=float),
                                   np.array([2.25, 2.5]) + k * velocity, atol=1e-12)
    for frame in (t(8), t(10)):  # one known row: it stays there
        np.testing.assert_array_equal(filled.loc[(901, frame), ["x", "y"]].to_numpy(dtype=float), [3.0, -1.0])
    assert (filled.loc[(901, t(10)), "step"]) == 3
    report = result.report
    assert report["filled_by_cv"] == 6 and report["pedestrians_by_cv"] == 2
    assert report["filled_by_model"] == len(window["targets"]) * PRED + EXTRA
    assert report["filled_by_cv"] + report["filled_by_model"] == report["unknown_rows"]
    assert [c["ped"] for c in report["cv"]] == [900, 901]
    # the model's rows do not change when short tracks are added beside them (they are not neighbours)
    plain = fill_unknown(predictor, write_lines(tmp_path / "plain.txt", rows)).filled()
    model = result.filled()[lambda d: d["filled_by"] == "model"].reset_index(drop=True)
    np.testing.assert_array_equal(model[["x", "y"]].to_numpy(), plain[["x", "y"]].to_numpy())

    lonely = write_lines(tmp_path / "lonely.txt", rows + [(t(8), 902, "?", "?")])
    with pytest.raises(DataFileError, match=r"row \d+: pedestrian 902 has no known position"):
        fill_unknown(predictor, lonely, fill_short="cv")


def test_unknown_before_a_known_row_and_half_unknown_rows_are_errors(tmp_path, window, predictor):
    rows = trajnet_rows(window)
    ped = window["targets"][1]
    early = [(f, p, "?", "?") if (p == ped and f == window["first"] + 3 * window["step"]) else (f, p, x, y)
             for f, p, x, y in rows]
    row = next(n + 1 for n, r in enumerate(early) if r[1] == ped and r[2] == "?")
    message = rf"early.txt: row {row}: pedestrian {ped} is '\?' at frame .* known later"
    with pytest.raises(DataFileError, match=message):
        fill_unknown(predictor, write_lines(tmp_path / "early.txt", early), fill_short="cv")

    half = list(rows)
    n = next(i for i, r in enumerate(half) if r[2] == "?")
    half[n] = (half[n][0], half[n][1], "?", "1.5")
    with pytest.raises(DataFileError, match=rf"half.txt: row {n + 1}: x is '\?' but y is '1.5'"):
        fill_unknown(predictor, write_lines(tmp_path / "half.txt", half))
    with pytest.raises(DataFileError, match=rf"row {n + 1}: x is '\?' but y is '1.5'"):
        read_trajectory_file(tmp_path / "half.txt", unknown="?")


def test_reader_checks_unknown_rows_like_any_row_and_refuses_them_without_the_keyword(tmp_path):
    path = write_lines(tmp_path / "t.txt", [(0, 1, "0.0", "0.0"), (10, 1, "0.4", "0.0"), (20, 1, "?", "?"),
                                            (30, 1, "?", "?")])
    table = read_trajectory_file(path, unknown="?")
    assert table["known"].tolist() == [True, True, False, False] and table.attrs["frame_step"] == 10
    assert table["x"].isna().tolist() == [False, False, True, True]
    assert table.attrs["report"]["unknown_rows"] == 2
    for delimiter in (None, "auto"):  # today's message, unchanged
        with pytest.raises(DataFileError, match=r"t.txt: row 3: non-numeric value '\?' in column 'x'$"):
            read_trajectory_file(path, delimiter=delimiter)
    assert "known" not in read_trajectory_file(write_lines(tmp_path / "k.txt", [(0, 1, 0.0, 0.0)])).columns

    duplicate = write_lines(tmp_path / "dup.txt", [(0, 1, "0.0", "0.0"), (10, 1, "0.4", "0.0"),
                                                   (10, 1, "?", "?")])
    with pytest.raises(DataFileError, match=r"row 3: duplicate \(frame, ped\) = \(10, 1\)"):
        read_trajectory_file(duplicate, unknown="?")
    off_grid = write_lines(tmp_path / "grid.txt", [(0, 1, "0.0", "0.0"), (10, 1, "0.4", "0.0"),
                                                   (20, 1, "?", "?"), (25, 1, "?", "?")])
    with pytest.raises(DataFileError, match=r"row 4: frame id 25 is off the frame grid"):
        read_trajectory_file(off_grid, unknown="?")
    ped = write_lines(tmp_path / "ped.txt", [(0, 1, "0.0", "0.0"), (10, "1.5", "?", "?")])
    with pytest.raises(DataFileError, match=r"row 2: ped id '1.5' is not an integer"):
        read_trajectory_file(ped, unknown="?")


def test_a_file_without_unknown_rows_is_echoed(tmp_path, predictor, caplog):
    source = write_lines(tmp_path / "known.txt", [(0, 1, "0.0", "0.0"), (10, 1, "0.40", "0.0")], newline="\r\n")
    result = fill_unknown(predictor, source)
    assert result.report["unknown_rows"] == 0 and "nothing to fill" in caplog.text
    assert result.write(tmp_path / "out.txt").read_bytes() == source.read_bytes()


def test_fill_options_are_checked_before_any_work(tmp_path, compose):
    from pipelines.predict import fill_paths, run

    source = write_lines(tmp_path / "scene.txt", [(0, 1, "0.0", "0.0"), (10, 1, "?", "?")])
    assert fill_paths(compose("predict", [f"input={source}", "fill=true"]))[1] == tmp_path / "scene_filled.txt"
    cases = [(["fill_short=linear"], "fill_short"), (["data.homography=H.txt"], "data.homography"),
             (["data.frame_step=2"], "data.frame_step"), (["data.resample_dt=0.4", "data.frame_dt=0.1"],
                                                          "data.resample_dt"),
             (["sliding=true"], "sliding"), (["plot=true"], "plot"), (["n_samples=3"], "n_samples"),
             ([f"output={source}"], "overwrite the input")]
    for overrides, named in cases:
        with pytest.raises(ConfigError, match=named):
            run(compose("predict", [f"input={source}", "fill=true", *overrides]))


def predict_cli(tmp_path: Path, *overrides: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pipelines.predict", *overrides, "num_threads=1",
                           f"hydra.run.dir={tmp_path / 'hydra'}"], cwd=REPO, env=ENV, capture_output=True,
                          text=True, timeout=180)


def test_predict_cli_fills_a_trajnet_file(tmp_path, window, predictor):
    source = write_lines(tmp_path / "hotel.txt", trajnet_rows(window))
    out = tmp_path / "hotel_out.txt"
    proc = predict_cli(tmp_path, f"input={source}", f"output={out}", "fill=true")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert out.read_bytes() == fill_unknown(predictor, source).write(tmp_path / "api.txt").read_bytes()
    assert "'?' rows filled" in (tmp_path / "hydra" / "predict.log").read_text()


def test_predict_cli_short_track_is_one_line_error(tmp_path, window):
    t = window["first"] + 7 * window["step"]
    rows = trajnet_rows(window) + [(t, 900, "1.0", "2.0"), (t + window["step"], 900, "?", "?")]
    source = write_lines(tmp_path / "short.txt", rows)
    proc = predict_cli(tmp_path, f"input={source}", "fill=true")
    assert proc.returncode == 2, proc.stderr[-3000:]
    assert proc.stderr.startswith("error:") and "Traceback" not in proc.stderr
    assert f"short.txt: row {len(rows)}: pedestrian 900" in proc.stderr and "fill_short=cv" in proc.stderr
    assert not (tmp_path / "short_filled.txt").exists()
