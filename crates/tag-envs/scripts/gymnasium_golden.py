#!/usr/bin/env python3
"""Writes Gymnasium golden trajectories for the tag-envs parity tests (run by hand, not by CI).

Also Pendulum-v1 (data/golden/pendulum-v1.json, replayed by crates/tag-envs/tests/pendulum.rs).

Drives Gymnasium's Hopper-v5, Walker2d-v5 and HalfCheetah-v5 (gym.make defaults, so TimeLimit 1000) under
mujoco 3.17.0 with fixed seeds and fixed pseudo-random actions, and writes for each env a JSON file with, per
episode, the initial state (qpos, qvel) right after reset, the first observation, and per step the action,
observation, reward, terminated and truncated. Rust replays each episode from the same initial state
(crates/tag-envs/tests/mujoco_parity.rs).

Set-up (a scratch venv; nothing of it is committed):

    python3 -m venv /tmp/gymvenv
    /tmp/gymvenv/bin/pip install gymnasium==1.4.0 mujoco==3.17.0
    /tmp/gymvenv/bin/python crates/tag-envs/scripts/gymnasium_golden.py data/golden

Actions are uniform in [-1.2, 1.2] (a little outside the action space, so MuJoCo's ctrl clamping and the
control cost on the raw action are covered), from numpy's default_rng(ACTION_SEED).
"""

import json
import os
import sys

import gymnasium as gym
import mujoco
import numpy as np

ENVS = {
    # id: total steps (the last episode is cut when the total is reached)
    "Hopper-v5": 1100,
    "Walker2d-v5": 1100,
    "HalfCheetah-v5": 1100,  # > 1000 so that one episode is truncated by the time limit
}
ACTION_SEED = 12345
RESET_SEED = 2024
ACTION_SCALE = 1.2


def record(env_id, total_steps):
    env = gym.make(env_id)
    rng = np.random.default_rng(ACTION_SEED)
    nu = env.action_space.shape[0]
    episodes = []
    steps = 0
    k = 0
    while steps < total_steps:
        obs, _ = env.reset(seed=RESET_SEED + k)
        data = env.unwrapped.data
        ep = {
            "seed": RESET_SEED + k,
            "qpos": data.qpos.tolist(),
            "qvel": data.qvel.tolist(),
            "obs0": obs.tolist(),
            "steps": [],
        }
        while True:
            action = rng.uniform(-ACTION_SCALE, ACTION_SCALE, size=nu)
            obs, reward, terminated, truncated, _ = env.step(action)
            ep["steps"].append(
                {
                    "action": action.tolist(),
                    "obs": obs.tolist(),
                    "reward": float(reward),
                    "terminated": bool(terminated),
                    "truncated": bool(truncated),
                }
            )
            steps += 1
            if terminated or truncated or steps >= total_steps:
                break
        episodes.append(ep)
        k += 1
    env.close()
    return {
        "env": env_id,
        "gymnasium": gym.__version__,
        "mujoco": mujoco.__version__,
        "action_seed": ACTION_SEED,
        "action_scale": ACTION_SCALE,
        "steps": steps,
        "episodes": episodes,
    }


def record_pendulum(total_steps=600, action_scale=2.5):
    """Pendulum-v1: the float64 state (theta, theta_dot) replaces qpos/qvel; obs are Gymnasium's float32."""
    env = gym.make("Pendulum-v1")
    rng = np.random.default_rng(ACTION_SEED)
    episodes = []
    steps = 0
    k = 0
    while steps < total_steps:
        obs, _ = env.reset(seed=RESET_SEED + k)
        ep = {
            "seed": RESET_SEED + k,
            "state": [float(x) for x in env.unwrapped.state],
            "obs0": [float(x) for x in obs],
            "steps": [],
        }
        while True:
            action = rng.uniform(-action_scale, action_scale, size=1)
            obs, reward, terminated, truncated, _ = env.step(action)
            ep["steps"].append(
                {
                    "action": action.tolist(),
                    "state": [float(x) for x in env.unwrapped.state],
                    "obs": [float(x) for x in obs],
                    "reward": float(reward),
                    "terminated": bool(terminated),
                    "truncated": bool(truncated),
                }
            )
            steps += 1
            if terminated or truncated or steps >= total_steps:
                break
        episodes.append(ep)
        k += 1
    env.close()
    return {
        "env": "Pendulum-v1",
        "gymnasium": gym.__version__,
        "action_seed": ACTION_SEED,
        "action_scale": action_scale,
        "steps": steps,
        "episodes": episodes,
    }


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else "data/golden"
    os.makedirs(out, exist_ok=True)
    for env_id, total in ENVS.items():
        g = record(env_id, total)
        path = os.path.join(out, env_id.lower() + ".json")
        with open(path, "w") as f:
            json.dump(g, f, separators=(",", ":"))
            f.write("\n")
        report(path, g)
    g = record_pendulum()
    path = os.path.join(out, "pendulum-v1.json")
    with open(path, "w") as f:
        json.dump(g, f, separators=(",", ":"))
        f.write("\n")
    report(path, g)


def report(path, g):
    ends = [e["steps"][-1] for e in g["episodes"]]
    print(
        f"{path}: {g['steps']} steps, {len(g['episodes'])} episodes, "
        f"{sum(e['terminated'] for e in ends)} terminated, {sum(e['truncated'] for e in ends)} truncated"
    )


if __name__ == "__main__":
    main()
