"""TAG-SAC on delayed Hopper-v5 with demonstrations recorded from a Stable-Baselines3 expert, against SAC.

    pip install "gymnasium[mujoco]" stable-baselines3
    python examples/python/tag_sac_delayed_hopper.py --expert-steps 300000 --steps 100000

1. The expert: SB3's SAC on Hopper-v5 with its dense reward, saved to --expert and reused when that file exists.
2. Its demonstrations: ``tag_rs.demos.record`` runs it deterministically for --pairs state-action pairs (Table IV
   uses 1000) into --demos, a file the Rust crates read too.
3. The teacher: Table IV's GP (Matérn ν = 3/2, one length-scale per state dimension), fitted on those pairs.
4. TagSAC on ``tag_rs/DelayedHopper-v5`` (the reward paid every 25 steps, Section V-A-1) with Table IV's gates:
   β = 0.5, T_gp = 0.0025, T_r = 0.8 × the demonstrations' best return; δ = 0.1 and c = 1 are ours. Then SAC on
   the same env with the same settings (256-256, batch 256, --warmup uniform warm-up steps).

The defaults are a real run (hours on one core); small values (e.g. ``--expert-steps 300 --steps 300 --pairs 200
--warmup 100``) only check that it runs.
"""
import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np
from stable_baselines3 import SAC
from stable_baselines3.common.evaluation import evaluate_policy

import tag_rs
from tag_rs.sb3 import TagEvalCallback, TagSAC

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("--expert-steps", type=int, default=300_000, help="SB3 SAC steps on dense Hopper-v5")
p.add_argument("--steps", type=int, default=100_000, help="TagSAC and SAC steps on delayed Hopper")
p.add_argument("--pairs", type=int, default=1000, help="demonstration pairs (Table IV: 1000)")
p.add_argument("--warmup", type=int, default=10_000, help="uniform warm-up steps of TagSAC and SAC")
p.add_argument("--expert", type=Path, default=Path("hopper-expert.zip"))
p.add_argument("--demos", type=Path, default=Path("hopper-demos.jsonl"))
p.add_argument("--seed", type=int, default=0)
a = p.parse_args()

if a.expert.exists():
    expert = SAC.load(a.expert)
else:
    expert = SAC("MlpPolicy", gym.make("Hopper-v5"), seed=a.seed, verbose=0).learn(a.expert_steps)
    expert.save(a.expert)
print(f"expert: dense return {evaluate_policy(expert, gym.make('Hopper-v5'), n_eval_episodes=5)[0]:.0f}")

tag_rs.demos.record(gym.make("Hopper-v5"), lambda o: expert.predict(o, deterministic=True)[0], a.pairs,
                    seed=a.seed, expert=f"SB3 SAC, {a.expert_steps} steps", path=a.demos)
demos = tag_rs.demos.load(a.demos)
teacher = tag_rs.GpTeacher.fit(demos["states"], demos["actions"], {"kernel": {"family": "matern32", "ard": True}})
r_max = max(float(np.sum(e["rewards"])) for e in demos["episodes"])

settings = dict(learning_starts=a.warmup, seed=a.seed, verbose=0)
env_id = "tag_rs/DelayedHopper-v5"
tag = TagSAC("MlpPolicy", gym.make(env_id), teacher=teacher, beta=0.5, t_gp=0.0025, t_r=0.8 * r_max, delta=0.1,
             c=1.0, **settings)
tag.learn(a.steps, callback=TagEvalCallback(gym.make(env_id), eval_freq=5000, n_eval_episodes=5, verbose=0))
print(f"teacher (r_max {r_max:.0f}):", tag.tag_stats())
sac = SAC("MlpPolicy", gym.make(env_id), **settings).learn(a.steps)
for name, model in [("TagSAC", tag), ("SAC", sac)]:
    mean, std = evaluate_policy(model, gym.make(env_id), n_eval_episodes=10)
    print(f"{name}: delayed-Hopper test return {mean:.1f} ± {std:.1f} after {a.steps} steps")
