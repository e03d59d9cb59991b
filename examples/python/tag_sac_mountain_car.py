"""TagSAC against SAC on Gymnasium's MountainCarContinuous-v0, with the same Stable-Baselines3 settings.

    python examples/python/tag_sac_mountain_car.py run --seeds 0 1 2 3 4 --out runs/   # one JSON per learner, seed
    python examples/python/tag_sac_mountain_car.py table runs/                         # the Markdown table
    python examples/python/tag_sac_mountain_car.py plot runs/ curves.png               # needs matplotlib

A task none of us wrote, and a sparse one: the car gets +100 on reaching the flag and pays 0.1 a² per step, so an
agent that never reaches the flag learns to stand still. The expert is a few lines (push the way the car moves:
it pumps energy into the swing and reaches the flag in about 110 steps, return ≈ 89). Its 300 state-action pairs
(three episodes, seeds 1000-1002) fit the GP teacher; TAG's parameters are the paper's rules where it has them:
β = 0.5, T_r = 0.8 × the expert's return (Section V-A-2's T_r = 0.8 r_max), c = 1 (eq. 24); T_gp and δ are ours
(T_gp = 0.1: σ² is ≈ 0.015 on the demonstrations and ≈ 1, the prior, far from them). κ is SB3's own EvalCallback's
mean test return (5 deterministic episodes every 2000 steps); the reported return is the last evaluation's.
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.monitor import Monitor

import tag_rs
from tag_rs.sb3 import TagSAC

ENV_ID = "MountainCarContinuous-v0"
# Both learners: SB3's SAC defaults but for smaller networks (a CPU budget), and the same evaluation.
SETTINGS: dict[str, Any] = dict(policy_kwargs=dict(net_arch=[64, 64]), learning_starts=1000, verbose=0)
EVAL_FREQ, EVAL_EPISODES = 2000, 5
TAG = dict(beta=0.5, t_gp=0.1, delta=0.1, c=1.0)


def expert(obs: np.ndarray) -> np.ndarray:
    """Full throttle in the direction of motion (position, velocity = obs)."""
    return np.array([1.0 if obs[1] >= 0.0 else -1.0])


def teacher_and_t_r(pairs: int = 300) -> tuple[tag_rs.GpTeacher, float]:
    """The GP teacher fitted on the expert's pairs (eqs. 13-14), and T_r = 0.8 × the expert's mean return."""
    demos = tag_rs.demos.record(gym.make(ENV_ID), expert, pairs=pairs, seed=1000, expert="push with the velocity")
    r_max = float(np.mean([e["return"] for e in demos["episodes"]]))
    return tag_rs.GpTeacher.fit(demos["states"], demos["actions"]), 0.8 * r_max


def run(learner: str, seed: int, steps: int) -> dict[str, Any]:
    """Trains one learner for `steps` env steps; the test-return curve, the teacher's share and the wall time."""
    start = time.perf_counter()
    env = Monitor(gym.make(ENV_ID))
    if learner == "TagSAC":
        teacher, t_r = teacher_and_t_r()
        model: SAC = TagSAC("MlpPolicy", env, teacher=teacher, t_r=t_r, guide_seed=seed, seed=seed, **TAG, **SETTINGS)
    else:
        model = SAC("MlpPolicy", env, seed=seed, **SETTINGS)
    curve: list[tuple[int, float]] = []

    class Curve(EvalCallback):
        def _on_step(self) -> bool:
            go_on = super()._on_step()
            if self.n_calls % EVAL_FREQ == 0:
                curve.append((self.num_timesteps, float(self.last_mean_reward)))
            return go_on

    eval_env = Monitor(gym.make(ENV_ID))
    eval_env.reset(seed=10_000 + seed)
    model.learn(steps, callback=Curve(eval_env, eval_freq=EVAL_FREQ, n_eval_episodes=EVAL_EPISODES, verbose=0))
    import stable_baselines3
    import torch

    out: dict[str, Any] = dict(learner=learner, seed=seed, steps=steps, curve=curve, final=curve[-1][1],
                               wall_s=round(time.perf_counter() - start, 1), command=" ".join(sys.argv),
                               versions=dict(tag_rs=tag_rs.__version__, sb3=stable_baselines3.__version__,
                                             torch=torch.__version__, gymnasium=gym.__version__,
                                             torch_threads=torch.get_num_threads()),
                               cpu=_cpu())
    if isinstance(model, TagSAC):
        out["teacher"] = {k: v for k, v in model.tag_stats().items() if k != "kappa"}
        out["t_r"] = model.tag_params["t_r"]
    return out


def _cpu() -> str:
    try:
        return next(line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name"))
    except (OSError, StopIteration):
        return platform.processor() or platform.machine()


def _r(v: float) -> str:
    return f"{v:.1f}" if round(v, 1) != 0 else "0.0"  # no "-0.0" for a car that stood still


def table(runs: list[dict[str, Any]]) -> str:
    rows = ["| learner | seeds | test return (mean ± std) | per seed | teacher's share of steps | wall time per seed |",
            "|---|---|---|---|---|---|"]
    for learner in ("TagSAC", "SAC"):
        rs = sorted((r for r in runs if r["learner"] == learner), key=lambda r: r["seed"])
        if not rs:
            continue
        final = np.array([r["final"] for r in rs])
        share = (f"{100 * np.mean([r['teacher']['guided_ratio'] for r in rs]):.1f} %" if learner == "TagSAC"
                 else "–")
        rows.append(f"| {learner} | {len(rs)} | {_r(final.mean())} ± {_r(final.std())} | "
                    f"{', '.join(_r(v) for v in final)} | {share} | {np.mean([r['wall_s'] for r in rs]):.0f} s |")
    return "\n".join(rows)


def plot(runs: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.6), dpi=120)
    for learner, colour in (("TagSAC", "tab:red"), ("SAC", "tab:blue")):
        rs = [r for r in runs if r["learner"] == learner]
        if not rs:
            continue
        x = np.array([s for s, _ in rs[0]["curve"]])
        y = np.array([[v for _, v in r["curve"]] for r in rs])
        ax.plot(x, y.mean(0), color=colour, label=f"{learner} ({len(rs)} seeds, mean ± std)")
        ax.fill_between(x, y.mean(0) - y.std(0), y.mean(0) + y.std(0), color=colour, alpha=0.2)
    ax.set(xlabel="env steps", ylabel="test return", title=ENV_ID)
    ax.legend(loc="center right")
    fig.tight_layout()
    fig.savefig(path)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--seeds", type=int, nargs="+", default=[0])
    r.add_argument("--steps", type=int, default=20_000)
    r.add_argument("--learners", nargs="+", default=["TagSAC", "SAC"], choices=["TagSAC", "SAC"])
    r.add_argument("--out", type=Path, default=None, help="write <learner>-seed<k>.json here (skipped if present)")
    t = sub.add_parser("table")
    t.add_argument("dir", type=Path)
    f = sub.add_parser("plot")
    f.add_argument("dir", type=Path)
    f.add_argument("png", type=Path)
    a = p.parse_args()
    if a.cmd == "run":
        for seed in a.seeds:
            for learner in a.learners:
                target = a.out / f"{learner}-seed{seed}.json" if a.out else None
                if target is not None and target.exists():
                    continue
                res = run(learner, seed, a.steps)
                print(f"{learner} seed {seed}: test return {res['final']:.1f} after {a.steps} steps "
                      f"({res['wall_s']:.0f} s){'; teacher ' + str(res['teacher']) if 'teacher' in res else ''}")
                if target is not None:
                    target.parent.mkdir(parents=True, exist_ok=True)
                    target.write_text(json.dumps(res, indent=1) + "\n")
    else:
        runs = [json.loads(f.read_text()) for f in sorted(a.dir.glob("*.json"))]
        print(table(runs)) if a.cmd == "table" else plot(runs, a.png)


if __name__ == "__main__":
    main()
