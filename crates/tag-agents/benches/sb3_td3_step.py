"""Stable-Baselines3's TD3 gradient step, the counterpart of `td3_gradient_step_*` in `sac_update.rs`: the same
networks (256-256 at the paper's MuJoCo size, obs 17 and act 6; 64-64 at the sparse-reach size, obs 4 and act
2), TD3's defaults (twin critics, policy delay 2, target noise 0.2 clipped at 0.5, Adam lr 1e-3, tau 0.005), a
replay buffer of 10 000 uniform random transitions, batch 256 (and 64 at the sparse-reach size), one thread.
Times `model.train(gradient_steps=N)` (SB3's whole step: sampling, both critics, the delayed actor, Polyak)
and prints milliseconds per gradient step, min and median over repeats.

    target/pyvenv/bin/python crates/tag-agents/benches/sb3_td3_step.py [REPEATS] [STEPS]
"""

import statistics
import sys
import time

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import TD3
from stable_baselines3.common.logger import configure

FILL = 10_000


class Box(gym.Env):
    """Spaces only: the step is timed on a filled buffer, no env step runs."""

    def __init__(self, obs_dim, act_dim):
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (obs_dim,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (act_dim,), np.float32)

    def reset(self, seed=None, options=None):
        return np.zeros(self.observation_space.shape, np.float32), {}

    def step(self, action):
        raise NotImplementedError


def model(obs_dim, act_dim, hidden, batch):
    m = TD3(
        "MlpPolicy",
        Box(obs_dim, act_dim),
        learning_rate=1e-3,
        buffer_size=FILL,
        learning_starts=0,
        batch_size=batch,
        policy_kwargs=dict(net_arch=[hidden, hidden]),
        device="cpu",
        seed=7,
    )
    m.set_logger(configure(folder=None, format_strings=[]))
    rng = np.random.default_rng(11)
    u = lambda *s: rng.uniform(-1.0, 1.0, s).astype(np.float32)
    for i in range(FILL):
        m.replay_buffer.add(
            u(1, obs_dim), u(1, obs_dim), u(1, act_dim), u(1), np.array([i % 97 == 0]), [{}]
        )
    m.train(gradient_steps=3, batch_size=batch)
    return m


def main():
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    steps = int(sys.argv[2]) if len(sys.argv) > 2 else 200
    torch.set_num_threads(1)
    for name, o, a, h, batch in [
        ("paper_17x6_h256", 17, 6, 256, 256),
        ("sparse_reach_4x2_h64", 4, 2, 64, 256),
        ("sparse_reach_4x2_h64_batch64", 4, 2, 64, 64),
    ]:
        m = model(o, a, h, batch)
        times = []
        for _ in range(repeats):
            t = time.perf_counter()
            m.train(gradient_steps=steps, batch_size=batch)
            times.append((time.perf_counter() - t) / steps * 1e3)
        print(f"sb3_td3_gradient_step_{name}: min {min(times):.4f} ms, median {statistics.median(times):.4f} ms")


if __name__ == "__main__":
    main()
