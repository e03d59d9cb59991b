"""Writes `docs/results/sb3-twin/README.md` from the run files of `train_sb3.py` (`docs/results/sb3-twin/runs/`),
beside the paper's Table I (`data/paper/table-1.toml`) and our Rust `paper` preset (`docs/results/paper/`).

    /tmp/sb3venv/bin/python scripts/twin/summarise.py   # from the repository root
"""

from __future__ import annotations

import datetime as dt
import glob
import json
import os
import statistics
import subprocess
import tomllib

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
OUT_DIR = os.path.join(ROOT, "docs", "results", "sb3-twin")
RUNS = os.path.join(OUT_DIR, "runs")
OURS = os.path.join(ROOT, "docs", "results", "paper")
PAPER = os.path.join(ROOT, "data", "paper", "table-1.toml")

# SB3 algo -> (the paper's column, our algorithm id). A2C stands for VPG (see scripts/twin/README.md).
ALGOS = {"sac": ("SAC", "sac"), "ddpg": ("DDPG", "ddpg"), "ppo": ("PPO", "ppo"), "a2c": ("VPG", "vpg")}
SIZES = (10, 20, 30, 40, 50)
SEEDS = (0, 1, 2)
FAMILY = "sparse-reach"
CURVES: dict[tuple[str, int, int], list[float]] = {}  # ours: (algorithm, size, seed) -> per-epoch test means


def mean_std(xs: list[float]) -> tuple[float, float | None]:
    if not xs:
        return float("nan"), None
    return statistics.fmean(xs), (statistics.stdev(xs) if len(xs) > 1 else None)


def fmt_ms(xs: list[float]) -> str:
    if not xs:
        return "—"
    m, s = mean_std(xs)
    return f"{m:.2f}" + (f" ± {s:.2f}" if s is not None else "") + ("" if len(xs) > 1 else " (1 seed)")


def inside(xs: list[float], lo: float, hi: float) -> str:
    if not xs:
        return ""
    m = statistics.fmean(xs)
    return " ✓" if lo <= m <= hi else " ✗"


def load_paper() -> dict:
    with open(PAPER, "rb") as f:
        t = tomllib.load(f)
    cols = [c["name"] for c in t["columns"]]
    out = {}
    for row in t["rows"]:
        size = int(row["label"].removeprefix("SR-S"))
        for name in ("VPG", "PPO", "DDPG", "SAC"):
            i = cols.index(name)
            out[(name, size)] = (row["mean"][i], row["std"][i])
    return out


def load_ours() -> tuple[dict, str]:
    """Per-seed final returns of our `paper` preset cells (no teacher), from the cells' summary.json, checked
    against results.json's per-cell finals."""
    finals: dict[tuple[str, int], dict[int, float]] = {}
    for f in glob.glob(os.path.join(OURS, "cells", "*", "summary.json")):
        with open(f) as fh:
            d = json.load(fh)
        c = d["config"]
        if c["algorithm"] in ("sac", "ddpg", "ppo", "vpg") and c["env"] == FAMILY and c.get("teacher") is None:
            key = (c["algorithm"], c["size"])
            seeds = finals.setdefault(key, {})
            assert c["seed"] not in seeds, f"two cells for {key} seed {c['seed']}"
            assert d["epochs"] == 100, f
            seeds[c["seed"]] = d["final_return"]
            with open(os.path.join(os.path.dirname(f), "records.jsonl")) as rf:
                CURVES[(c["algorithm"], c["size"], c["seed"])] = [json.loads(line)["eval_mean"] for line in rf if line.strip()]
    with open(os.path.join(OURS, "results.json")) as fh:
        res = json.load(fh)
    t1 = next(t for t in res["tables"] if t["table"] == 1)
    for (algo, row), v in t1["values"]:
        size = int(row.rsplit("-", 1)[1])
        if algo in ("sac", "ddpg", "ppo", "vpg"):
            mine = finals[(algo, size)]
            assert sorted(mine.values()) == sorted(v["finals"]), (algo, size)
    return finals, res["git_commit"]


def load_runs() -> dict:
    runs = {}
    for f in sorted(glob.glob(os.path.join(RUNS, "*.json"))):
        with open(f) as fh:
            r = json.load(fh)
        if r["family"] == FAMILY and not r.get("reading"):
            runs[(r["algo"], r["size"], r["seed"])] = r
    return runs


def load_reading_runs() -> dict:
    """(reading, algo, size, seed) -> run, for the runs under an on-policy reading (`train_sb3.py --reading`)."""
    runs = {}
    for f in sorted(glob.glob(os.path.join(RUNS, "*.json"))):
        with open(f) as fh:
            r = json.load(fh)
        if r["family"] == FAMILY and r.get("reading"):
            runs[(r["reading"], r["algo"], r["size"], r["seed"])] = r
    return runs


def load_ours_reading(reading: str) -> dict:
    """(algorithm, size) -> per-seed finals of our Rust run under `reading` (`docs/results/paper-<reading>/`)."""
    path = os.path.join(ROOT, "docs", "results", f"paper-{reading}", "results.json")
    if not os.path.exists(path):
        return {}
    with open(path) as fh:
        res = json.load(fh)
    t1 = next((t for t in res["tables"] if t["table"] == 1), None)
    if t1 is None:
        return {}
    return {(algo, int(row.rsplit("-", 1)[1])): v["finals"] for (algo, row), v in t1["values"]}


def git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()


def first_epoch_at_least(curve: list[float], level: float) -> str:
    for i, v in enumerate(curve):
        if v >= level:
            return str(i + 1)
    return "—"


def main() -> None:
    paper = load_paper()
    ours, ours_commit = load_ours()
    runs = load_runs()
    lines: list[str] = []
    w = lines.append
    any_run = next(iter(runs.values()), None)
    w("# Stable-Baselines3 on the Python twin of sparse-reach (Table I's learners, no teacher)")
    w("")
    w(
        "SB3's SAC, DDPG, PPO and A2C (for VPG) trained on `scripts/twin/sparse_reach.py`, a bit-exact Python twin of"
        " our Rust `sparse-reach` env (`crates/tag-envs/tests/twin.rs` replays its trajectories in the Rust env: every"
        " observation and reward bit-identical), with Table I's settings and our epoch and test protocol. The"
        " question it answers: where our Rust learners and the paper disagree, does an independent, widely used"
        " implementation of the same learner on the same env agree with ours or with the paper? Settings, and every"
        " place SB3 could not be set like ours: `scripts/twin/README.md`."
    )
    w("")
    w("## Provenance")
    w("")
    cmds = sorted({r.get("command", "?") for r in [*runs.values(), *load_reading_runs().values()]})
    w(f"- Training command(s): {', '.join(f'`{c}`' for c in cmds) or '—'} (run from the repository root with"
      " `OMP_NUM_THREADS=1 nice -n 10`, one process each, at most three at once, `torch.set_num_threads(1)`);"
      " logs: `train*.log`.")
    w(f"- Summary: `/tmp/sb3venv/bin/python scripts/twin/summarise.py` at commit `{git('rev-parse', 'HEAD')}`"
      f" ({dt.datetime.now(dt.timezone.utc).strftime('%Y-%m-%d %H:%M UTC')}). The runs ran from working trees"
      " between commit 8c055de and this one (the twin's files first committed in 714d555, `--reading` after"
      " 85f8274); each run's file records its command and finish time.")
    if any_run:
        v = any_run["versions"]
        w(f"- Versions: Python {v['python']}, stable-baselines3 {v['stable_baselines3']}, torch {v['torch']} (CPU),"
          f" gymnasium {v['gymnasium']}, numpy {v['numpy']} (`scripts/twin/requirements.txt`, full list"
          " `pip-freeze.txt`).")
        w(f"- CPU: {any_run['cpu']} (2 cores, shared with other builds during the runs; wall times are noisy).")
    total = sum(r["wall_time_s"] for r in runs.values())
    w(f"- Runs: {len(runs)} of {len(ALGOS) * len(SIZES) * len(SEEDS)} (4 algorithms × 5 sizes × 3 seeds) at 100"
      f" epochs; total wall time {total / 60:.1f} min on one core.")
    w(f"- Ours: `docs/results/paper/` (preset `paper`, 5 seeds × 100 epochs, commit `{ours_commit}`), per-seed"
      " finals from `cells/*/summary.json` (checked against `results.json`).")
    w("- Paper: `data/paper/table-1.toml` (Table I, transcribed by hand).")
    w("")
    w("## Final return (last epoch's mean over 10 deterministic test episodes)")
    w("")
    w(
        "SB3 and ours: mean ± standard deviation **over seeds** (sample std, n − 1) of the per-seed final returns; the"
        " paper's ± is its own (it does not say over what). ✓ / ✗: the mean lies inside / outside the paper's"
        " mean ± std. Ours (0–2) uses our seeds 0, 1, 2 (the SB3 seeds; the seeds are the same numbers, not the"
        " same random streams: the two implementations draw differently), ours (0–4) all five."
    )
    w("")
    w("| learner | L | SB3 seed 0 | seed 1 | seed 2 | SB3 mean ± std | paper | ours (0–2) | ours (0–4) |")
    w("|---|---|---|---|---|---|---|---|---|")
    for algo, (pname, ours_id) in ALGOS.items():
        label = f"{algo.upper()} (paper {pname})" if algo == "a2c" else algo.upper()
        for size in SIZES:
            sb3 = [runs[(algo, size, s)]["final"] for s in SEEDS if (algo, size, s) in runs]
            per_seed = [
                f"{runs[(algo, size, s)]['final']:.2f}" if (algo, size, s) in runs else "not run" for s in SEEDS
            ]
            pm, ps = paper[(pname, size)]
            lo, hi = pm - ps, pm + ps
            o = ours.get((ours_id, size), {})
            o3 = [o[s] for s in SEEDS if s in o]
            o5 = [o[s] for s in sorted(o)]
            w(
                f"| {label} | {size} | {' | '.join(per_seed)} | {fmt_ms(sb3)}{inside(sb3, lo, hi)}"
                f" | {pm:.2f} ± {ps:.2f} | {fmt_ms(o3)}{inside(o3, lo, hi)} | {fmt_ms(o5)}{inside(o5, lo, hi)} |"
            )
    w("")
    n = in_paper = in_ours = 0
    for algo, (pname, ours_id) in ALGOS.items():
        for size in SIZES:
            sb3 = [runs[(algo, size, s)]["final"] for s in SEEDS if (algo, size, s) in runs]
            o5 = list(ours.get((ours_id, size), {}).values())
            if len(sb3) < 2 or len(o5) < 2:
                continue
            n += 1
            m = statistics.fmean(sb3)
            pm, ps = paper[(pname, size)]
            in_paper += pm - ps <= m <= pm + ps
            om, os_ = mean_std(o5)
            in_ours += om - os_ <= m <= om + os_
    w(
        f"Over the {n} cells with at least 2 SB3 seeds: the SB3 mean lies inside the paper's mean ± std in {in_paper},"
        f" inside ours (0–4) mean ± std (over seeds) in {in_ours}."
    )
    w("")
    w("## Learning speed: first epoch whose mean test return is ≥ 80 (per seed)")
    w("")
    w("Epochs counted from 1; — : never in the 100 epochs.")
    w("")
    w("| learner | L | SB3 seeds 0, 1, 2 | ours seeds 0, 1, 2 | SB3 wall time per run (s) |")
    w("|---|---|---|---|---|")
    for algo in ALGOS:
        for size in SIZES:
            have = [runs[(algo, size, s)] for s in SEEDS if (algo, size, s) in runs]
            if not have:
                continue
            firsts = [
                first_epoch_at_least(runs[(algo, size, s)]["test_means"], 80.0) if (algo, size, s) in runs else "not run"
                for s in SEEDS
            ]
            ours_id = ALGOS[algo][1]
            ofirst = [
                first_epoch_at_least(CURVES[(ours_id, size, s)], 80.0) if (ours_id, size, s) in CURVES else "n/a"
                for s in SEEDS
            ]
            walls = ", ".join(f"{r['wall_time_s']:.0f}" for r in have)
            label = f"{algo.upper()} (ours VPG)" if algo == "a2c" else algo.upper()
            w(f"| {label} | {size} | {', '.join(firsts)} | {', '.join(ofirst)} | {walls} |")
    w("")
    rruns = load_reading_runs()
    readings = sorted({k[0] for k in rruns})
    if readings:
        w("## PPO and A2C under our on-policy readings")
        w("")
        w(
            "The same runs with one setting changed as `data/readings/<reading>.toml` changes our VPG and PPO"
            " (`train_sb3.py --reading`; the mapping is `READINGS` there). SB3: mean ± std over its seeds;"
            " ours: our Rust `paper` preset under the same reading (`docs/results/paper-<reading>/`), mean ± std over"
            " its seeds; ✓ / ✗ against the paper's mean ± std."
        )
        w("")
        w("| reading | learner | L | SB3 seeds | SB3 mean ± std | SB3 without the reading | ours under it | paper |")
        w("|---|---|---|---|---|---|---|---|")
        for reading in readings:
            ours_r = load_ours_reading(reading)
            for algo in ("a2c", "ppo"):
                pname, ours_id = ALGOS[algo]
                for size in SIZES:
                    have = [rruns[(reading, algo, size, s)]["final"] for s in SEEDS if (reading, algo, size, s) in rruns]
                    if not have:
                        continue
                    base = [runs[(algo, size, s)]["final"] for s in SEEDS if (algo, size, s) in runs]
                    pm, ps = paper[(pname, size)]
                    lo, hi = pm - ps, pm + ps
                    o = ours_r.get((ours_id, size), [])
                    label = f"{algo.upper()} (ours VPG)" if algo == "a2c" else algo.upper()
                    w(
                        f"| `{reading}` | {label} | {size} | {len(have)} | {fmt_ms(have)}{inside(have, lo, hi)}"
                        f" | {fmt_ms(base)} | {fmt_ms(o)}{inside(o, lo, hi)} | {pm:.2f} ± {ps:.2f} |"
                    )
        w("")
    w("## Which runs exist")
    w("")
    missing = [(a, z, s) for z in SIZES for s in SEEDS for a in ALGOS if (a, z, s) not in runs]
    w(f"Present: {len(runs)}. Missing: " + (", ".join(f"{a} L={z} seed {s}" for a, z, s in missing) or "none") + ".")
    w("Each run's file `runs/<algo>-sparse-reach-L<size>-s<seed>.json` holds every epoch's mean and std test return,"
      " the last epoch's ten returns, the SB3 settings, versions, CPU and wall times.")
    w("")
    with open(os.path.join(OUT_DIR, "README.md"), "w") as f:
        f.write("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
