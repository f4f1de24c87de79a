"""Perturbation sampling: bounds, the shared contact-rich translation, constraints, reproducibility."""

from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_helpers import ARMS, expert_episode, kin

from lerobot_dcoda.perturb.config import ROTATION_BOUNDS, PerturbConfig
from lerobot_dcoda.perturb.relabel import relabel_end_effector
from lerobot_dcoda.perturb.sampling import PerturbationSampler, frame_rng
from lerobot_dcoda.robots.poses import inverse, rotation_angle


def _contact_states(n: int = 8) -> np.ndarray:
    ep = expert_episode(0)
    rows = np.flatnonzero(ep["contact"].any(axis=1))
    assert len(rows) >= n
    return ep["state"][rows[:: max(1, len(rows) // n)][:n]].astype(np.float64)


def test_rotation_bound_presets() -> None:
    assert ROTATION_BOUNDS["paper"] == pytest.approx(0.5)  # +-28.7 deg as the paper's appendix states
    assert ROTATION_BOUNDS["code"] == pytest.approx(math.radians(0.5))  # the reference implementation
    assert PerturbConfig().rotation_bound_rad() == ROTATION_BOUNDS["code"]
    assert PerturbConfig(rotation_bound="0.2").rotation_bound_rad() == pytest.approx(0.2)
    with pytest.raises(ValueError, match="rotation_bound"):
        PerturbConfig(rotation_bound="lots").validate()
    with pytest.raises(ValueError, match="min_translation"):
        PerturbConfig(min_translation=0.03).validate()
    with pytest.raises(ValueError, match="replace_every"):
        PerturbConfig(replace_every=0).validate()


@pytest.mark.parametrize("preset", ["paper", "code"])
def test_contactless_bounds(preset: str) -> None:
    cfg = PerturbConfig(rotation_bound=preset)
    s = PerturbationSampler(kin(), cfg)
    rng = np.random.default_rng(0)
    ts = np.array([s.contactless(rng).transforms[a] for _ in range(300) for a in ARMS])
    mag = np.linalg.norm(ts[:, :3, 3], axis=1)
    assert mag.min() >= cfg.min_translation and mag.max() <= cfg.max_translation
    bound = cfg.rotation_bound_rad()
    # per-axis Euler bound b -> total angle at most sqrt(3) b (and it does use the range)
    ang = rotation_angle(ts[:, :3, :3])
    assert ang.max() <= math.sqrt(3) * bound + 1e-9 and ang.max() > 0.8 * bound
    d = ts[:, :3, 3] / mag[:, None]
    assert np.abs(d.mean(0)).max() < 0.1


def test_contact_rich_shares_one_translation_and_keeps_the_grasp() -> None:
    k = kin()
    cfg = PerturbConfig()
    s = PerturbationSampler(k, cfg)
    for i, state in enumerate(_contact_states()):
        p = s.contact_rich(state, frame_rng(0, 0, i))
        assert p.feasible, p.reason
        ee = k.end_effector_poses(state)
        cams = k.camera_poses(state)
        new = {a: relabel_end_effector(cams[a][0], p.transforms[a], ee[a][0]) for a in ARMS}
        # identity rotation, the same world translation for both arms
        for a in ARMS:
            assert rotation_angle(p.transforms[a][:3, :3]) < 1e-9
            np.testing.assert_allclose(new[a][:3, 3] - ee[a][0, :3, 3], p.world_translation, atol=1e-12)
            np.testing.assert_allclose(new[a][:3, :3], ee[a][0, :3, :3], atol=1e-12)
        # end-effector distance and relative pose are unchanged
        d0 = np.linalg.norm(ee["left"][0, :3, 3] - ee["right"][0, :3, 3])
        d1 = np.linalg.norm(new["left"][:3, 3] - new["right"][:3, 3])
        assert d1 == pytest.approx(d0, abs=1e-12)
        np.testing.assert_allclose(
            inverse(new["left"]) @ new["right"], inverse(ee["left"][0]) @ ee["right"][0], atol=1e-12
        )
        # the paper's constraints hold
        mag = np.linalg.norm(p.world_translation)
        assert cfg.min_translation <= mag <= cfg.max_translation
        assert min(new[a][2, 3] for a in ARMS) >= k.profile.table_height + cfg.table_clearance
        assert all(v == 0.0 for v in p.violations.values())
        ik = k.ik({a: new[a][None] for a in ARMS}, state)
        assert all(r.success[0] for r in ik.values())


def test_contact_rich_is_reproducible_under_a_seed() -> None:
    s = PerturbationSampler(kin(), PerturbConfig())
    state = _contact_states(2)[1]
    a = s.contact_rich(state, frame_rng(7, 3, 11))
    b = s.contact_rich(state, frame_rng(7, 3, 11))
    c = s.contact_rich(state, frame_rng(8, 3, 11))
    np.testing.assert_array_equal(a.world_translation, b.world_translation)
    assert not np.allclose(a.world_translation, c.world_translation)
    x = s.contactless(frame_rng(1, 0, 0)).transforms["left"]
    np.testing.assert_array_equal(x, s.contactless(frame_rng(1, 0, 0)).transforms["left"])


def test_infeasible_contact_rich_state_is_reported() -> None:
    state = _contact_states(1)[0]
    # demand 1 m of table clearance: no 2 cm translation can satisfy it
    s = PerturbationSampler(kin(), PerturbConfig(table_clearance=1.0, anneal_maxiter=5, anneal_rounds=1))
    p = s.contact_rich(state, frame_rng(0, 0, 0))
    assert not p.feasible
    assert "table_clearance" in p.reason
    assert all(np.allclose(t, np.eye(4)) for t in p.transforms.values())
    # end effectors closer than d_eff: the shared translation cannot fix that either
    s = PerturbationSampler(kin(), PerturbConfig(min_ee_distance=5.0, anneal_maxiter=5, anneal_rounds=1))
    p = s.contact_rich(state, frame_rng(0, 0, 0))
    assert not p.feasible and "ee_distance" in p.reason


def test_ik_constraint_binds_through_joint_limits(tmp_path) -> None:
    """With the left arm's joints pinned by tight limits no translation is IK-valid: reported as 'ik'."""
    import json

    from lerobot_dcoda.robots.kinematics import BimanualKinematics
    from lerobot_dcoda.robots.profile import PROFILE_DIR, load_profile

    state = _contact_states(1)[0]
    d = json.loads((PROFILE_DIR / "dcoda_bimanual_ur5e.json").read_text())
    d["arms"][0]["joint_limits"] = [[float(q) - 1e-3, float(q) + 1e-3] for q in state[:6]]
    f = tmp_path / "pinned.json"
    f.write_text(json.dumps(d))
    k = BimanualKinematics(load_profile(f))
    s = PerturbationSampler(k, PerturbConfig(anneal_maxiter=5, anneal_rounds=2))
    prob = s.problem(state)
    v = prob.violations(np.random.default_rng(0).uniform(-1, 1, (64, 3)))
    assert (v["ik"] > 0).all()
    p = s.contact_rich(state, frame_rng(0, 0, 0))
    assert not p.feasible and "ik" in p.reason


def test_a_point_failing_the_full_ik_check_is_made_tabu_and_the_search_repeats(monkeypatch) -> None:
    s = PerturbationSampler(kin(), PerturbConfig())
    real = s._verify
    calls: list[np.ndarray] = []

    def flaky(prob, c, delta):
        calls.append(np.array(c))
        if len(calls) == 1:
            return False, {k: 0.0 for k in ("min_translation", "max_translation", "table_clearance", "ee_distance")}
        assert prob.tabu and np.allclose(prob.tabu[0], calls[0])
        return real(prob, c, delta)

    monkeypatch.setattr(s, "_verify", flaky)
    p = s.contact_rich(_contact_states(1)[0], frame_rng(0, 0, 0))
    assert p.feasible and p.rounds == 2 and len(calls) == 2
