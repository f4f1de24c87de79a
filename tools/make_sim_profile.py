"""Regenerate ``lerobot_dcoda/robots/profiles/dcoda_bimanual_ur5e.json`` from the simulator's measured rig.

Run after changing ``envs/gym_dcoda/rig.py`` or the scene: ``python tools/make_sim_profile.py``.
``tests/test_geometry_profile.py`` fails while the bundled file and the simulator disagree.
"""

from __future__ import annotations

from lerobot_dcoda.robots.profile import PROFILE_DIR, profile_from_rig_description

DESCRIPTION = (
    "The gym_dcoda simulator's rig: two Menagerie UR5e arms with Robotiq 2F-85 grippers facing each other "
    "across the table, a wrist camera on each gripper (measured from the compiled MuJoCo model)."
)


def main() -> None:
    import gym_dcoda

    env = gym_dcoda.make_env("coordinated_lift_ball", render_images=False)
    prof = profile_from_rig_description(env.rig_description(), description=DESCRIPTION)
    out = PROFILE_DIR / f"{prof.name}.json"
    prof.save(out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
