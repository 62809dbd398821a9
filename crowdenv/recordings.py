"""Recorded pedestrians for the replay scenario: the settings, the fold rule and the tracks on a time grid.
A scene some stage 2 fold tests on trains stage 1 only in a run that names its fold and leaves it out."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from crowdenv.trajectory_files import (ETH_VERSIONS, ORIGINAL_DIR, read_trajectory_file, resolve_data_root,
                                      row_grid)

REPLAY_MODES = ("replay", "react")
EGO_KINDS = ("robot", "pedestrian")
RECORDING_STEP = 0.4  # s between the frames of every ETH/UCY recording (2.5 fps)
# stage 2's leave-one-scene-out test scenes (Social GAN's split); uni_examples and crowds_zara03 never test
FOLD_TEST_SCENES = {"eth": ("biwi_eth",), "hotel": ("biwi_hotel",), "univ": ("students001", "students003"),
                    "zara1": ("crowds_zara01",), "zara2": ("crowds_zara02",)}
RECORDINGS = ("biwi_eth", "biwi_hotel", "students001", "students003", "uni_examples", "crowds_zara01",
              "crowds_zara02", "crowds_zara03")


@dataclass
class ReplayConfig:
    """The replay scenario's settings (``EnvConfig.replay``). ``mode``: ``replay`` (humans where recorded)
    or ``react`` (ORCA from recorded start to goal; with ``react_distance``, once the ego comes that near).
    ``ego``: ``robot`` (CrowdNav's start and goal) or ``pedestrian`` (takes over a recorded one's).
    ``span``: the part of each recording clips come from (train on [0, 0.75], test on the rest)."""

    recordings: list = field(default_factory=lambda: ["uni_examples", "crowds_zara03"])
    mode: str = "replay"
    ego: str = "robot"
    react_distance: float | None = None
    fold: str | None = None
    data_root: str | None = None  # None: ETH_UCY_ROOT, else the copy shipped with the project
    eth_version: str = "sgan"     # biwi_eth from Social GAN's file or from BIWI's annotation (its true clock)
    rotate: bool = True           # turn each episode's scene by a random angle about its centre
    min_ego_travel: float = 3.0   # m a pedestrian ego must walk in its clip
    min_ego_time: float = 5.0     # s a pedestrian ego must stay in the scene
    max_episode_draws: int = 200  # clips drawn before a reset gives up (the error names these settings)
    span: list = field(default_factory=lambda: [0.0, 1.0])

    def __post_init__(self) -> None:
        if isinstance(self.recordings, str) or not list(self.recordings):
            raise ValueError(f"EnvConfig.replay.recordings must be a non-empty list of recording names, "
                             f"got {self.recordings!r}")
        self.recordings = [str(r) for r in self.recordings]
        unknown = [r for r in self.recordings if r not in RECORDINGS]
        if unknown:
            raise ValueError(f"EnvConfig.replay.recordings: unknown {unknown}; choose from {list(RECORDINGS)}")
        if self.mode not in REPLAY_MODES:
            raise ValueError(f"EnvConfig.replay.mode must be one of {list(REPLAY_MODES)}, got {self.mode!r}")
        if self.eth_version not in ETH_VERSIONS:
            raise ValueError(f"EnvConfig.replay.eth_version must be one of {list(ETH_VERSIONS)}, "
                             f"got {self.eth_version!r}")
        if self.ego not in EGO_KINDS:
            raise ValueError(f"EnvConfig.replay.ego must be one of {list(EGO_KINDS)}, got {self.ego!r}")
        if self.fold is not None and self.fold not in FOLD_TEST_SCENES:
            raise ValueError(f"EnvConfig.replay.fold must be null or one of {list(FOLD_TEST_SCENES)}, "
                             f"got {self.fold!r}")
        if self.react_distance is not None:
            if isinstance(self.react_distance, bool) or not float(self.react_distance) > 0:
                raise ValueError(f"EnvConfig.replay.react_distance must be null or > 0 m, got {self.react_distance!r}")
            self.react_distance = float(self.react_distance)
        for name in ("min_ego_travel", "min_ego_time"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ValueError(f"EnvConfig.replay.{name} must be a number >= 0, got {value!r}")
        if isinstance(self.max_episode_draws, bool) or not isinstance(self.max_episode_draws, int) \
                or self.max_episode_draws < 1:
            raise ValueError(f"EnvConfig.replay.max_episode_draws must be an int >= 1, got {self.max_episode_draws!r}")
        span = self.span
        if isinstance(span, str) or not hasattr(span, "__len__") or len(span) != 2 \
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in span) \
                or not 0.0 <= float(span[0]) < float(span[1]) <= 1.0:
            raise ValueError(f"EnvConfig.replay.span must be [start, end] fractions of each recording with "
                             f"0 <= start < end <= 1, got {span!r}")
        self.span = [float(span[0]), float(span[1])]
        check_fold_rule(self.recordings, self.fold)

    def window(self, duration: float) -> tuple[float, float]:
        """The seconds of a recording of ``duration`` s that clips may use: nothing outside reaches an episode."""
        return self.span[0] * duration, self.span[1] * duration


def check_fold_rule(recordings: list[str], fold: str | None) -> None:
    """Refuse a recording some fold tests on, unless the run names its fold and that fold does not test on it."""
    tested_by = {scene: f for f, scenes in FOLD_TEST_SCENES.items() for scene in scenes}
    for name in recordings:
        owner = tested_by.get(name)
        if owner is None:
            continue
        if fold is None:
            raise ValueError(f"EnvConfig.replay.recordings: {name} is fold {owner}'s test scene; a run that uses it "
                             f"must name its fold (replay.fold) and belongs to the other folds only")
        if owner == fold:
            raise ValueError(f"EnvConfig.replay.recordings: {name} is the test scene of replay.fold={fold}; "
                             "leave it out")


@dataclass
class Recording:
    """One recording on its frame grid: ``positions`` (F, P, 2) in metres, NaN where a pedestrian is absent."""

    name: str
    positions: np.ndarray
    step: float = RECORDING_STEP

    @property
    def duration(self) -> float:
        return (self.positions.shape[0] - 1) * self.step

    def at(self, times: np.ndarray) -> np.ndarray:
        """(T, P, 2) positions at ``times`` (s from the first frame): linear between two consecutive frames
        where the pedestrian is in both, the frame itself at a frame time, NaN elsewhere (gaps, outside)."""
        f = np.asarray(times, float) / self.step
        last = self.positions.shape[0] - 1
        lo = np.clip(np.floor(f + 1e-9).astype(np.int64), 0, last)
        hi = np.clip(lo + 1, 0, last)
        w = np.clip(f - lo, 0.0, 1.0)[:, None, None]
        a, b = self.positions[lo], self.positions[hi]
        on_frame = w < 1e-9
        out = np.where(on_frame, a, (1.0 - w) * a + w * b)  # NaN propagates: absent at either end
        outside = (f < -1e-9) | (f > last + 1e-9)
        out[outside] = np.nan
        return out


def load_recording(name: str, data_root: str | None = None, eth_version: str = "sgan") -> Recording:
    """One ETH/UCY recording, read as stage 2 reads it, on a dense (frame, pedestrian) grid (biwi_eth from
    ``eth_version``'s files: both are at 0.4 s a frame step)."""
    root = Path(resolve_data_root(data_root))
    if eth_version == "original" and name == "biwi_eth":
        root = root / ORIGINAL_DIR
    path = root / "all_data" / f"{name}.txt"
    if not path.exists():
        raise FileNotFoundError(f"replay recording {name}: {path} does not exist")
    table = read_trajectory_file(path)
    frame = row_grid(table["frame"].to_numpy(), table.attrs["frame_step"])[0]
    peds, ped_index = np.unique(table["ped"].to_numpy(), return_inverse=True)
    positions = np.full((int(frame.max()) + 1, len(peds), 2), np.nan)
    positions[frame, ped_index, 0] = table["x"].to_numpy()
    positions[frame, ped_index, 1] = table["y"].to_numpy()
    return Recording(name, positions)
