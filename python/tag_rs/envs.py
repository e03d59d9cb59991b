"""Gymnasium envs around the Rust environments of tag-envs.

``SparseReachEnv`` is the paper's sparse-reach task (Section V-A) as the tables use it: an L × L arena, the agent
steps up to length 1 toward a target and gets 100 on reaching it (within 1), minus 0.5 × the step length on every
step, with a time limit of 2L steps. Observations are (target, agent) / L by default. Its observations and
rewards are the Rust env's, bit for bit, for the same seed and actions.

``DelayedReward`` wraps any Gymnasium env with the delayed-MuJoCo rule (the reward of every step is held and paid
on every h-th step and on the episode's last); the rule runs in Rust (``tag_envs::DelayedReward``).
"""

from __future__ import annotations

from typing import Any, Optional

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ._tag_rs import RustEnv, delayed_mujoco_tasks

SPARSE_REACH_ID = "tag_rs/SparseReach-v0"
SPARSE_REACH_FIXED_ID = "tag_rs/SparseReachFixed-v0"


class SparseReachEnv(gym.Env):
    """Sparse-reach of size ``size`` (L). ``fixed_target``: the target at the centre (L/2, L/2) in every episode
    instead of drawn uniformly. ``observation``: "unit" ((target, agent) / L, the default) or "arena" (arena
    units). ``time_limit_factor``: the time limit in multiples of L (2). ``reach_radius``: 1 by default."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        size: int = 10,
        fixed_target: bool = False,
        observation: str = "unit",
        time_limit_factor: int = 2,
        reach_radius: float = 1.0,
        render_mode: Optional[str] = None,
    ):
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r}: SparseReachEnv does not render; pass None")
        options = {
            "observation": observation,
            "time_limit_factor": int(time_limit_factor),
            "reach_radius": float(reach_radius),
        }
        self._env = RustEnv.sparse_reach(int(size), bool(fixed_target), options)
        lo, hi = self._env.observation_bounds
        self.observation_space = spaces.Box(lo, hi, dtype=np.float64)
        lo, hi = self._env.action_bounds
        self.action_space = spaces.Box(lo, hi, dtype=np.float64)
        self.size = int(size)

    @property
    def max_episode_steps(self) -> Optional[int]:
        return self._env.max_episode_steps

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        # The Rust env keeps its own RNG: a seed re-seeds it, no seed continues its stream.
        obs, info = self._env.reset(seed, options)
        return obs, info

    def step(self, action: Any):
        return self._env.step(np.asarray(action, dtype=np.float64))


class DelayedReward(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """The delayed-reward rule of the delayed MuJoCo tasks (the paper: Hopper h = 25, Walker2d 20, HalfCheetah
    10): each step's reward is held and paid on every ``interval``-th step of the episode and on its last step;
    the other steps pay 0. ``info["dense_reward"]`` is the step's own reward."""

    def __init__(self, env: gym.Env, interval: int):
        gym.utils.RecordConstructorArgs.__init__(self, interval=interval)
        gym.Wrapper.__init__(self, env)
        self._rust = RustEnv.delayed(env, int(interval))
        self.interval = int(interval)

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        return self._rust.reset(seed, options)

    def step(self, action: Any):
        return self._rust.step(np.asarray(action, dtype=np.float64))


def make_delayed(env_id: str, interval: int, **kwargs) -> gym.Env:
    """``DelayedReward(gymnasium.make(env_id, **kwargs), interval)``: a delayed MuJoCo task (needs Gymnasium's
    MuJoCo envs: ``pip install "gymnasium[mujoco]"``)."""
    return DelayedReward(gym.make(env_id, **kwargs), interval)


def register_envs() -> None:
    """Registers (idempotent):

    - ``tag_rs/SparseReach-v0`` and ``tag_rs/SparseReachFixed-v0``: sparse-reach with a random target and with
      the target at the centre (``size=L``; the env ends its own episodes at 2L steps, so no Gymnasium TimeLimit
      is added);
    - ``tag_rs/DelayedHopper-v5``, ``tag_rs/DelayedWalker2d-v5``, ``tag_rs/DelayedHalfCheetah-v5``: Gymnasium's
      v5 robots with the paper's reward delays (25, 20, 10 steps; Table IV), ``interval=h`` to change it.
    """
    for env_id, fixed in ((SPARSE_REACH_ID, False), (SPARSE_REACH_FIXED_ID, True)):
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=SparseReachEnv, kwargs={"fixed_target": fixed})
    for robot_id, h in delayed_mujoco_tasks():
        env_id = f"tag_rs/Delayed{robot_id}"
        if env_id not in gym.registry:
            # The inner env keeps its own 1000-step TimeLimit; this registration adds none.
            gym.register(id=env_id, entry_point=make_delayed, kwargs={"env_id": robot_id, "interval": h})
