"""Stream a local LeRobot v3 dataset one episode at a time, decoded for augmentation.

Why a reader of our own on top of ``LeRobotDataset``: indexing frame by frame seeks and decodes
every camera once per frame, which is slow and hides which file is broken. Here each episode is
decoded in one pass per camera with LeRobot's ``decode_video_frames`` (PyAV; torchcodec cannot load
on our machines), depth is dequantised with LeRobot's own parameters, and every other feature of
the episode comes back untouched so the writer can re-emit frames exactly. Problems are reported
with the file or key at fault instead of a stack trace from deep inside LeRobot.
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .conventions import BimanualLayout, LayoutOverrides, detect_layout

logger = logging.getLogger(__name__)

# Columns LeRobot adds itself on write; never passed to ``add_frame``.
AUTO_FEATURES = ("timestamp", "frame_index", "episode_index", "index", "task_index")
# LeRobotDataset's default: a decoded frame must lie this close to the timestamp asked for.
TIMESTAMP_TOLERANCE_S = 1e-4


class DatasetNotFoundError(FileNotFoundError):
    """No LeRobot dataset at the expected place, and it may not (or cannot) be downloaded."""


class MissingVideoError(FileNotFoundError):
    """An episode's video file named in the metadata is absent."""


class CorruptDataError(RuntimeError):
    """A data file exists but cannot be read, or disagrees with the metadata."""


class CorruptVideoError(CorruptDataError):
    """A video file exists but does not decode to the frames the metadata promises."""


def hub_offline() -> bool:
    """Whether the Hugging Face Hub is switched off for this process (checked at call time, not import)."""
    value = os.environ.get("HF_HUB_OFFLINE", "")
    if value.strip().upper() in {"1", "ON", "YES", "TRUE"}:
        return True
    try:
        from huggingface_hub import constants

        return bool(constants.HF_HUB_OFFLINE)
    except ImportError:  # pragma: no cover - huggingface_hub is a dependency
        return False


def default_root(repo_id: str) -> Path:
    from lerobot.utils.constants import HF_LEROBOT_HOME

    return Path(HF_LEROBOT_HOME) / repo_id


@dataclass
class EpisodeData:
    """One decoded source episode.

    ``frames`` holds every user feature of the episode stacked over time (``T`` first), in the form
    the writer accepts back: RGB cameras ``uint8 (T, H, W, 3)``, depth maps ``float32 (T, H, W, 1)``
    in metres, vectors in their feature dtype. The named properties are views into it.
    """

    episode_index: int
    layout: BimanualLayout
    frames: dict[str, np.ndarray]
    timestamps: np.ndarray
    tasks: list[str]
    # Frames whose state or action holds NaN/inf: augmenting them would propagate garbage, so the
    # augment stage keeps those frames original.
    nonfinite_frames: tuple[int, ...] = ()
    # Decoding notes worth surfacing in a summary (e.g. which cameras were decoded).
    notes: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.timestamps)

    @property
    def task(self) -> str:
        return self.tasks[0] if self.tasks else ""

    @property
    def state(self) -> np.ndarray:
        return self.frames[self.layout.state_key]

    @property
    def action(self) -> np.ndarray:
        return self.frames[self.layout.action_key]

    @property
    def left_rgb(self) -> np.ndarray:
        return self.frames[self.layout.left_wrist_key]

    @property
    def right_rgb(self) -> np.ndarray:
        return self.frames[self.layout.right_wrist_key]

    @property
    def left_depth(self) -> np.ndarray | None:
        """Left wrist depth in metres, ``float32 (T, H, W)``, or None when the dataset has none."""
        key = self.layout.left_depth_key
        return None if key is None else self.frames[key][..., 0]

    @property
    def right_depth(self) -> np.ndarray | None:
        key = self.layout.right_depth_key
        return None if key is None else self.frames[key][..., 0]

    def copy_frames(self) -> dict[str, np.ndarray]:
        """A deep copy of ``frames`` to edit into an augmented twin without touching this episode."""
        return {k: v.copy() for k, v in self.frames.items()}


def has_episode_index(root: str | Path) -> bool:
    """Whether a v3 dataset at ``root`` has finalized episodes (``meta/episodes/chunk-*/*.parquet``).

    This is the file LeRobot writes last, so its absence is the mark of a recording cut short or a partial
    download; callers that reuse a local dataset test it before trusting the folder.
    """
    return any((Path(root) / "meta" / "episodes").glob("chunk-*/*.parquet"))


class SourceDataset:
    """A local LeRobot dataset opened read-only, with its bimanual layout detected.

    Construction checks everything that can be checked from metadata (layout, video files present),
    so a run fails before any work rather than after hours of augmentation.
    """

    def __init__(
        self,
        repo_id: str,
        root: str | Path | None = None,
        *,
        revision: str | None = None,
        overrides: LayoutOverrides | None = None,
        episodes: Sequence[int] | None = None,
    ) -> None:
        from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

        self.repo_id = repo_id
        self.root = (Path(root) if root else default_root(repo_id)).resolve()
        self.requested_revision = revision
        info = self.root / "meta" / "info.json"
        if not info.is_file():
            self._not_found(root is not None)
        self._check_complete()
        self.meta = LeRobotDatasetMetadata(repo_id, root=self.root, revision=revision)
        self.revision = self.meta.revision
        self.layout = detect_layout(self.meta.features, overrides)
        self.features: dict[str, dict[str, Any]] = {
            k: v for k, v in self.meta.features.items() if k not in AUTO_FEATURES
        }
        total = self.meta.total_episodes
        chosen = list(range(total)) if episodes is None else [int(e) for e in episodes]
        bad = [e for e in chosen if not 0 <= e < total]
        if bad:
            raise ValueError(f"Episodes {bad} are not in {repo_id} ({total} episodes, 0..{total - 1}).")
        self.episode_indices = chosen
        self._check_videos()

    # -- checks -----------------------------------------------------------------------------
    def _check_complete(self) -> None:
        """Refuse a dataset whose episode index is missing, before LeRobot reads it.

        LeRobot writes ``meta/info.json`` when a dataset is created and the episode index only when its
        first episodes are finalized, so a recording killed in between (or a partial download) leaves
        info.json alone. LeRobot then goes to the Hub for the missing files, which fails far from the
        cause (offline: "offline mode is enabled"; online: a 404 for a local repo id).
        """
        try:
            version = str(json.loads((self.root / "meta" / "info.json").read_text()).get("codebase_version", ""))
        except (OSError, ValueError):
            return  # LeRobot's own reading of info.json reports that
        if not version.startswith("v3"):
            return  # older layouts keep their index elsewhere; LeRobot says how to convert them
        if not has_episode_index(self.root):
            episodes = self.root / "meta" / "episodes"
            raise CorruptDataError(
                f"Dataset {self.repo_id!r} at {self.root} is incomplete: meta/info.json is there but the episode "
                f"index ({episodes}/chunk-*/*.parquet) is not, so no episode was finalized (a recording "
                "interrupted before its first episodes were saved, or a partial download). Record it again "
                "(`lerobot-dcoda record ... --overwrite`) or download it again."
            )

    def _not_found(self, root_given: bool) -> None:
        where = f"{self.root}" + ("" if root_given else " (the default $HF_LEROBOT_HOME/<repo_id>; pass --root)")
        if hub_offline():
            raise DatasetNotFoundError(
                f"Dataset {self.repo_id!r} not found locally: no meta/info.json under {where}. HF_HUB_OFFLINE is "
                "set, so it was not downloaded. Point --root at a local copy, or fetch it first with network "
                f"access (e.g. `hf download {self.repo_id} --repo-type dataset --local-dir {self.root}`)."
            )
        raise DatasetNotFoundError(
            f"Dataset {self.repo_id!r} not found locally: no meta/info.json under {where}. Download it first "
            f"(`hf download {self.repo_id} --repo-type dataset --local-dir {self.root}`) or pass --root."
        )

    def _check_videos(self) -> None:
        missing: list[str] = []
        for key in self.meta.video_keys:
            for ep in self.episode_indices:
                path = self.root / self.meta.get_video_file_path(ep, key)
                if not path.is_file():
                    missing.append(f"{path} ({key}, episode {ep})")
        if missing:
            more = f" and {len(missing) - 5} more" if len(missing) > 5 else ""
            raise MissingVideoError(
                f"Video files of {self.repo_id} are missing: {'; '.join(missing[:5])}{more}. Re-download or "
                "re-record the dataset, or restrict --episodes to episodes whose videos exist."
            )

    # -- metadata ---------------------------------------------------------------------------
    @property
    def fps(self) -> int:
        return int(self.meta.fps)

    @property
    def robot_type(self) -> str | None:
        return self.meta.robot_type

    @property
    def num_episodes(self) -> int:
        return len(self.episode_indices)

    def episode_length(self, episode_index: int) -> int:
        return int(self.meta.episodes[episode_index]["length"])

    def describe(self) -> dict[str, Any]:
        """Plain-data identity of the source, for provenance and for resume checks."""
        return {
            "repo_id": self.repo_id,
            "root": str(self.root),
            "revision": self.revision,
            "codebase_version": self.meta.info.get("codebase_version")
            if isinstance(self.meta.info, dict)
            else getattr(self.meta.info, "codebase_version", None),
            "fps": self.fps,
            "robot_type": self.robot_type,
            "total_episodes": int(self.meta.total_episodes),
            "total_frames": int(self.meta.total_frames),
        }

    # -- reading ----------------------------------------------------------------------------
    def __iter__(self) -> Iterator[EpisodeData]:
        for ep in self.episode_indices:
            yield self.read_episode(ep)

    def _episode_table(self, episode_index: int) -> dict[str, list[Any]]:
        """The episode's parquet rows, read straight from its data file (no cache copy of the whole dataset)."""
        import pyarrow.parquet as pq

        path = self.root / self.meta.get_data_file_path(episode_index)
        if not path.is_file():
            raise DatasetNotFoundError(f"Data file {path} of episode {episode_index} is missing; re-download it.")
        try:
            table = pq.read_table(path, filters=[("episode_index", "=", episode_index)])
        except Exception as exc:  # pyarrow raises ArrowInvalid / OSError for damaged files
            raise CorruptDataError(f"Could not read {path} (episode {episode_index}): {exc}") from exc
        rows = table.sort_by("frame_index").to_pydict()
        expected = self.episode_length(episode_index)
        if len(rows["frame_index"]) != expected:
            raise CorruptDataError(
                f"{path} holds {len(rows['frame_index'])} rows of episode {episode_index}, meta/episodes says "
                f"{expected}; the data files and metadata disagree (re-download the dataset)."
            )
        return rows

    def read_episode(self, episode_index: int) -> EpisodeData:
        """Decode one episode completely (all cameras, all columns)."""
        if not 0 <= episode_index < self.meta.total_episodes:
            raise ValueError(f"Episode {episode_index} is not in {self.repo_id} ({self.meta.total_episodes} episodes).")
        rows = self._episode_table(episode_index)
        n = len(rows["frame_index"])
        timestamps = np.asarray(rows["timestamp"], dtype=np.float64).reshape(n)
        frames: dict[str, np.ndarray] = {}
        for key, ft in self.features.items():
            if key in self.meta.video_keys:
                frames[key] = self._decode_video(key, episode_index, timestamps)
            elif ft["dtype"] == "image":
                frames[key] = self._stack_images(key, rows[key], episode_index)
            elif ft["dtype"] == "string":
                frames[key] = np.asarray(rows[key], dtype=object)
            else:
                frames[key] = np.asarray(rows[key], dtype=np.dtype(ft["dtype"])).reshape((n, *tuple(ft["shape"])))
        task_names = self.meta.tasks.index
        tasks = [str(task_names[int(np.asarray(i).reshape(-1)[0])]) for i in rows["task_index"]]
        state, action = frames[self.layout.state_key], frames[self.layout.action_key]
        bad = ~np.isfinite(state).all(axis=1) | ~np.isfinite(action).all(axis=1)
        nonfinite = tuple(int(i) for i in np.flatnonzero(bad))
        if nonfinite:
            logger.warning(
                "Episode %d: non-finite state/action in %d frame(s) %s; those frames will be kept original.",
                episode_index,
                len(nonfinite),
                list(nonfinite[:10]),
            )
        return EpisodeData(episode_index, self.layout, frames, timestamps, tasks, nonfinite)

    def _decode_video(self, key: str, episode_index: int, timestamps: np.ndarray) -> np.ndarray:
        from lerobot.datasets.video_utils import decode_video_frames

        ep_meta = self.meta.episodes[episode_index]
        path = self.root / self.meta.get_video_file_path(episode_index, key)
        if not path.is_file():
            raise MissingVideoError(f"Video file {path} ({key}, episode {episode_index}) is missing.")
        is_depth = key in self.meta.depth_keys
        query = [float(ep_meta[f"videos/{key}/from_timestamp"]) + float(t) for t in timestamps]
        try:
            frames = decode_video_frames(
                path, query, TIMESTAMP_TOLERANCE_S, "pyav", return_uint8=True, is_depth=is_depth
            )
        except Exception as exc:  # PyAV raises many types (InvalidDataError, EOFError, ...); all mean "bad file"
            raise CorruptVideoError(
                f"Could not decode {path} ({key}, episode {episode_index}): {type(exc).__name__}: {exc}. The file "
                "is corrupt or truncated; re-download or re-record the dataset, or skip the episode with --episodes."
            ) from exc
        if frames.shape[0] != len(timestamps):
            raise CorruptVideoError(f"{path} gave {frames.shape[0]} frames for {len(timestamps)} timestamps.")
        if is_depth:
            return self._dequantize(key, frames)
        return frames.permute(0, 2, 3, 1).contiguous().numpy()

    def _dequantize(self, key: str, codes) -> np.ndarray:
        from lerobot.configs.video import DepthEncoderConfig
        from lerobot.datasets.depth_utils import dequantize_depth

        cfg = DepthEncoderConfig.from_video_info(self.meta.features[key].get("info"))
        depth = dequantize_depth(
            codes,
            depth_min=cfg.depth_min,
            depth_max=cfg.depth_max,
            shift=cfg.shift,
            use_log=cfg.use_log,
            output_unit="m",
        )
        arr = np.asarray(depth.numpy() if hasattr(depth, "numpy") else depth, dtype=np.float32)
        return arr.transpose(0, 2, 3, 1) if arr.ndim == 4 else arr[..., None]

    def _stack_images(self, key: str, column: list[Any], episode_index: int) -> np.ndarray:
        """Images embedded in parquet (PNG, or TIFF for depth) -> ``(T, H, W, C)`` in the writer's input form."""
        import io

        from PIL import Image

        ft = self.features[key]
        arrays = []
        for t, cell in enumerate(column):
            try:
                if isinstance(cell, dict) and cell.get("bytes") is not None:
                    img = Image.open(io.BytesIO(cell["bytes"]))
                elif isinstance(cell, dict) and cell.get("path"):
                    img = Image.open(self.root / cell["path"])
                else:
                    raise ValueError(f"no image data in cell {type(cell).__name__}")
                arrays.append(np.asarray(img))
            except Exception as exc:
                raise CorruptDataError(
                    f"Could not decode image {key} frame {t} of episode {episode_index} in "
                    f"{self.root / self.meta.get_data_file_path(episode_index)}: {exc}"
                ) from exc
        out = np.stack(arrays)
        if out.ndim == 3:
            out = out[..., None]
        if key in self.meta.depth_keys:
            unit = (ft.get("info") or {}).get("depth_unit")
            integer = np.issubdtype(out.dtype, np.integer)
            out = out.astype(np.float32)
            if unit == "mm" or (unit is None and integer):
                out = out / np.float32(1000.0)
            return out
        if out.shape[-1] == 4 and 3 in tuple(ft["shape"]):  # RGBA PNG for an RGB feature: drop alpha
            out = out[..., :3]
        return out.astype(np.uint8, copy=False)


def open_source(
    repo_id: str,
    root: str | Path | None = None,
    *,
    revision: str | None = None,
    overrides: LayoutOverrides | None = None,
    episodes: Sequence[int] | None = None,
) -> SourceDataset:
    """Open a local LeRobot dataset for augmentation (see :class:`SourceDataset`)."""
    return SourceDataset(repo_id, root, revision=revision, overrides=overrides, episodes=episodes)
