"""Stable-Baselines3's SAC on dense Hopper-v5, end to end on one thread: env steps per second once learning
runs (one gradient step per env step); the counterpart of `examples/hopper_sac_throughput.rs`.

    python3 -m venv /tmp/torchvenv && /tmp/torchvenv/bin/pip install torch stable-baselines3 "gymnasium[mujoco]"
    /tmp/torchvenv/bin/python crates/tag-agents/benches/sb3_sac_hopper.py 1000 4000

Arguments: warm-up steps (SB3's learning_starts, not timed) and total steps.
"""

import sys
import time

import gymnasium as gym
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback


class Clock(BaseCallback):
    def __init__(self, warmup):
        super().__init__()
        self.warmup = warmup
        self.start = None

    def _on_step(self):
        if self.num_timesteps == self.warmup and self.start is None:
            self.start = time.perf_counter()
        return True


def main():
    warmup, total = (int(a) for a in sys.argv[1:3]) if len(sys.argv) >= 3 else (1000, 4000)
    torch.set_num_threads(1)
    env = gym.make("Hopper-v5")
    model = SAC(
        "MlpPolicy",
        env,
        learning_rate=1e-3,
        buffer_size=1_000_000,
        learning_starts=warmup,
        batch_size=256,
        tau=0.005,
        gamma=0.99,
        train_freq=1,
        gradient_steps=1,
        policy_kwargs=dict(net_arch=[256, 256]),
        device="cpu",
        seed=0,
        verbose=0,
    )
    clock = Clock(warmup)
    model.learn(total_timesteps=total, callback=clock)
    secs = time.perf_counter() - clock.start
    timed = total - warmup
    print(f"SB3 {__import__('stable_baselines3').__version__} SAC on Hopper-v5: {timed} learning steps in "
          f"{secs:.2f} s = {timed / secs:.1f} env steps/s (torch {torch.__version__})")


if __name__ == "__main__":
    main()
