"""Push an augmented dataset to the Hugging Face Hub with a card that explains the augmentation.

Why a wrapper around ``LeRobotDataset.push_to_hub``: the card must say how the data was made
(method, config, counts, citation) and carry the ``dcoda`` tag; and a push without credentials
or network must fail with one clear sentence while the local dataset stays exactly as written.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from .writer import read_provenance

PROJECT_URL = "https://dcodaaug.github.io/D-CODA/"
TAGS = ["LeRobot", "dcoda", "data-augmentation", "bimanual"]
CITATION = """@inproceedings{liu2025dcoda,
  title     = {D-CODA: Diffusion for Coordinated Dual-Arm Data Augmentation},
  author    = {Liu, I-Chun Arthur and Chen, Jason and Sukhatme, Gaurav S. and Seita, Daniel},
  booktitle = {Conference on Robot Learning (CoRL)},
  year      = {2025}
}"""


class HubPushError(RuntimeError):
    pass


def card_description(prov: dict[str, Any]) -> str:
    """The card's description: what D-CODA did to which source, with the counts and the config."""
    cfg = prov.get("config", {}).get("augment", {})
    counts = prov.get("counts", {})
    src = prov.get("source", {})
    return "\n".join(
        [
            "Bimanual demonstrations augmented with **D-CODA** (Diffusion for COordinated Dual-arm data "
            f"Augmentation, [project]({PROJECT_URL})) by [lerobot-dcoda](https://github.com/): new wrist-camera "
            "views for both arms at perturbed camera poses, with joint actions relabelled by inverse kinematics "
            "(E' = C·T·C⁻¹·E); contact-rich states share one perturbation for both arms (dual annealing under "
            "table / end-effector-distance / IK constraints), and every k-th state of each source episode is "
            "replaced by its augmented twin.",
            "",
            f"- **Source dataset:** `{src.get('repo_id')}`",
            f"- **Synthesizer:** `{cfg.get('synthesizer')}`, model `{cfg.get('model')}`",
            f"- **k:** {cfg.get('k')}, **seed:** {cfg.get('seed')}, **contact method:** `{cfg.get('contact_method')}`",
            f"- **Counts:** {json.dumps(counts)}",
            "",
            "Per-frame provenance (perturbation per arm, contact flag, source episode) is in `meta/dcoda.json`.",
        ]
    )


def push_dataset(root: str | Path, repo_id: str, private: bool = False) -> None:
    """Upload ``root`` as ``repo_id``; on any failure the local dataset is untouched and the error says why."""
    from huggingface_hub import get_token
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = Path(root)
    if os.environ.get("HF_HUB_OFFLINE", "0") not in ("0", "", "false", "False"):
        raise HubPushError(
            f"cannot push {repo_id}: HF_HUB_OFFLINE is set. Unset it (and log in with `hf auth login`) to push; "
            f"the dataset is complete at {root}."
        )
    if get_token() is None:
        raise HubPushError(
            f"cannot push {repo_id}: no Hugging Face credentials. Run `hf auth login` or set HF_TOKEN, then "
            f"push again; the dataset is complete at {root}."
        )
    prov = read_provenance(root)
    ds = LeRobotDataset(repo_id, root=root)
    try:
        ds.push_to_hub(
            tags=TAGS[1:], private=private, dataset_description=card_description(prov), url=PROJECT_URL,
            paper="D-CODA: Diffusion for Coordinated Dual-Arm Data Augmentation (CoRL 2025)", citation_bibtex=CITATION,
        )  # fmt: skip
    except Exception as err:  # network / auth / permission errors come in many types
        raise HubPushError(
            f"pushing {repo_id} failed ({type(err).__name__}: {err}); the dataset is intact at {root}."
        ) from err
