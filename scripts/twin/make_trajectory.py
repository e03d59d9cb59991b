"""Writes `crates/tag-envs/tests/data/twin_trajectory.json`: episodes of the Python twin (`sparse_reach.py`) that
`crates/tag-envs/tests/twin.rs` replays in the Rust env, asserting equal observations, rewards and flags.

    /tmp/sb3venv/bin/python scripts/twin/make_trajectory.py   # from the repository root

Per (family, size) one env, its episodes in order (so an unseeded reset continues the stream of the one before):

* `random-wide`: seeded reset, actions uniform in [-3, 3]² (most outside [-1, 1]², most longer than 1);
* `steer`: seeded reset (a seed near the top of u64), actions 2.5 × the unit vector toward the target plus noise
  (clipped, then scaled to length 1): reaches the target, terminated;
* `corner`: unseeded reset, the constant action (-5, -7): the agent is clipped at the arena's corner; truncated
  unless the target lies there;
* `random-small`: seeded reset, actions uniform in [-0.6, 0.6]² (inside the box, shorter than 1);
* `wait-then-steer`: unseeded reset, zero actions (cost 0), then steering, timed so that the target is reached on
  the time limit's last step: terminated and truncated together.
"""

from __future__ import annotations

import copy
import json
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from sparse_reach import HYPOT_SOURCE, make  # noqa: E402

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
OUT = os.path.join(ROOT, "crates", "tag-envs", "tests", "data", "twin_trajectory.json")


def steer(obs: np.ndarray, rng: np.random.Generator, gain: float = 2.5) -> list[float]:
    dx, dy = obs[0] - obs[2], obs[1] - obs[3]
    n = math.hypot(dx, dy)
    if n == 0.0:
        return [0.0, 0.0]
    return [float(gain * dx / n + rng.normal(0.0, 0.1)), float(gain * dy / n + rng.normal(0.0, 0.1))]


def run_episode(env, seed, policy) -> dict:
    obs, _ = env.reset(seed=seed)
    ep = {"seed": seed, "reset_obs": obs.tolist(), "steps": []}
    t = 0
    while True:
        action = policy(obs, t)
        obs, reward, terminated, truncated, _ = env.step(action)
        ep["steps"].append(
            {
                "action": [float(a) for a in action],
                "obs": obs.tolist(),
                "reward": float(reward),
                "terminated": bool(terminated),
                "truncated": bool(truncated),
            }
        )
        t += 1
        if terminated or truncated:
            return ep


def wait_then_steer(env, rng_seed: int) -> dict:
    """An unseeded episode that terminates on the time limit's last step (found by trying the waits on copies)."""
    probe = copy.deepcopy(env)
    obs, _ = probe.reset()
    for wait in range(env.max_steps - 1, -1, -1):
        trial = copy.deepcopy(probe)
        rng = np.random.default_rng(rng_seed)
        o = obs
        for t in range(env.max_steps):
            a = [0.0, 0.0] if t < wait else steer(o, rng, gain=1.0)
            o, _, term, trunc, _ = trial.step(a)
            if term or trunc:
                break
        if term and trunc:
            rng = np.random.default_rng(rng_seed)
            return run_episode(env, None, lambda o, t: [0.0, 0.0] if t < wait else steer(o, rng, gain=1.0))
    raise RuntimeError("no wait makes the episode end on the last step")


def main() -> None:
    envs = []
    for family in ("sparse-reach", "sparse-reach-fixed"):
        for size in (10, 30):
            env = make(family, size)
            rng = np.random.default_rng(1000 * size + (family == "sparse-reach-fixed"))
            episodes = [
                ("random-wide", 7 + size, lambda o, t: rng.uniform(-3.0, 3.0, size=2).tolist()),
                ("steer", 2**64 - 1 - size, lambda o, t: steer(o, rng)),
                ("corner", None, lambda o, t: [-5.0, -7.0]),
                ("random-small", 2**40 + 3, lambda o, t: rng.uniform(-0.6, 0.6, size=2).tolist()),
            ]
            out = []
            for kind, seed, policy in episodes:
                ep = run_episode(env, seed, policy)
                ep["kind"] = kind
                out.append(ep)
            ep = wait_then_steer(env, rng_seed=size)
            ep["kind"] = "wait-then-steer"
            out.append(ep)
            envs.append({"family": family, "size": size, "max_steps": env.max_steps, "episodes": out})
            for ep in out:
                last = ep["steps"][-1]
                print(
                    f"{family:19s} L={size:2d} {ep['kind']:15s} seed={ep['seed']!s:20s} steps={len(ep['steps']):3d}"
                    f" return={sum(s['reward'] for s in ep['steps']):9.4f}"
                    f" terminated={last['terminated']} truncated={last['truncated']}"
                )
    doc = {
        "generator": "scripts/twin/make_trajectory.py (Python twin scripts/twin/sparse_reach.py)",
        "hypot": HYPOT_SOURCE,
        "numpy": np.__version__,
        "envs": envs,
    }
    with open(OUT, "w") as f:
        json.dump(doc, f, indent=None, separators=(",", ":"))
        f.write("\n")
    print(f"wrote {OUT} ({os.path.getsize(OUT)} bytes)")


if __name__ == "__main__":
    main()
