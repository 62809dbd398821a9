"""Predict the next 12 positions of the pedestrians of one file with a trained stage 2 model.

``python -m pipelines.predict checkpoint=PATH input=FILE output=FILE.csv [sliding=true] [plot=true]
[scorer.path=...] [data.delimiter=...] [data.frame_step=...] [data.homography=...]``

Writes ``output`` (columns ``frame, ped, step, x, y, sigma_x, sigma_y, rho``), ``<output stem>_attention.csv``
(``frame, ped, neighbor, weight``) and with ``plot=true`` ``<output stem>.png``. All the work is
:class:`predictor.api.Predictor`'s (the Python API); this file only maps the config onto it.
"""

from __future__ import annotations

import logging
from pathlib import Path

import hydra
from omegaconf import DictConfig

from pipelines.config import ConfigError, build, set_threads
from predictor.own_data import FilesConfig

log = logging.getLogger("predict")


def output_paths(cfg: DictConfig) -> tuple[Path, Path]:
    """(input file, predictions CSV); the CSV defaults to ``<input stem>_predictions.csv`` beside the input."""
    if cfg.input in (None, ""):
        raise ConfigError("input is required: input=/path/to/trajectories.txt")
    source = Path(cfg.input).expanduser()
    if not source.is_file():
        raise ConfigError(f"input={cfg.input!r}: no such file")
    output = Path(cfg.output).expanduser() if cfg.output else source.with_name(f"{source.stem}_predictions.csv")
    if output.suffix.lower() != ".csv":
        raise ConfigError(f"output={cfg.output!r} must be a .csv file")
    if output.resolve() == source.resolve():
        raise ConfigError(f"output={cfg.output!r} would overwrite the input")
    return source, output


def run(cfg: DictConfig):
    """Predict, write the CSVs (and the plot); returns the :class:`PredictionResult`."""
    from predictor.api import Predictor

    data = build(FilesConfig, cfg.data, "data", ignore=("name",))
    source, output = output_paths(cfg)
    set_threads(cfg.num_threads)
    try:
        predictor = Predictor.load(cfg.checkpoint, scorer_path=cfg.scorer.path, data=data, device=cfg.device,
                                   check_fingerprint=bool(cfg.scorer.check_fingerprint))
    except FileNotFoundError as error:
        raise ConfigError(str(error)) from error
    result = predictor.predict_file_result(source, sliding=bool(cfg.sliding))
    csv_path, attention_path = result.write(output)
    log.info("wrote %d predictions (%d trajectories x %d steps) to %s and %d attention weights to %s",
             len(result.predictions), result.report["predicted"], data.pred_len, csv_path, len(result.attention),
             attention_path)
    if cfg.plot:
        if result.report["predicted"]:
            png = result.plot(output.with_suffix(".png"))
            log.info("plot of the scene at frame %d: %s", int(result.scenes.end_frames[-1]), png)
        else:
            log.warning("plot=true but nothing was predicted: no plot")
    return result


@hydra.main(config_path="../conf", config_name="predict", version_base="1.3")
def main(cfg: DictConfig) -> None:
    run(cfg)


if __name__ == "__main__":
    main()
