#!/usr/bin/env python3
"""Gymnasium's own steps/s for Hopper-v5, Walker2d-v5, HalfCheetah-v5 (context for benches/throughput.rs).

Same action pattern as the Rust bench (sin(0.05 t + i)), 5 s per env, reset on episode end.
Run with the venv of gymnasium_golden.py: /tmp/gymvenv/bin/python crates/tag-envs/scripts/gymnasium_throughput.py
"""

import time

import gymnasium as gym
import numpy as np

for env_id in ["Hopper-v5", "Walker2d-v5", "HalfCheetah-v5"]:
    env = gym.make(env_id)
    nu = env.action_space.shape[0]
    actions = [np.array([np.sin(t * 0.05 + i) for i in range(nu)]) for t in range(1000)]
    env.reset(seed=0)
    n, t = 0, 0
    start = time.perf_counter()
    while time.perf_counter() - start < 5:
        _, _, terminated, truncated, _ = env.step(actions[t % 1000])
        n += 1
        t += 1
        if terminated or truncated:
            env.reset()
            t = 0
    print(env_id, round(n / (time.perf_counter() - start)), "steps/s")
