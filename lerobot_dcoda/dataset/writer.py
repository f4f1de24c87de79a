"""Write original + augmented episodes as a new LeRobot v3 dataset, safely and resumably.

Design, and why:

* **Per-twin callback.** :func:`write_augmented` streams source episodes through
  ``augment_episode(EpisodeData, twin) -> AugmentedEpisode | None``, once per twin (``num_twins`` augmented
  copies of every source episode, one episode's twins after another); the augment stage (synthesis,
  perturbation, relabelling) plugs in there and never touches files.
* **Originals are copied, not re-encoded.** The output is assembled with LeRobot's own
  ``aggregate_datasets`` from the untouched source plus the augmented twins, so original episodes
  keep their exact bytes (videos are stream-copied), features / names / fps / robot_type stay the
  source's, and the stats are LeRobot's aggregate of per-episode stats it computed itself.
* **Crash-safe staging.** Each augmented twin is written as a small finished LeRobot dataset in a
  hidden sibling directory (``.<name>.dcoda-partial/episodes/<ep>[_twinNN]``), made visible by one atomic
  rename once complete. An interrupted run (even ``kill -9``) leaves only whole episodes behind, so
  ``resume`` continues from the last complete one and ends with the same bytes as an uninterrupted
  run. The final dataset is assembled aside and renamed into place only when complete.
* **The source is never written.** Only read calls touch it; the tests hash it before and after.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import shutil
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .reader import EpisodeData, SourceDataset

logger = logging.getLogger(__name__)

PROVENANCE = "meta/dcoda.json"
PROVENANCE_FORMAT = "dcoda-provenance/1"
# Side files of the source worth carrying over (the camera rig is needed to re-augment or evaluate).
DEFAULT_COPIED_META = ("dcoda_rig.json",)
_EPISODE_PROVENANCE = "dcoda_episode.json"


class OutputExistsError(FileExistsError):
    """The output directory exists and neither resume nor overwrite was asked for."""


class ResumeMismatchError(ValueError):
    """A partial run exists but was started with other inputs; resuming it would mix two configurations."""


@dataclass
class AugmentedEpisode:
    """An augmented twin of one source episode, as returned by the augment callback.

    ``frames`` has exactly the source's user features as keys, each stacked over time in the form
    :class:`~lerobot_dcoda.dataset.reader.EpisodeData` uses (RGB ``uint8 (T,H,W,3)``, depth metres
    ``float32 (T,H,W,1)``, vectors). ``replaced_frames`` is the per-frame provenance: one plain dict per
    frame whose state was replaced, with at least ``frame_index`` and, as the augment stage knows them,
    e.g. ``{"left": {...perturbation}, "right": {...}, "contact": bool, "ik_error": float}``.
    ``info`` is free episode-level provenance (seed, synthesizer, counts of skipped frames, ...).
    """

    frames: dict[str, np.ndarray]
    tasks: list[str] | str
    replaced_frames: list[dict[str, Any]] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def copy_of(cls, episode: EpisodeData, **kwargs: Any) -> AugmentedEpisode:
        """A twin identical to ``episode`` (deep-copied) to edit in place."""
        return cls(frames=episode.copy_frames(), tasks=list(episode.tasks), **kwargs)

    def __len__(self) -> int:
        return len(next(iter(self.frames.values())))


@dataclass
class WriteResult:
    """What :func:`write_augmented` produced.

    ``skipped_source_episodes``: the source episodes that got no twin at all (with ``num_twins`` > 1 a single
    skipped twin is listed in the provenance's ``skipped`` only).
    """

    root: Path
    repo_id: str
    num_original_episodes: int
    num_augmented_episodes: int
    skipped_source_episodes: list[int]
    resumed_episodes: int
    seconds: float
    provenance: dict[str, Any]


# ---------------------------------------------------------------------------------------------
# JSON helpers
# ---------------------------------------------------------------------------------------------
def to_plain(value: Any) -> Any:
    """JSON-ready copy of provenance data (numpy, tuples, paths, dataclasses; non-finite floats -> None)."""
    if is_dataclass(value) and not isinstance(value, type):
        return to_plain({k: getattr(value, k) for k in value.__dataclass_fields__})
    if isinstance(value, Mapping):
        return {str(k): to_plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, set, frozenset)):
        return [to_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_plain(value.tolist())
    if isinstance(value, np.generic):
        return to_plain(value.item())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Path):
        return str(value)
    if value is None or isinstance(value, (bool, int, str)):
        return value
    raise TypeError(f"Provenance value of type {type(value).__name__} is not plain data: {value!r}")


def write_json(path: Path, data: Any) -> None:
    """Write JSON atomically (temp file + rename, parents created) so a crash never leaves half a file:
    resumable runs (augment, the downstream benchmark) trust whatever JSON they find."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=False) + "\n")
    os.replace(tmp, path)


def _digest(data: Any) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


def twin_name(episode: int, twin: int) -> str:
    """The staging name of one twin: twin 0 keeps the single-twin name, so a run's first twins are the same files
    whatever ``num_twins`` (and a partial run started before twins existed resumes)."""
    return f"{episode:06d}" if twin == 0 else f"{episode:06d}_twin{twin:02d}"


def read_provenance(root: str | Path) -> dict[str, Any]:
    """``meta/dcoda.json`` of an augmented dataset."""
    return json.loads((Path(root) / PROVENANCE).read_text())


# ---------------------------------------------------------------------------------------------
# Frame conversion and validation
# ---------------------------------------------------------------------------------------------
def _depth_unit(ft: Mapping[str, Any]) -> str:
    return (ft.get("info") or {}).get("depth_unit") or "m"


def _frame_shapes_ok(ft: Mapping[str, Any], arr: np.ndarray) -> bool:
    shape = tuple(ft["shape"])
    if ft["dtype"] in ("image", "video"):
        c_last = shape if shape[-1] in (1, 3, 4) else (shape[1], shape[2], shape[0])
        return arr.shape[1:] in (c_last, (c_last[2], c_last[0], c_last[1]))
    return arr.shape[1:] == shape or (shape == (1,) and arr.ndim == 1)


def check_episode(aug: AugmentedEpisode, features: Mapping[str, Mapping[str, Any]], depth_keys: Sequence[str]) -> int:
    """Validate an augmented twin against the source features before anything is written; return its length."""
    missing, extra = set(features) - set(aug.frames), set(aug.frames) - set(features)
    if missing or extra:
        raise ValueError(
            f"Augmented episode must have exactly the source's features; missing {sorted(missing)}, "
            f"unexpected {sorted(extra)}."
        )
    lengths = {k: len(v) for k, v in aug.frames.items()}
    if len(set(lengths.values())) != 1:
        raise ValueError(f"Augmented episode features have different lengths: {lengths}.")
    n = next(iter(lengths.values()))
    if n == 0:
        raise ValueError("Augmented episode is empty; return None from the callback to skip an episode instead.")
    for key, ft in features.items():
        arr = np.asarray(aug.frames[key])
        if ft["dtype"] != "string" and not _frame_shapes_ok(ft, arr):
            raise ValueError(f"Augmented {key!r} has per-frame shape {arr.shape[1:]}, the source has {ft['shape']}.")
        if ft["dtype"] in ("image", "video") and key not in depth_keys and arr.dtype != np.uint8:
            raise ValueError(f"Augmented camera {key!r} must be uint8 RGB (got {arr.dtype}).")
    tasks = aug.tasks
    if not isinstance(tasks, str) and len(tasks) != n:
        raise ValueError(f"Augmented episode has {n} frames but {len(tasks)} task strings.")
    for rec in aug.replaced_frames:
        idx = rec.get("frame_index") if isinstance(rec, Mapping) else None
        if not isinstance(idx, (int, np.integer)) or not 0 <= int(idx) < n:
            raise ValueError(f"Each replaced_frames entry needs a frame_index in [0, {n}); got {rec!r}.")
    return n


def _lerobot_frame(
    aug: AugmentedEpisode, t: int, features: Mapping[str, Mapping[str, Any]], depth_keys: Sequence[str]
) -> dict[str, Any]:
    frame: dict[str, Any] = {}
    for key, ft in features.items():
        value = aug.frames[key][t]
        if key in depth_keys:
            metres = np.asarray(value, dtype=np.float32)
            if _depth_unit(ft) == "mm":
                frame[key] = np.clip(np.round(metres * 1000.0), 0, 65535).astype(np.uint16)
            else:
                frame[key] = metres
        elif ft["dtype"] in ("image", "video"):
            frame[key] = np.ascontiguousarray(value, dtype=np.uint8)
        elif ft["dtype"] == "string":
            frame[key] = str(value)
        else:
            frame[key] = np.asarray(value, dtype=np.dtype(ft["dtype"])).reshape(tuple(ft["shape"]))
    frame["task"] = aug.tasks if isinstance(aug.tasks, str) else aug.tasks[t]
    return frame


# ---------------------------------------------------------------------------------------------
# Encoders: match the source so LeRobot can stream-copy (concatenate) the videos
# ---------------------------------------------------------------------------------------------
def _encoders(source: SourceDataset) -> tuple[Any, Any, bool]:
    """RGB / depth encoder configs read from the source's video info, and whether videos can be concatenated.

    Concatenation (stream copy) needs every file of a camera to share codec, pixel format and size; that
    holds when we encode like the source did. If the source's codec cannot be built here, LeRobot's
    defaults are used and every episode keeps its own video file instead.
    """
    from lerobot.configs.video import DepthEncoderConfig, RGBEncoderConfig

    rgb_keys = [k for k in source.meta.video_keys if k not in source.meta.depth_keys]
    depth_keys = [k for k in source.meta.video_keys if k in source.meta.depth_keys]
    concat = True

    def build(cls, keys):
        nonlocal concat
        if not keys:
            return None
        infos = [source.meta.features[k].get("info") or {} for k in keys]
        ids = {(i.get("video.codec"), i.get("video.pix_fmt")) for i in infos}
        if len(ids) > 1:
            concat = False
        try:
            return cls.from_video_info(infos[0])
        except (ValueError, TypeError) as exc:
            logger.warning("Cannot encode like the source (%s); using LeRobot's default encoder.", exc)
            concat = False
            return None

    return build(RGBEncoderConfig, rgb_keys), build(DepthEncoderConfig, depth_keys), concat


# ---------------------------------------------------------------------------------------------
# The writer
# ---------------------------------------------------------------------------------------------
def staging_dir(out_root: Path) -> Path:
    """The hidden sibling where a run is built (and resumed from) before it is moved to ``out_root``."""
    return out_root.parent / f".{out_root.name}.dcoda-partial"


def _check_paths(source: SourceDataset, out_root: Path) -> None:
    src = source.root.resolve()
    out = out_root.resolve()
    if out == src or src in out.parents or out in src.parents:
        raise ValueError(f"Output root {out} overlaps the source dataset {src}; choose a separate --output_root.")


def _write_twin(
    source: SourceDataset,
    aug: AugmentedEpisode,
    ep_dir: Path,
    repo_id: str,
    encoders: tuple[Any, Any, bool],
) -> None:
    """The twin in the source's own features, fps and encoders: checked first, so a twin that does not match
    the source fails here and never reaches the merged dataset."""
    features = source.features
    depth_keys = list(source.meta.depth_keys)
    n = check_episode(aug, features, depth_keys)
    rgb_enc, depth_enc, _ = encoders
    write_episode_dataset(
        ep_dir,
        repo_id,
        (_lerobot_frame(aug, t, features, depth_keys) for t in range(n)),
        fps=source.fps,
        features=features,
        robot_type=source.robot_type,
        use_videos=bool(source.meta.video_keys),
        rgb_encoder=rgb_enc,
        depth_encoder=depth_enc,
        video_backend="pyav",
    )


def write_episode_dataset(
    root: Path, repo_id: str, frames: Iterable[dict[str, Any]], *, features: Mapping[str, Any], **create: Any
) -> None:
    """One finished one-episode LeRobot dataset at ``root``: the unit that augment and record commit, because a
    finished dataset survives a kill, while LeRobot's long-lived writer loses what it buffered until finalize."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset.create(repo_id, features=json.loads(json.dumps(features)), root=root, **create)
    try:
        for frame in frames:
            ds.add_frame(frame)
        ds.save_episode()
    finally:
        ds.finalize()
    # LeRobot keeps empty per-camera scratch folders under images/; they are not part of a dataset.
    shutil.rmtree(root / "images", ignore_errors=True)


def _assemble(
    source: SourceDataset,
    twins: list[Path],
    final_dir: Path,
    repo_id: str,
    augmented_only: bool,
    concatenate_videos: bool,
) -> None:
    from lerobot.datasets.aggregate import aggregate_datasets

    repo_ids, roots = [], []
    if not augmented_only:
        repo_ids.append(source.repo_id)
        roots.append(source.root)
    for twin in twins:
        repo_ids.append(repo_id)
        roots.append(twin)
    if not roots:
        raise ValueError("Nothing to write: no augmented episode was produced and augmented_only is set.")
    aggregate_datasets(
        repo_ids=repo_ids,
        aggr_repo_id=repo_id,
        roots=roots,
        aggr_root=final_dir,
        concatenate_videos=concatenate_videos,
    )


def write_augmented(
    source: SourceDataset,
    out_root: str | Path,
    repo_id: str,
    augment_episode: Callable[[EpisodeData, int], AugmentedEpisode | None],
    *,
    num_twins: int = 1,
    config: Mapping[str, Any] | None = None,
    model: Mapping[str, Any] | None = None,
    augmented_only: bool = False,
    resume: bool = False,
    overwrite: bool = False,
    copy_meta: Sequence[str] = DEFAULT_COPIED_META,
    progress: bool = True,
    on_episode_done: Callable[[int, int], None] | None = None,
) -> WriteResult:
    """Augment ``source`` episode by episode and write the result as a LeRobot v3 dataset at ``out_root``.

    Args:
        source: the opened source (:func:`~lerobot_dcoda.dataset.reader.open_source`); its
            ``episode_indices`` are the episodes to augment, in output order.
        out_root: output dataset directory; must not exist unless ``resume`` or ``overwrite``.
        repo_id: the output's repo id.
        augment_episode: called as ``(episode, twin)`` for ``twin`` in ``range(num_twins)`` of every source
            episode; returns that twin, or None to add no twin (e.g. nothing feasible). It must be
            deterministic given the episode and twin (derive RNG seeds from ``episode.episode_index`` and
            ``twin``), which is what makes a resumed run identical to an uninterrupted one.
        num_twins: augmented copies of each source episode, written episode by episode
            (episode 0's twins, then episode 1's, ...) so that contiguous shards concatenate in run order.
        config: the full augmentation config, stored in the provenance and part of the resume check.
        model: model identity, e.g. ``{"id": "bundled", "sha256": "..."}``; same treatment as ``config``.
        augmented_only: write only the twins (default: all source episodes, then the twins).
        resume: continue an interrupted run (or return at once if ``out_root`` is already complete).
        overwrite: replace an existing ``out_root`` (only once the new dataset is complete).
        copy_meta: side files of the source's ``meta/`` to copy over when present.
        on_episode_done: called as ``(source_episode, n_done)`` after each twin is committed (``n_done``
            counts twins); for progress reporting and for tests that interrupt a run.

    Returns:
        a :class:`WriteResult` (counts and the provenance written to ``meta/dcoda.json``).
    """
    t0 = time.perf_counter()
    out_root = Path(out_root).resolve()
    _check_paths(source, out_root)
    if resume and overwrite:
        raise ValueError("resume and overwrite exclude each other: resume continues a run, overwrite starts afresh.")
    if num_twins < 1:
        raise ValueError(f"num_twins must be >= 1 (augmented copies per source episode), got {num_twins}")
    fingerprint = run_fingerprint(source, repo_id, augmented_only, config, model, num_twins)
    digest = _digest(fingerprint)
    stage = staging_dir(out_root)

    if out_root.exists():
        # Whatever the flags, never replace a directory that is not a dataset (a typo must not cost a thesis).
        if any(out_root.iterdir()) and not (out_root / "meta" / "info.json").is_file():
            raise OutputExistsError(
                f"{out_root} exists and is not a LeRobot dataset; refusing to write over it. Remove it yourself "
                "or choose another --output_root."
            )
        if resume and not stage.exists():
            if not (out_root / PROVENANCE).is_file():
                raise OutputExistsError(
                    f"{out_root} exists but is not a D-CODA output and no interrupted run is waiting in {stage}; "
                    "nothing to resume. Pass --overwrite to replace it or choose another --output_root."
                )
            done = read_provenance(out_root)
            if done.get("fingerprint") != digest:
                raise ResumeMismatchError(
                    f"{out_root} is a finished D-CODA dataset made with other inputs; pass --overwrite to replace it."
                )
            logger.info("%s is already complete; nothing to resume.", out_root)
            return _result(out_root, repo_id, done, 0, time.perf_counter() - t0)
        if not (resume or overwrite):
            raise OutputExistsError(
                f"Output dataset directory {out_root} already exists. Pass --resume to continue an interrupted run, "
                "--overwrite to replace it, or choose another --output_root / --output_repo_id."
            )
    if overwrite and stage.exists():
        shutil.rmtree(stage)

    episodes_dir = stage / "episodes"
    state_file = stage / "state.json"
    if stage.exists() and state_file.is_file():
        state = json.loads(state_file.read_text())
        if state.get("fingerprint") != digest:
            changed = [k for k in fingerprint if _digest(fingerprint[k]) != state.get("parts", {}).get(k)]
            raise ResumeMismatchError(
                f"A partial run in {stage} was started with other inputs (differs in: {changed or 'unknown'}); "
                "resume needs the same source, episodes, config and model. Pass --overwrite to start afresh."
            )
        if not resume and not overwrite:
            raise OutputExistsError(
                f"An interrupted run exists in {stage}. Pass --resume to continue it or --overwrite to discard it."
            )
    else:
        if stage.exists():
            shutil.rmtree(stage)  # no state file: nothing committed yet, safe to restart
        episodes_dir.mkdir(parents=True)
        write_json(state_file, {"fingerprint": digest, "parts": {k: _digest(v) for k, v in fingerprint.items()}})

    encoders = _encoders(source)
    units = [(ep, j) for ep in source.episode_indices for j in range(num_twins)]
    records: dict[tuple[int, int], dict[str, Any]] = {}
    todo: dict[int, list[int]] = {}  # source episode -> its twins still to make (one decode per episode)
    for ep, j in units:
        name = twin_name(ep, j)
        done_dir, skipped = episodes_dir / name, episodes_dir / f"{name}.skipped.json"
        if done_dir.is_dir() and (done_dir / _EPISODE_PROVENANCE).is_file():
            records[ep, j] = json.loads((done_dir / _EPISODE_PROVENANCE).read_text())
        elif skipped.is_file():
            records[ep, j] = json.loads(skipped.read_text())
        else:
            shutil.rmtree(episodes_dir / f"{name}.partial", ignore_errors=True)
            todo.setdefault(ep, []).append(j)
    resumed = len(records)
    if resumed:
        logger.info("Resuming: %d twin(s) already done, %d to go.", resumed, len(units) - resumed)

    from tqdm import tqdm

    unit = "ep" if num_twins == 1 else "twin"
    bar = tqdm(total=len(units), initial=resumed, desc="augment", unit=unit, disable=not progress)
    frames_done, t_loop = 0, time.perf_counter()
    try:
        for ep, twins_todo in todo.items():
            episode = source.read_episode(ep)
            for j in twins_todo:
                name = twin_name(ep, j)
                twin = augment_episode(episode, j)
                if twin is None:
                    rec = {"source_episode": ep, "twin": j, "augmented": False}
                    rec["reason"] = "augment callback returned None"
                    write_json(episodes_dir / f"{name}.skipped.json", rec)
                else:
                    partial = episodes_dir / f"{name}.partial"
                    _write_twin(source, twin, partial, repo_id, encoders)
                    rec = to_plain(
                        {
                            "source_episode": ep,
                            "twin": j,
                            "augmented": True,
                            "length": len(twin),
                            "replaced_frames": twin.replaced_frames,
                            "info": twin.info,
                        }
                    )
                    write_json(partial / _EPISODE_PROVENANCE, rec)
                    os.replace(partial, episodes_dir / name)  # the commit point of this twin
                records[ep, j] = rec
                frames_done += len(episode)
                bar.update(1)
                bar.set_postfix(frames_per_s=f"{frames_done / max(time.perf_counter() - t_loop, 1e-9):.1f}")
                if on_episode_done is not None:
                    on_episode_done(ep, len(records))
    finally:
        bar.close()

    twins = [episodes_dir / twin_name(ep, j) for ep, j in units if records[ep, j].get("augmented")]
    final_dir = stage / "final"
    shutil.rmtree(final_dir, ignore_errors=True)  # a crash during assembly leaves only derivable files
    _assemble(source, twins, final_dir, repo_id, augmented_only, encoders[2])

    for name in copy_meta:
        src_file = source.root / "meta" / name
        if src_file.is_file():
            shutil.copy2(src_file, final_dir / "meta" / name)
    provenance = _provenance(source, fingerprint, digest, records, augmented_only, num_twins)
    write_json(final_dir / PROVENANCE, provenance)

    replaced = stage / "replaced"
    if out_root.exists():
        os.replace(out_root, replaced)
    os.replace(final_dir, out_root)
    shutil.rmtree(stage)
    result = _result(out_root, repo_id, provenance, resumed, time.perf_counter() - t0)
    logger.info(
        "Wrote %s: %d original + %d augmented episodes (%d skipped) in %.1f s.",
        out_root,
        result.num_original_episodes,
        result.num_augmented_episodes,
        len(result.skipped_source_episodes),
        result.seconds,
    )
    return result


def run_fingerprint(
    source: SourceDataset,
    repo_id: str,
    augmented_only: bool,
    config: Mapping[str, Any] | None,
    model: Mapping[str, Any] | None,
    num_twins: int = 1,
) -> dict[str, Any]:
    """What a run computes from: equal fingerprints, equal bytes (the resume check; merge-shards rebuilds it).

    ``num_twins`` enters only when it is not 1, so that a single-twin write keeps the fingerprint it had before
    twins existed. (``augment`` records its whole config, which now names ``num_twins``: a dataset it finished
    before then reads as "made with other inputs" to ``--resume``; it is complete as it is.)
    """
    parts = {
        "repo_id": repo_id,
        "source": source.describe(),
        "episodes": source.episode_indices,
        "augmented_only": augmented_only,
        "layout": source.layout.to_dict(),
        "config": dict(config or {}),
        "model": dict(model or {}),
    }
    if num_twins != 1:
        parts["num_twins"] = num_twins
    return to_plain(parts)


def _provenance(
    source: SourceDataset,
    fingerprint: dict[str, Any],
    digest: str,
    records: Mapping[tuple[int, int], dict[str, Any]],
    augmented_only: bool,
    num_twins: int = 1,
) -> dict[str, Any]:
    """The ``meta/dcoda.json`` document: inputs, counts, and per output episode where it came from.

    ``records`` maps (source episode, twin) to that twin's record; output episodes follow the run order
    (originals, then each source episode's twins in twin order).
    """
    from importlib.metadata import PackageNotFoundError, version

    try:
        generator = f"lerobot-dcoda {version('lerobot-dcoda')}"
    except PackageNotFoundError:  # pragma: no cover - running from a source tree without install
        generator = "lerobot-dcoda"
    episodes: list[dict[str, Any]] = []
    if not augmented_only:
        episodes = [
            {"episode_index": i, "augmented": False, "source_episode": i} for i in range(source.meta.total_episodes)
        ]
    skipped, skipped_twins = [], []
    for ep in source.episode_indices:
        made = 0
        for j in range(num_twins):
            rec = records[ep, j]
            if rec.get("augmented"):
                episodes.append({"episode_index": len(episodes), **rec, "twin": j})
                made += 1
            else:
                skipped_twins.append({"source_episode": ep, "twin": j, "reason": rec.get("reason")})
        if not made:
            skipped.append(ep)
    twins = [e for e in episodes if e["augmented"]]
    return {
        "format": PROVENANCE_FORMAT,
        "generator": generator,
        "fingerprint": digest,
        "config": fingerprint["config"],
        "model": fingerprint["model"],
        "source": fingerprint["source"],
        "augmented_source_episodes": list(source.episode_indices),
        "augmented_only": augmented_only,
        "layout": fingerprint["layout"],
        "counts": {
            "original_episodes": len(episodes) - len(twins),
            "augmented_episodes": len(twins),
            "replaced_frames": sum(len(e["replaced_frames"]) for e in twins),
            "twins_per_episode": num_twins,
        },
        "skipped_source_episodes": skipped,
        "skipped": skipped_twins,
        "episodes": episodes,
    }


def _result(root: Path, repo_id: str, prov: dict[str, Any], resumed: int, seconds: float) -> WriteResult:
    counts = prov["counts"]
    return WriteResult(
        root=root,
        repo_id=repo_id,
        num_original_episodes=counts["original_episodes"],
        num_augmented_episodes=counts["augmented_episodes"],
        skipped_source_episodes=list(prov["skipped_source_episodes"]),
        resumed_episodes=resumed,
        seconds=seconds,
        provenance=prov,
    )
