"""Export a finished stage 2 run as a light shippable model.

Usage: ``python -m pipelines.export_model RUN_DIR NAME [--out predictor/assets]`` writes
``NAME.pt`` (the best checkpoint without optimizer/RNG state), ``NAME.metrics.json`` and
``NAME.config.yaml``; ``pipelines.evaluate`` / ``pipelines.predict`` then take ``checkpoint=OUT/NAME.pt``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pipelines.cli import UserError, run_command
from predictor.use.export import export_model

DEFAULT_OUT = Path(__file__).resolve().parent.parent / "predictor" / "assets"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path, help="a stage 2 run directory (with checkpoints/best.pt)")
    parser.add_argument("name", help="file stem of the exported model, e.g. eth_embed or all_scenes")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    args = parser.parse_args(argv)
    try:
        written = export_model(args.run_dir, args.out, args.name)
    except ValueError as error:  # the name check; broken checkpoints raise CheckpointError (a user error too)
        if not type(error) is ValueError:
            raise
        raise UserError(str(error)) from error
    for kind, path in written.items():
        print(f"wrote {kind}: {path} ({path.stat().st_size / 1e6:.2f} MB)")


if __name__ == "__main__":
    run_command(main)
