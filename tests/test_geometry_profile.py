"""Robot profiles: the bundled sim profile matches the simulator; lookup and bad files fail clearly."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from geometry_helpers import env

from lerobot_dcoda.robots.kinematics import BimanualKinematics
from lerobot_dcoda.robots.profile import (
    PROFILE_DIR,
    ProfileError,
    bundled_profiles,
    load_profile,
    profile_for_robot_type,
    profile_from_rig_description,
    profiles_equal,
)

SIM = "dcoda_bimanual_ur5e"


def _sim_dict() -> dict:
    return json.loads((PROFILE_DIR / f"{SIM}.json").read_text())


def test_bundled_sim_profile_equals_measured_rig() -> None:
    """Regenerate with `python tools/make_sim_profile.py` when this fails after a rig change."""
    bundled = load_profile(SIM)
    measured = profile_from_rig_description(env().rig_description(), description=bundled.description)
    assert profiles_equal(bundled, measured, atol=1e-9) == []


def test_lookup_by_name_robot_type_and_file(tmp_path: Path) -> None:
    assert SIM in bundled_profiles()
    assert load_profile(SIM).name == SIM
    assert profile_for_robot_type(SIM).name == SIM
    copy = tmp_path / "mine.json"
    copy.write_text(json.dumps(_sim_dict()))
    assert profile_for_robot_type("something_else", override=copy).name == SIM
    assert load_profile(str(copy)).source == str(copy)


def test_yaml_profile(tmp_path: Path) -> None:
    import yaml  # PyYAML comes with draccus

    f = tmp_path / "rig.yaml"
    f.write_text(yaml.safe_dump(_sim_dict()))
    assert load_profile(f).arm("left").state_indices == [0, 1, 2, 3, 4, 5]


def test_unknown_robot_says_how_to_write_a_profile() -> None:
    with pytest.raises(ProfileError) as e:
        profile_for_robot_type("aloha_but_not_here")
    msg = str(e.value)
    assert "aloha_but_not_here" in msg and SIM in msg and "robot_types" in msg and ".json" in msg
    with pytest.raises(ProfileError, match="no robot_type"):
        profile_for_robot_type(None)
    with pytest.raises(ProfileError, match="does not exist"):
        load_profile("/nonexistent/rig.json")


def _write(tmp_path: Path, data: dict) -> Path:
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(data))
    return f


@pytest.mark.parametrize(
    ("edit", "msg"),
    [
        (lambda d: d.pop("arms"), "missing required field 'arms'"),
        (lambda d: d["arms"][0].pop("flange_frame"), "flange_frame"),
        (lambda d: d["arms"][0].update(flange_fram="x"), "unknown field"),
        (lambda d: d["arms"][0].update(state_indices=[0, 1, 2]), "state_indices has 3 entries"),
        (lambda d: d["arms"][1].update(state_indices=[0, 1, 2, 3, 4, 5]), "claimed by both"),
        (lambda d: d["arms"][0].update(state_indices=[0, 1, 2, 3, 4, 99]), "out of range"),
        (lambda d: d["arms"][0].update(base_pose=[[1, 0, 0], [0, 1, 0], [0, 0, 1]]), "shape"),
        (lambda d: d["arms"][0]["wrist_camera"]["intrinsics"].pop("fx"), "intrinsics lacks"),
        (lambda d: d.update(action_mode="end_effector"), "action_mode"),
    ],
)
def test_malformed_profiles_name_the_problem(tmp_path: Path, edit, msg: str) -> None:
    d = _sim_dict()
    edit(d)
    with pytest.raises(ProfileError, match=msg):
        load_profile(_write(tmp_path, d))


def test_missing_joints_and_model_errors(tmp_path: Path) -> None:
    d = _sim_dict()
    d["arms"][0]["joint_names"][2] = "knee_joint"
    with pytest.raises(ProfileError, match="missing from the model: \\['knee_joint'\\]"):
        BimanualKinematics(load_profile(_write(tmp_path, d)))
    d = _sim_dict()
    d["arms"][0]["kinematic_model"] = "models/nowhere.xml"
    with pytest.raises(ProfileError, match="does not exist"):
        BimanualKinematics(load_profile(_write(tmp_path, d)))
    d = _sim_dict()
    d["arms"][0]["kinematic_model"] = "no_such_package_xyz:robot.xml"
    with pytest.raises(ProfileError, match="not installed"):
        BimanualKinematics(load_profile(_write(tmp_path, d)))
    d = _sim_dict()
    d["arms"][0]["flange_frame"] = "no_such_site"
    with pytest.raises(ProfileError, match="flange"):
        BimanualKinematics(load_profile(_write(tmp_path, d)))
