"""Give the shipped `improved` models the recipe's still rule (issue 22): a standing pedestrian continues its last
observed step instead of staying put. Inference only: a standing pedestrian's mean had no residual under either
rule, so nothing the training learnt changes; only ``model_config.still_rule`` in each file is rewritten.

    python results/still_rule/set_still_rule.py [RULE]   # default cv
"""

from __future__ import annotations

import sys
from pathlib import Path

from attention_rl.artifacts import atomic_torch_save
from predictor.training.checkpoint import load_checkpoint

ASSETS = Path(__file__).resolve().parents[2] / "predictor" / "assets"
NAMES = [f"{fold}_{fusion}" for fold in ("eth", "hotel", "univ", "zara1", "zara2") for fusion in ("embed", "none")]


def main(rule: str = "cv") -> None:
    for name in [*NAMES, "all_scenes"]:
        path = ASSETS / f"{name}.pt"
        _, checkpoint = load_checkpoint(path)  # refuses a broken file
        checkpoint["model_config"] = dict(checkpoint["model_config"]) | {"still_rule": rule}
        atomic_torch_save(checkpoint, path)
        load_checkpoint(path)  # and reads back
        print(f"{path}: still_rule={rule}")


if __name__ == "__main__":
    main(*sys.argv[1:])
