"""Hub push: real code, exercised without the network (tests run offline, so the upload itself cannot run here).

What can be checked offline is checked: the card LeRobot would upload (tags, description, citation)
and the two honest failures (offline / no credentials) that leave the local dataset intact.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from lerobot_dcoda.configs import AugmentConfig
from lerobot_dcoda.dataset.hub import CITATION, TAGS, HubPushError, card_description, push_dataset
from lerobot_dcoda.dataset.writer import read_provenance
from lerobot_dcoda.transform import DCodaTransform


def _tree_hash(root: Path) -> str:
    return hashlib.sha256(b"".join(p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file())).hexdigest()


@pytest.fixture(scope="module")
def identity_output(lift_ball_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("hub") / "out"
    cfg = AugmentConfig(
        repo_id=lift_ball_dataset.repo_id, root=lift_ball_dataset.root, output_root=str(out),
        output_repo_id="me/lift_ball_dcoda", synthesizer="identity", episodes=[0],
    )  # fmt: skip
    DCodaTransform(cfg).run()
    return out


def test_card_explains_the_augmentation(identity_output):
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.datasets.utils import create_lerobot_dataset_card

    prov = read_provenance(identity_output)
    text = card_description(prov)
    assert "D-CODA" in text and "identity" in text and "replaced_frames" in text
    meta = LeRobotDatasetMetadata("me/lift_ball_dcoda", root=identity_output)
    card = create_lerobot_dataset_card(
        tags=TAGS[1:], dataset_info=meta.info, repo_id="me/lift_ball_dcoda", dataset_description=text,
        citation_bibtex=CITATION,
    )  # fmt: skip
    assert "dcoda" in card.data.tags and "LeRobot" in card.data.tags
    assert "Liu, I-Chun Arthur" in str(card) and "E' = C·T·C⁻¹·E" in str(card)


def test_push_offline_fails_clearly_and_keeps_the_dataset(identity_output, monkeypatch):
    before = _tree_hash(identity_output)
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    with pytest.raises(HubPushError, match="HF_HUB_OFFLINE"):
        push_dataset(identity_output, "me/lift_ball_dcoda")
    assert _tree_hash(identity_output) == before


def test_push_without_credentials_fails_clearly(identity_output, monkeypatch, tmp_path):
    monkeypatch.setenv("HF_HUB_OFFLINE", "0")
    monkeypatch.setenv("HF_HOME", str(tmp_path / "hf"))  # no stored token there
    monkeypatch.delenv("HF_TOKEN", raising=False)
    import huggingface_hub.constants as c

    monkeypatch.setattr(c, "HF_TOKEN_PATH", str(tmp_path / "hf" / "token"))
    monkeypatch.setattr(c, "HF_STORED_TOKENS_PATH", str(tmp_path / "hf" / "stored_tokens"))
    with pytest.raises(HubPushError, match="hf auth login"):
        push_dataset(identity_output, "me/lift_ball_dcoda")
