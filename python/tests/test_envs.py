import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import tag_rs
from tag_rs.envs import DelayedReward, SparseReachEnv


@pytest.mark.parametrize("env_id", ["tag_rs/SparseReach-v0", "tag_rs/SparseReachFixed-v0"])
def test_registered_envs_pass_gymnasiums_checker(env_id):
    env = gym.make(env_id, size=30)
    check_env(env.unwrapped)
    assert env.unwrapped.max_episode_steps == 60


def test_trajectory_equals_the_rust_env(rust_fixtures):
    f = rust_fixtures["sparse_reach"]
    env = SparseReachEnv(size=f["size"])
    obs, _ = env.reset(seed=f["seed"])
    assert obs.tolist() == f["obs"][0]
    for t, a in enumerate(f["actions"]):
        obs, r, term, trunc, _ = env.step(a)
        assert (r, term, trunc) == (f["rewards"][t], f["terminated"][t], f["truncated"][t])
        if term or trunc:
            obs, _ = env.reset()
        assert obs.tolist() == f["obs"][t + 1]


def test_bad_env_inputs_raise_value_error():
    with pytest.raises(ValueError, match="size"):
        SparseReachEnv(size=1)
    # A negative or huge count is a ValueError naming the argument, not PyO3's OverflowError.
    for size in (-3, 2**70):
        with pytest.raises(ValueError, match="size = .*out of range"):
            SparseReachEnv(size=size)
    with pytest.raises(ValueError, match="observation"):
        SparseReachEnv(observation="pixels")
    env = SparseReachEnv(size=10)
    with pytest.raises(ValueError, match="reset"):
        env.step([0.0, 0.0])
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action: expected length 2"):
        env.step([0.0])
    with pytest.raises(ValueError, match="action: element 1"):
        env.step([0.0, np.nan])


def test_delayed_reward_holds_and_pays_every_h_steps():
    h = 7
    inner = gym.make("Pendulum-v1")
    env = DelayedReward(gym.make("Pendulum-v1"), h)
    obs, _ = env.reset(seed=5)
    ref_obs, _ = inner.reset(seed=5)
    assert np.array_equal(obs, ref_obs)
    rng = np.random.default_rng(0)
    held, paid, dense_total = 0.0, 0.0, 0.0
    for t in range(1, 201):
        a = rng.uniform(-2, 2, size=1)
        obs, r, term, trunc, info = env.step(a)
        ref_obs, ref_r, *_ = inner.step(a)
        assert np.array_equal(obs, ref_obs) and info["dense_reward"] == ref_r
        held += ref_r
        dense_total += ref_r
        if t % h == 0 or term or trunc:
            assert r == pytest.approx(held, abs=1e-9)
            held = 0.0
        else:
            assert r == 0.0
        paid += r
        if term or trunc:
            break
    assert trunc and paid == pytest.approx(dense_total, abs=1e-9)


def test_delayed_reward_rejects_h_0_and_passes_the_checker():
    with pytest.raises(ValueError, match="interval"):
        DelayedReward(gym.make("Pendulum-v1"), 0)
    with pytest.raises(ValueError, match="interval = -1: out of range"):
        DelayedReward(gym.make("Pendulum-v1"), -1)
    check_env(DelayedReward(gym.make("Pendulum-v1").unwrapped, 5), skip_render_check=True)


def test_python_exceptions_of_the_inner_env_reach_the_caller():
    class Broken(gym.Env):
        observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float64)
        action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float64)

        def reset(self, *, seed=None, options=None):
            return np.zeros(2), {}

        def step(self, action):
            raise RuntimeError("the simulator broke")

    env = DelayedReward(Broken(), 3)
    env.reset()
    with pytest.raises(RuntimeError, match="the simulator broke"):
        env.step([0.0])


def test_delayed_mujoco_tasks_are_registered_with_the_papers_delays():
    want = {"Hopper-v5": 25, "Walker2d-v5": 20, "HalfCheetah-v5": 10}
    for robot, h in want.items():
        spec = gym.spec(f"tag_rs/Delayed{robot}")
        assert spec.kwargs == {"env_id": robot, "interval": h}


def test_a_delayed_mujoco_task_runs_where_gymnasiums_mujoco_is_installed():
    pytest.importorskip("mujoco")
    env = gym.make("tag_rs/DelayedHopper-v5")
    env.reset(seed=0)
    # Zero torques: the hopper stays up past 25 steps (random ones can topple it sooner, and an episode's end
    # pays the held reward early).
    steps = [env.step(np.zeros(3))[1:3] for _ in range(25)]
    assert not any(terminated for _, terminated in steps)
    assert all(r == 0.0 for r, _ in steps[:24]) and steps[24][0] != 0.0
