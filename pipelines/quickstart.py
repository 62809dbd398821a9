"""The README's main job: stage 1 on the quick preset, then stage 2 on the scorer it just exported.

Each stage runs as its own Hydra app (a subprocess), exactly as a user would type it, so this file
holds no logic of its own beyond chaining the two run directories.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path


def run_stage(module: str, run_dir: Path, *overrides: str) -> None:
    command = [sys.executable, "-m", module, "preset=quick", f"hydra.run.dir={run_dir}", *overrides]
    print("$", " ".join(command), flush=True)
    subprocess.run(command, check=True)


def main(argv: list[str] | None = None) -> None:
    extra = list(sys.argv[1:] if argv is None else argv)
    root = Path("outputs") / "quickstart" / time.strftime("%Y-%m-%d_%H-%M-%S")
    stage1_dir = root / "stage1"
    stage2_dir = root / "stage2"
    run_stage("pipelines.stage1_rl", stage1_dir, *extra)
    scorer = stage1_dir / "scorer.pt"
    if not scorer.exists():
        raise SystemExit(f"stage 1 finished without exporting {scorer}")
    run_stage("pipelines.stage2_predict", stage2_dir, f"scorer.path={scorer.resolve()}", *extra)
    print(f"\nquickstart done: stage 1 in {stage1_dir}, stage 2 in {stage2_dir}")
    print(f"metrics: {stage2_dir / 'metrics.json'}")


if __name__ == "__main__":
    main()
