"""Stable-Baselines3's SAC, DDPG, PPO and A2C on the Python twin of sparse-reach, at Table I's settings.

    OMP_NUM_THREADS=1 nice -n 10 /tmp/sb3venv/bin/python scripts/twin/train_sb3.py \
        > docs/results/sb3-twin/train.log 2>&1 &

Each (algo, size, seed) run writes `docs/results/sb3-twin/runs/<algo>-<family>-L<size>-s<seed>.json` when it
finishes (written to a temporary name and renamed, so a killed run leaves nothing) and is skipped when that file
exists: the grid is resumable. The default order runs every algorithm at L = 10 and 30 for seeds 0-2 first, then
L = 20, 40, 50. `--stop-at HH:MM` (UTC) starts no run after that time; SIGTERM/SIGINT stop at once (the
interrupted run is lost, finished ones stay).

The protocol is ours (`crates/tag-bench/src/grid.rs`, `crates/tag-agents/src/train.rs`, `docs/agents.md`):
epochs of 10 × the max episode length = 20 L env steps, episodes running across epoch ends; the train env reset
with the run's seed once, then unseeded (SB3 does the same); after every epoch 10 deterministic test episodes
on a separate test env, episode i reset with seed 10⁹ + 1000·seed + i, the same starts every epoch; a run's
result = the last epoch's mean test return. Settings: `SETTINGS` below; where they differ from ours:
`scripts/twin/README.md`.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import signal
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import gymnasium  # noqa: E402
import numpy as np  # noqa: E402
import stable_baselines3  # noqa: E402
import torch  # noqa: E402
from stable_baselines3 import A2C, DDPG, PPO, SAC  # noqa: E402
from stable_baselines3.common.noise import NormalActionNoise  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from sparse_reach import make  # noqa: E402

torch.set_num_threads(1)
torch.set_num_interop_threads(1)

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
RUNS = os.path.join(ROOT, "docs", "results", "sb3-twin", "runs")
ALGOS = ("sac", "ddpg", "ppo", "a2c")

# Table I's settings (data/experiments/table-1.toml, crates/tag-agents/src/{sac,ddpg,ppo,vpg}.rs).
LR = 1e-3
GAMMA = 0.99
HIDDEN = [64, 64]
EPOCH_FACTOR = 10  # env steps per epoch = 10 × the max episode length (2L)
EVAL_EPISODES = 10


def settings(algo: str, epoch_steps: int) -> dict:
    """The keyword arguments of the SB3 constructor (JSON-able; classes named by string)."""
    on_policy_net = dict(
        net_arch=dict(pi=HIDDEN, vf=HIDDEN),
        activation_fn="torch.nn.ReLU",  # ours: ReLU (SB3's on-policy default is Tanh)
        log_std_init=-0.5,  # ours: a state-independent log sigma from -0.5 (SB3 default 0)
        ortho_init=False,  # ours: PyTorch's nn.Linear init U(+-1/sqrt(fan_in)) (SB3 default: orthogonal)
        optimizer_class="torch.optim.Adam",
        optimizer_kwargs=dict(eps=1e-8),  # ours: Adam eps 1e-8 (SB3's on-policy Adam default: 1e-5)
    )
    if algo == "sac":
        return dict(
            learning_rate=LR, gamma=GAMMA, buffer_size=1_000_000, learning_starts=200, batch_size=64,
            tau=0.005, train_freq=1, gradient_steps=1, ent_coef="auto", target_entropy="auto",
            policy_kwargs=dict(net_arch=HIDDEN),
        )  # fmt: skip
    if algo == "ddpg":
        return dict(
            learning_rate=LR, gamma=GAMMA, buffer_size=1_000_000, learning_starts=200, batch_size=64,
            tau=0.005, train_freq=1, gradient_steps=1, action_noise="NormalActionNoise(0, 0.1)",
            policy_kwargs=dict(net_arch=HIDDEN),
        )  # fmt: skip
    if algo == "ppo":
        return dict(
            learning_rate=LR, gamma=GAMMA, n_steps=epoch_steps, batch_size=64, n_epochs=10, gae_lambda=0.95,
            clip_range=0.2, clip_range_vf=None, normalize_advantage=True, ent_coef=0.0, vf_coef=0.5,
            max_grad_norm=0.5, policy_kwargs=on_policy_net,
        )  # fmt: skip
    if algo == "a2c":
        return dict(
            learning_rate=LR, gamma=GAMMA, n_steps=epoch_steps, gae_lambda=0.97, normalize_advantage=True,
            ent_coef=0.0, vf_coef=0.5, max_grad_norm=1e10,  # ours (VPG): no gradient clipping (SB3 default 0.5)
            use_rms_prop=False, policy_kwargs=on_policy_net,
        )  # fmt: skip
    raise ValueError(algo)


# Our readings of the on-policy learners (data/readings/onpolicy-*.toml) in SB3's terms, for PPO and A2C; the
# reading's name goes into the run's file name and record. SAC and DDPG take none.
READINGS = {
    "onpolicy-raw-advantages": lambda kw, epoch_steps: {**kw, "normalize_advantage": False},
    "onpolicy-log-std-0": lambda kw, epoch_steps: {
        **kw, "policy_kwargs": {**kw["policy_kwargs"], "log_std_init": 0.0}
    },
    "onpolicy-updates-10": lambda kw, epoch_steps: {**kw, "n_steps": epoch_steps // 10},
}


def _resolve(kwargs: dict) -> dict:
    """Turns the JSON-able settings into SB3 arguments."""
    out = dict(kwargs)
    pk = dict(out.get("policy_kwargs", {}))
    if "activation_fn" in pk:
        pk["activation_fn"] = {"torch.nn.ReLU": torch.nn.ReLU}[pk["activation_fn"]]
    if "optimizer_class" in pk:
        pk["optimizer_class"] = {"torch.optim.Adam": torch.optim.Adam}[pk["optimizer_class"]]
    out["policy_kwargs"] = pk
    if out.get("action_noise") == "NormalActionNoise(0, 0.1)":
        out["action_noise"] = NormalActionNoise(mean=np.zeros(2), sigma=0.1 * np.ones(2))
    return out


def evaluate(model, env, seed: int) -> list[float]:
    eval_seed = 1_000_000_000 + 1000 * seed
    returns = []
    for i in range(EVAL_EPISODES):
        obs, _ = env.reset(seed=eval_seed + i)
        ret, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, r, terminated, truncated, _ = env.step(action)
            ret += r
            done = terminated or truncated
        returns.append(ret)
    return returns


def run_path(algo: str, family: str, size: int, seed: int, reading: str | None = None) -> str:
    tag = f"-{reading}" if reading else ""
    return os.path.join(RUNS, f"{algo}-{family}{tag}-L{size}-s{seed}.json")


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def versions() -> dict:
    return {
        "python": platform.python_version(),
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "gymnasium": gymnasium.__version__,
        "numpy": np.__version__,
    }


def train_one(algo: str, family: str, size: int, seed: int, epochs: int, log, reading: str | None = None) -> dict:
    env = make(family, size)
    test_env = make(family, size)
    epoch_steps = EPOCH_FACTOR * env.max_steps
    kwargs = settings(algo, epoch_steps)
    if reading:
        kwargs = READINGS[reading](kwargs, epoch_steps)
    cls = {"sac": SAC, "ddpg": DDPG, "ppo": PPO, "a2c": A2C}[algo]
    t0 = time.time()
    model = cls("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **_resolve(kwargs))
    means, stds, epoch_walls = [], [], []
    for epoch in range(epochs):
        te = time.time()
        # One learn() per epoch: SB3 keeps its last observation and counters across calls
        # (reset_num_timesteps=False), so episodes run across epoch ends as in our loop; for PPO and A2C with
        # n_steps = the epoch length each call is one rollout and one update, and the test runs after it.
        model.learn(total_timesteps=epoch_steps, reset_num_timesteps=(epoch == 0), progress_bar=False)
        rets = evaluate(model, test_env, seed)
        means.append(float(np.mean(rets)))
        stds.append(float(np.std(rets)))
        epoch_walls.append(time.time() - te)
        if epoch == 0 or (epoch + 1) % 10 == 0 or epoch + 1 == epochs:
            log(
                f"  {algo} L={size} seed={seed} epoch {epoch + 1}/{epochs}: test mean {means[-1]:8.3f}"
                f" (env steps {model.num_timesteps}, {time.time() - t0:7.1f} s)"
            )
    assert model.num_timesteps == epochs * epoch_steps, (model.num_timesteps, epochs * epoch_steps)
    return {
        "algo": algo,
        "size": size,
        "seed": seed,
        "family": family,
        "reading": reading,
        "epochs": epochs,
        "steps_per_epoch": epoch_steps,
        "env_steps": int(model.num_timesteps),
        "eval_episodes": EVAL_EPISODES,
        "eval_seed": 1_000_000_000 + 1000 * seed,
        "test_means": means,
        "test_stds": stds,
        "final": means[-1],
        "final_returns": rets,
        "wall_time_s": time.time() - t0,
        "epoch_wall_s": epoch_walls,
        "settings": kwargs,
        "versions": versions(),
        "cpu": cpu_model(),
        "torch_threads": torch.get_num_threads(),
        "finished_utc": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
    }


def grid(algos, sizes, seeds, first_sizes) -> list[tuple[str, int, int]]:
    """Every algorithm at `first_sizes` (all seeds) first, then the other sizes; within a block by size, seed."""
    order = []
    blocks = [[s for s in sizes if s in first_sizes], [s for s in sizes if s not in first_sizes]]
    for block in blocks:
        for size in block:
            for seed in seeds:
                for algo in algos:
                    order.append((algo, size, seed))
    return order


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algos", default=",".join(ALGOS))
    p.add_argument("--sizes", default="10,20,30,40,50")
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--first-sizes", default="10,30", help="sizes every algorithm runs first")
    p.add_argument("--epochs", type=int, default=100, help="Table I's `paper` preset: 100")
    p.add_argument("--family", default="sparse-reach", choices=("sparse-reach", "sparse-reach-fixed"))
    p.add_argument("--stop-at", default=None, help="HH:MM UTC: start no run after this time")
    p.add_argument("--reading", default=None, choices=sorted(READINGS), help="an on-policy reading (PPO, A2C)")
    p.add_argument("--probe", action="store_true", help="time the runs, write nothing under runs/")
    a = p.parse_args()
    algos = [x for x in a.algos.split(",") if x]
    for x in algos:
        if x not in ALGOS:
            p.error(f"unknown algo {x}; give some of {ALGOS}")
        if a.reading and x not in ("ppo", "a2c"):
            p.error(f"--reading {a.reading} is a reading of the on-policy learners: give --algos ppo,a2c")
    sizes = [int(x) for x in a.sizes.split(",")]
    seeds = [int(x) for x in a.seeds.split(",")]
    first = [int(x) for x in a.first_sizes.split(",") if x]
    stop_at = None
    if a.stop_at:
        h, m = (int(x) for x in a.stop_at.split(":"))
        now = dt.datetime.now(dt.timezone.utc)
        stop_at = now.replace(hour=h, minute=m, second=0, microsecond=0)
        if stop_at < now:
            stop_at += dt.timedelta(days=1)

    def log(msg: str) -> None:
        print(f"[{dt.datetime.now(dt.timezone.utc).strftime('%H:%M:%S')}] {msg}", flush=True)

    def on_signal(signum, _frame):
        log(f"signal {signum}: stopping (the run in progress is dropped; finished runs are kept)")
        sys.exit(1)

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    os.makedirs(RUNS, exist_ok=True)
    order = grid(algos, sizes, seeds, first)
    log(f"grid: {len(order)} runs, {a.epochs} epochs, family {a.family}, reading {a.reading}, versions {versions()}, cpu {cpu_model()}")
    done = skipped = 0
    for algo, size, seed in order:
        path = run_path(algo, a.family, size, seed, a.reading)
        if not a.probe and os.path.exists(path):
            skipped += 1
            continue
        if stop_at is not None and dt.datetime.now(dt.timezone.utc) >= stop_at:
            log(f"stop time {a.stop_at} UTC reached: not starting {algo} L={size} seed={seed}")
            break
        log(f"start {algo} L={size} seed={seed}")
        rec = train_one(algo, a.family, size, seed, a.epochs, log, a.reading)
        rec["command"] = " ".join(sys.argv)
        log(
            f"done  {algo} L={size} seed={seed}: final {rec['final']:.3f} in {rec['wall_time_s']:.1f} s"
            f" ({rec['env_steps'] / rec['wall_time_s']:.0f} env steps/s incl. tests)"
        )
        if a.probe:
            continue
        tmp = path + ".tmp"
        with open(tmp, "w") as f:
            json.dump(rec, f, indent=1)
            f.write("\n")
        os.replace(tmp, path)
        done += 1
    log(f"finished: {done} runs written, {skipped} skipped (already there)")


if __name__ == "__main__":
    main()
