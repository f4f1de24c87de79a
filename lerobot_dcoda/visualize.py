"""Pictures of an augmented dataset: original vs augmented wrist pairs, and the state-coverage plot.

The coverage plot is the paper's Fig. (isometric view of original and augmented camera positions):
blue dots are the source wrist-camera positions, maroon / yellow the augmented ones of the left /
right arm, from FK of ``observation.state`` through the robot profile.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

ORIG = (0.592, 0.796, 0.843)  # the paper's figure colours
AUG = {"left": (0.776, 0.184, 0.353), "right": (0.961, 0.749, 0.353)}


def _label(img: np.ndarray, text: str) -> np.ndarray:
    out = img.copy()
    cv2.putText(out, text, (3, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def pair_sheet(orig: dict, aug: dict, replaced: list[dict], max_rows: int = 8) -> np.ndarray:
    """Rows of [left original | left augmented | right original | right augmented] at replaced frames."""
    rows = []
    for r in replaced[:max_rows]:
        t = r["frame_index"]
        tag = f"t={t}{' contact' if r.get('contact') else ''}"
        cells = [_label(orig["left"][t], tag), aug["left"][t], orig["right"][t], aug["right"][t]]
        rows.append(np.concatenate(cells, axis=1))
    return np.concatenate(rows, axis=0)


def coverage_plot(orig_pos: dict[str, np.ndarray], aug_pos: dict[str, np.ndarray], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    for arm in orig_pos:
        p = orig_pos[arm]
        ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=4, color=ORIG, label="original" if arm == "left" else None)
        q = aug_pos[arm]
        ax.scatter(q[:, 0], q[:, 1], q[:, 2], s=8, color=AUG[arm], label=f"augmented ({arm})")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.view_init(elev=30, azim=-60)
    ax.legend(loc="upper left", fontsize=7)
    ax.set_title("Wrist-camera positions: original vs D-CODA augmented")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def visualize(repo_id: str, root: str | None, output_dir: str, max_episodes: int = 3) -> list[Path]:
    from .dataset.reader import open_source
    from .dataset.writer import read_provenance
    from .robots.kinematics import BimanualKinematics
    from .robots.profile import profile_for_robot_type

    out_ds = open_source(repo_id, root)
    prov = read_provenance(out_ds.root)
    src_info = prov["source"]
    originals = {e["source_episode"]: e["episode_index"] for e in prov["episodes"] if not e["augmented"]}
    src_ds = None if originals else open_source(src_info["repo_id"], src_info.get("root"))
    profile = profile_for_robot_type(out_ds.robot_type)
    kin = BimanualKinematics(profile)
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    orig_pos: dict[str, list] = {"left": [], "right": []}
    aug_pos: dict[str, list] = {"left": [], "right": []}
    twins = [e for e in prov["episodes"] if e["augmented"]]
    for k, twin in enumerate(twins):
        s = twin["source_episode"]
        a_ep = out_ds.read_episode(twin["episode_index"])
        o_ep = out_ds.read_episode(originals[s]) if s in originals else src_ds.read_episode(s)
        rows = np.array([r["frame_index"] for r in twin["replaced_frames"]], dtype=int)
        if not len(rows):
            continue
        po = kin.poses(np.asarray(o_ep.state, np.float64)[rows], ("camera",))
        pa = kin.poses(np.asarray(a_ep.state, np.float64)[rows], ("camera",))
        for arm in ("left", "right"):
            orig_pos[arm].append(po[arm]["camera"][:, :3, 3])
            aug_pos[arm].append(pa[arm]["camera"][:, :3, 3])
        if k < max_episodes:
            sheet = pair_sheet(
                {"left": o_ep.left_rgb, "right": o_ep.right_rgb},
                {"left": a_ep.left_rgb, "right": a_ep.right_rgb},
                twin["replaced_frames"],
            )
            j = int(twin.get("twin", 0))  # an episode's further twins get sheets of their own
            path = out / (f"pairs_episode_{s:04d}.png" if j == 0 else f"pairs_episode_{s:04d}_twin{j:02d}.png")
            cv2.imwrite(str(path), sheet[..., ::-1])
            written.append(path)
    if twins:
        path = out / "state_coverage.png"
        coverage_plot(
            {a: np.concatenate(v) for a, v in orig_pos.items() if v},
            {a: np.concatenate(v) for a, v in aug_pos.items() if v},
            path,
        )
        written.append(path)
    return written
