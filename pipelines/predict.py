"""Predict the next 12 positions of the pedestrians of one file with a trained stage 2 model.

``python -m pipelines.predict checkpoint=PATH input=FILE output=FILE.csv [sliding=true] [plot=true]
[scorer.path=...] [data.delimiter=...] [data.frame_step=...] [data.homography=...]``

Writes ``output`` (columns ``frame, ped, step, x, y, sigma_x, sigma_y, rho``), ``<output stem>_attention.csv``
(``frame, ped, neighbor, weight``), with ``n_samples=K`` ``<output stem>_samples.csv`` (``frame, ped, sample,
probability, step, x, y``: K futures per pedestrian) and with ``plot=true`` ``<output stem>.png``. All the work is
:class:`predictor.use.api.Predictor`'s (the Python API); this file only maps the config onto it.

``fill=true [fill_short=cv]``: ``input`` is a TrajNet-style test file (``?`` for the positions to predict);
``output`` (default ``<input stem>_filled<input suffix>``) is the same file with every ``?`` row filled
(:func:`predictor.use.trajnet.fill_unknown`).
"""

from __future__ import annotations

import logging
from pathlib import Path

import hydra
from omegaconf import DictConfig

from pipelines.cli import hydra_task, run_command
from pipelines.config import ConfigError, build, set_threads
from pipelines.schema import register
from pipelines.settings import separation_settings
from predictor.data.ndjson import NDJSON_SUFFIX
from predictor.data.own_files import FilesConfig

log = logging.getLogger("predict")


def _input_and_output(cfg: DictConfig, what: str, default_name: str) -> tuple[Path, Path]:
    """(input file, output file): ``input`` must exist, ``output`` defaults to ``default_name`` (a format string
    of the input's stem and suffix) beside it and must not be the input."""
    if cfg.input in (None, ""):
        raise ConfigError(f"input is required: input=/path/to/{what}")
    source = Path(cfg.input).expanduser()
    if not source.is_file():
        raise ConfigError(f"input={cfg.input!r}: no such file")
    output = (Path(cfg.output).expanduser() if cfg.output
              else source.with_name(default_name.format(stem=source.stem, suffix=source.suffix)))
    if output.resolve() == source.resolve():
        raise ConfigError(f"output={cfg.output!r} would overwrite the input")
    return source, output


def output_paths(cfg: DictConfig) -> tuple[Path, Path]:
    """(input file, predictions file); it defaults to ``<input stem>_predictions.csv`` beside the input
    (``.ndjson`` for an ndjson input: TrajNet++'s format, either may be asked for)."""
    ndjson = Path(str(cfg.get("input") or "")).suffix.lower() == NDJSON_SUFFIX
    source, output = _input_and_output(cfg, "trajectories.txt",
                                       "{stem}_predictions" + (NDJSON_SUFFIX if ndjson else ".csv"))
    if output.suffix.lower() not in (".csv", NDJSON_SUFFIX):
        raise ConfigError(f"output={cfg.output!r} must be a .csv or .ndjson file")
    return source, output


FILL_REFUSED_DATA_KEYS = ("homography", "frame_step", "resample_dt")  # fill works on the file's own grid


def fill_options(cfg: DictConfig) -> tuple[bool, str]:
    """(fill, fill_short), checked: a bad value names its key."""
    fill, fill_short = cfg.get("fill", False), cfg.get("fill_short", "error")
    if not isinstance(fill, bool):
        raise ConfigError(f"fill={fill!r} must be true or false")
    from predictor.use.trajnet import FILL_SHORT

    if fill_short not in FILL_SHORT:
        raise ConfigError(f"fill_short={fill_short!r} must be one of {list(FILL_SHORT)} (error: a '?' row "
                          f"with too few known frames stops the run; cv: it is filled by constant velocity)")
    return fill, fill_short


def fill_paths(cfg: DictConfig) -> tuple[Path, Path]:
    """(input file, filled output); the output defaults to ``<input stem>_filled<input suffix>`` beside it.
    Options that would change the file's coordinates, frame grid or the kind of output are refused."""
    if cfg.input in (None, ""):
        raise ConfigError("input is required: input=/path/to/trajnet_test_file.txt")
    for key in FILL_REFUSED_DATA_KEYS:
        value = cfg.data.get(key)
        if value is not None:
            raise ConfigError(f"data.{key}={value!r} cannot be used with fill=true: the '?' rows are filled "
                              f"in the file's own coordinates and frame grid; leave data.{key} unset")
    for key in ("sliding", "plot", "n_samples"):
        if cfg.get(key):
            raise ConfigError(f"{key}={cfg.get(key)} cannot be used with fill=true (fill predicts each pedestrian's "
                              f"'?' rows from its last known frame and writes only the filled file)")
    return _input_and_output(cfg, "trajnet_test_file.txt", "{stem}_filled{suffix}")


def load_predictor(cfg: DictConfig, data: FilesConfig):
    from predictor.use.api import Predictor

    try:
        return Predictor.load(cfg.checkpoint, scorer_path=cfg.scorer.path, data=data, device=cfg.device,
                              check_fingerprint=bool(cfg.scorer.check_fingerprint),
                              separation=separation_settings(cfg, "separation"))
    except FileNotFoundError as error:
        raise ConfigError(str(error)) from error


def run_fill(cfg: DictConfig, data: FilesConfig, fill_short: str):
    """Fill the '?' rows of a TrajNet-style file; returns the :class:`predictor.use.trajnet.FillResult`."""
    from predictor.use.trajnet import fill_unknown

    source, output = fill_paths(cfg)
    set_threads(cfg.num_threads)
    result = fill_unknown(load_predictor(cfg, data), source, fill_short=fill_short)
    result.write(output)
    report = result.report
    log.info("wrote %s: %d rows, %d '?' rows filled (%d by the model, %d by constant velocity)", output,
             report["rows"], report["unknown_rows"], report["filled_by_model"], report["filled_by_cv"])
    return result


def run(cfg: DictConfig):
    """Predict, write the CSVs (and the plot); returns the :class:`PredictionResult`.
    With ``fill=true``: fill the file's '?' rows instead (:func:`run_fill`)."""
    data = build(FilesConfig, cfg.data, "data", ignore=("name",))
    fill, fill_short = fill_options(cfg)
    if fill:
        return run_fill(cfg, data, fill_short)
    source, output = output_paths(cfg)
    set_threads(cfg.num_threads)
    predictor = load_predictor(cfg, data)
    n_samples = cfg.get("n_samples", 0)
    if isinstance(n_samples, bool) or not isinstance(n_samples, int) or n_samples < 0:
        raise ConfigError(f"n_samples={n_samples!r} must be an integer >= 0")
    try:
        result = predictor.predict_file_result(source, sliding=bool(cfg.sliding), n_samples=n_samples)
    except ValueError as error:
        if not str(error).startswith("n_samples"):
            raise
        raise ConfigError(str(error)) from error
    csv_path, attention_path = result.write(output)
    log.info("wrote %d predictions (%d trajectories x %d steps) to %s and %d attention weights to %s",
             len(result.predictions), result.report["predicted"], data.pred_len, csv_path, len(result.attention),
             attention_path)
    if result.samples is not None:
        log.info("wrote %d futures per pedestrian (%s) to %s", n_samples, result.report["samples"],
                 result.samples_path(output))
    if cfg.plot:
        if result.report["predicted"]:
            png = result.plot(output.with_suffix(".png"))
            log.info("plot of the scene at frame %d: %s", int(result.scenes.end_frames[-1]), png)
        else:
            log.warning("plot=true but nothing was predicted: no plot")
    return result


register("predict")  # the config groups' schemas, before Hydra composes


@hydra.main(config_path="../conf", config_name="predict", version_base="1.3")
@hydra_task
def main(cfg: DictConfig) -> None:
    run(cfg)


if __name__ == "__main__":
    run_command(main)
