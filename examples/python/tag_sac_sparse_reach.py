"""TAG-SAC (Stable-Baselines3's SAC with the GP teacher of tag_rs) against SAC on sparse-reach, the same settings.

    python examples/python/tag_sac_sparse_reach.py [steps] [size]     # defaults: 1000 steps, L = 10

The teacher is fitted on the repository's 50 demonstration pairs (shipped in the package); β, T_gp and T_r are the paper's sparse-reach
values (Section V-A-2), δ and c ours. The target sits at the centre (SparseReachFixed), the reading under which
the GP teacher is confident (docs/reproduction.md, "The target: fixed or random?").
"""
import sys
from typing import Any

import gymnasium as gym
from stable_baselines3 import SAC
from stable_baselines3.common.evaluation import evaluate_policy

import tag_rs
from tag_rs.sb3 import TagEvalCallback, TagSAC

steps, size = (int(a) for a in (sys.argv[1:] + ["1000", "10"][len(sys.argv) - 1:])[:2])
env_id = "tag_rs/SparseReachFixed-v0"
demos = tag_rs.demos.load_packaged(f"sparse-reach-fixed-L{size}")
teacher = tag_rs.GpTeacher.fit(demos["states"], demos["actions"])  # eqs. 13-14
settings: dict[str, Any] = dict(policy_kwargs=dict(net_arch=[64, 64]), batch_size=64, learning_starts=200,
                                learning_rate=1e-3, gamma=0.99, seed=0)

tag = TagSAC("MlpPolicy", gym.make(env_id, size=size), teacher=teacher, beta=0.5, t_gp=0.04, t_r=80.0, delta=0.1,
             c=1.0, **settings)
tag.learn(steps, callback=TagEvalCallback(gym.make(env_id, size=size), eval_freq=200, n_eval_episodes=10, verbose=0))
print("teacher:", tag.tag_stats())  # eq. 16's counts: steps, guided, asked (ξ < β and κ < T_r), ratio
sac = SAC("MlpPolicy", gym.make(env_id, size=size), **settings).learn(steps)
for name, model in [("TagSAC", tag), ("SAC", sac)]:
    mean, std = evaluate_policy(model, gym.make(env_id, size=size), n_eval_episodes=20)
    print(f"{name}: test return {mean:.1f} ± {std:.1f} after {steps} steps")
