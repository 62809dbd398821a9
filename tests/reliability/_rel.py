"""Helpers of the reliability suite: hypothesis settings and the subprocess runner."""

from __future__ import annotations

from hypothesis import HealthCheck, settings

# No per-example deadline (a loaded 2-core machine makes timings noisy); examples write small files
# and call pandas/torch, so counts are chosen per test to keep the whole suite well under 4 minutes.
BASE = settings(deadline=None, print_blob=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])


def examples(n: int) -> settings:
    return settings(BASE, max_examples=n)


# ----------------------------------------------------------------------------------------------
# small stage 2 data without files (configs: the ``compose`` fixture of tests/conftest.py)
# ----------------------------------------------------------------------------------------------
def tiny_windows(sizes: list[int], seed: int = 0, seq_len: int = 20):
    """Windows of pedestrians walking straight at 1.2 m/s with jitter (stage 2 checkpoints and training
    faults): tests/_stage2_synth.py's factory with the reliability suite's settings."""
    from _stage2_synth import synthetic_windows

    return synthetic_windows(sizes, seed, seq_len, area=4.0, speed=1.2, stem="tiny", report={})


# ----------------------------------------------------------------------------------------------
# pipeline runs in subprocesses (kill / resume / determinism)
# ----------------------------------------------------------------------------------------------
class PipelineRun:
    """``python -m pipelines.<module> <overrides> hydra.run.dir=<run_dir>`` in the background."""

    def __init__(self, module: str, overrides: list[str], run_dir, name: str) -> None:
        from pathlib import Path

        self.module, self.overrides, self.run_dir, self.name = module, list(overrides), Path(run_dir), name
        self.proc = None
        self.logs: list = []

    def start(self, extra: list[str] = ()) -> "PipelineRun":
        import os
        import subprocess
        import sys
        from pathlib import Path

        repo = Path(__file__).resolve().parents[2]
        self.run_dir.mkdir(parents=True, exist_ok=True)
        log = self.run_dir.parent / f"{self.name}.{len(self.logs)}.log"
        self.logs.append(log)
        env = {**os.environ, "HYDRA_FULL_ERROR": "1", "PYTHONHASHSEED": "0", "TQDM_DISABLE": "1"}
        with open(log, "w") as handle:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", f"pipelines.{self.module}", *self.overrides, *extra,
                 f"hydra.run.dir={self.run_dir}"], cwd=repo, env=env, stdout=handle, stderr=subprocess.STDOUT)
        return self

    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def tail(self, lines: int = 40) -> str:
        text = "\n".join(f"--- {p.name}\n" + p.read_text(errors="replace") for p in self.logs if p.exists())
        return "\n".join(text.splitlines()[-lines:])

    def wait(self, timeout: float) -> None:
        import subprocess

        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            raise AssertionError(f"{self.name} did not finish in {timeout:.0f} s:\n{self.tail()}") from None
        assert self.proc.returncode == 0, f"{self.name} exited with {self.proc.returncode}:\n{self.tail()}"
