"""``DcodaEnvConfig``: the gym_dcoda simulator as a LeRobot ``EnvConfig`` (type ``dcoda``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial

import gymnasium as gym
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE

# The same names as gym_dcoda.base_env.CAMERAS (tests/test_env.py checks): not imported from there because
# importing gym_dcoda loads MuJoCo, and this module is imported whenever LeRobot parses an env config.
CAMERAS = ("left_wrist", "right_wrist", "front")


def _make_one(gym_id: str, kwargs: dict) -> gym.Env:
    """Module-level (picklable) factory: vector-env workers start fresh and must import gym_dcoda."""
    import gym_dcoda  # noqa: F401  (registers the gym ids in this process)

    return gym.make(gym_id, disable_env_checker=True, **kwargs)


def _camel(task: str) -> str:
    return "".join(p.capitalize() for p in task.split("_")) + "-v0"


@EnvConfig.register_subclass("dcoda")
@dataclass
class DcodaEnvConfig(EnvConfig):
    # snake_case task name, e.g. coordinated_lift_ball (`lerobot-dcoda info --tasks` lists them)
    task: str | None = "coordinated_lift_ball"
    fps: int = 10
    # None: the task's own limit (gym registration)
    episode_length: int | None = None
    wrist_size: int = 128
    # >0: render the wrists at this size and area-downscale to wrist_size, as a dataset recorded at this
    # size and downscaled for a small policy was made (a native small render differs: ~27 dB PSNR)
    wrist_render_size: int = 0
    # 0: no front camera (wrist-camera policies do not read it; evaluation renders ~40% less)
    front_size: int = 128
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(
        default_factory=lambda: {
            ACTION: ACTION,
            "agent_pos": OBS_STATE,
            **{f"pixels/{c}": f"{OBS_IMAGES}.{c}" for c in CAMERAS},
        }
    )

    def __post_init__(self) -> None:
        if self.front_size == 0:
            self.features_map.pop("pixels/front", None)
        if not self.features:
            self.features = {
                ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(14,)),
                "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(14,)),
            }
            for c in CAMERAS:
                size = self.front_size if c == "front" else self.wrist_size
                if size == 0:
                    continue
                self.features[f"pixels/{c}"] = PolicyFeature(type=FeatureType.VISUAL, shape=(size, size, 3))

    @property
    def gym_id(self) -> str:
        # LeRobot's default is f"gym_{type}/{task}"; our gym ids are CamelCase (gym_dcoda/CoordinatedLiftBall-v0).
        return f"{self.package_name}/{_camel(self.task or '')}"

    @property
    def gym_kwargs(self) -> dict:
        kwargs: dict = {"wrist_size": self.wrist_size, "front_size": self.front_size}
        if self.wrist_render_size:
            kwargs["wrist_render_size"] = self.wrist_render_size
        if self.episode_length is not None:
            kwargs["max_episode_steps"] = self.episode_length
        return kwargs

    def create_envs(self, n_envs: int, use_async_envs: bool = False) -> dict[str, dict[int, gym.vector.VectorEnv]]:
        """Like ``EnvConfig.create_envs``, but each (possibly forkserver) worker imports gym_dcoda itself."""
        import gym_dcoda

        gym_dcoda.get_task(self.task or "")  # unknown task -> error listing the tasks
        fns = [partial(_make_one, self.gym_id, self.gym_kwargs) for _ in range(n_envs)]
        if use_async_envs and n_envs > 1:
            vec = gym.vector.AsyncVectorEnv(
                fns, context="forkserver", autoreset_mode=gym.vector.AutoresetMode.SAME_STEP
            )
        else:
            vec = gym.vector.SyncVectorEnv(fns, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
        return {self.type: {0: vec}}
