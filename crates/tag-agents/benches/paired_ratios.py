"""The speed ratios of `docs/performance.md`'s first table, measured as pairs: each round runs our side and its
anchor back to back, and the ratio is taken inside the round, so a slow minute of a shared VM moves both sides of
one pair rather than one side of the comparison. Prints every round's pair, then the median ratio over the rounds
and the lowest and highest.

    cargo bench -p tag-agents --bench sac_update --no-run       # prints the bench binary's path
    python3 crates/tag-agents/benches/paired_ratios.py step <bench binary> <python with torch> [ROUNDS]

    cargo build --release -p tag-agents --features mujoco --example hopper_sac_throughput
    python3 crates/tag-agents/benches/paired_ratios.py hopper target/release/examples/hopper_sac_throughput \\
        <python with torch, stable-baselines3 and gymnasium[mujoco]> [ROUNDS]

    python3 crates/tag-agents/benches/paired_ratios.py before-after <old bench binary> <new bench binary> [ROUNDS]

`step`: the SAC step at the paper size against its own matmuls (the bench's floor) and at the sparse-reach size
(batch 64) against PyTorch's same step (`torch_sac_update.py`), and one 256 × 256 × 256 product on gemm (what the
steps' matmuls run on) against PyTorch's BLAS; criterion's and the script's median per round, 1 thread each. `hopper`: SAC on dense Hopper-v5, env steps/s after a 1000-step warm-up (3000 timed), ours against
Stable-Baselines3's (`sb3_sac_hopper.py`). `before-after`: every learner's step (`gradient_step|on_policy_update`)
on two builds of the bench (copy the old one aside before rebuilding), the order alternating round by round,
criterion's median each with `--measurement-time 1`; the ratio is new over old. Run it from the workspace root on
an otherwise idle machine.
"""
import os
import re
import statistics
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
UNITS = {"ns": 1e-6, "µs": 1e-3, "us": 1e-3, "ms": 1.0, "s": 1e3}
ONE_THREAD = {"RAYON_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def run(cmd, env=None):
    out = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, **ONE_THREAD, **(env or {})})
    if out.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({out.returncode}):\n{out.stderr[-2000:]}")
    return out.stdout


def criterion_medians(text):
    """Criterion's median estimate of each bench in `text`, in milliseconds, by bench name."""
    medians, name = {}, None
    for line in text.splitlines():
        if line and not line[0].isspace():
            name = line.split()[0]
        m = re.search(r"time:\s+\[\S+ \S+ (\S+) (\S+) \S+ \S+\]", line)
        if m and name:
            medians[name] = float(m.group(1)) * UNITS[m.group(2)]
    return medians


def step_round(bench, python):
    ours = criterion_medians(run([
        bench, "--bench", "sac_gradient_step_paper|sac_gradient_step_sparse_reach_4x2_h64_batch64|"
        "anchor_sac_step_matmuls_paper|anchor_sac_step_matmuls_sparse_reach_4x2_h64_batch64|"
        "anchor_candle_matmul_256x256x256$",
        "--warm-up-time", "1", "--measurement-time", "3", "--noplot"]))
    torch = {}
    for line in run([python, os.path.join(HERE, "torch_sac_update.py"), "3", "1"]).splitlines():
        m = re.match(r"threads=1 (\S+): min \S+ \S+, median (\S+) (\S+)", line)
        if m:
            torch[m.group(1)] = float(m.group(2)) * UNITS[m.group(3)]
    gemm, mkl = ours["anchor_candle_matmul_256x256x256"], torch["anchor_torch_matmul_256x256x256"]
    paper, floor = ours["sac_gradient_step_paper_17x6_h256"], ours["anchor_sac_step_matmuls_paper_17x6_h256"]
    sparse = ours["sac_gradient_step_sparse_reach_4x2_h64_batch64"]
    sparse_floor = ours["anchor_sac_step_matmuls_sparse_reach_4x2_h64_batch64"]
    pt = torch["sac_gradient_step_sparse_reach_4x2_h64_batch64"]
    print(f"  paper step {paper:.2f} ms, its matmuls {floor:.2f} ms: {paper / floor:.2f}x the floor | "
          f"sparse-reach b64 step {sparse * 1e3:.0f} us (its matmuls {sparse_floor * 1e3:.0f} us), "
          f"PyTorch {pt:.2f} ms: {pt / sparse:.1f}x faster | 256^3 product: gemm {gemm * 1e3:.0f} us, "
          f"PyTorch's BLAS {mkl * 1e3:.0f} us", flush=True)
    return {"paper step / its matmuls": paper / floor, "PyTorch / ours, sparse-reach b64": pt / sparse,
            "PyTorch's BLAS / gemm, one 256^3 product": mkl / gemm}


def hopper_round(example, python):
    rate = lambda text: float(re.search(r"= ([0-9.]+) env steps/s", text).group(1))
    lib = {"LD_LIBRARY_PATH": "target/mujoco-3.17.0/lib"}
    ours = rate(run([example, "1000", "4000"], env=lib))
    sb3 = rate(run([python, os.path.join(HERE, "sb3_sac_hopper.py"), "1000", "4000"]))
    print(f"  ours {ours:.1f} env steps/s, SB3 {sb3:.1f}: {ours / sb3:.2f}x", flush=True)
    return {"ours / SB3, Hopper-v5 steps/s": ours / sb3}


def before_after_round(old, new, first_old):
    order = [("old", old), ("new", new)] if first_old else [("new", new), ("old", old)]
    times = {tag: criterion_medians(run([binary, "--bench", "gradient_step|on_policy_update", "--warm-up-time", "1",
                                         "--measurement-time", "1", "--noplot"])) for tag, binary in order}
    ratios = {}
    for name, t_old in times["old"].items():
        if name in times["new"]:
            ratios[f"{name}: new / old"] = times["new"][name] / t_old
            print(f"  {name}: old {t_old:.3f} ms, new {times['new'][name]:.3f} ms", flush=True)
    return ratios


def main():
    if len(sys.argv) < 4 or sys.argv[1] not in ("step", "hopper", "before-after"):
        sys.exit(__doc__)
    kind, first, second = sys.argv[1:4]
    rounds = int(sys.argv[4]) if len(sys.argv) > 4 else (4 if kind == "hopper" else 8)
    one = {"step": lambda: step_round(first, second), "hopper": lambda: hopper_round(first, second)}.get(kind)
    ratios = {}
    for r in range(rounds):
        print(f"round {r + 1} of {rounds}", flush=True)
        pairs = one() if one else before_after_round(first, second, r % 2 == 0)
        for k, v in pairs.items():
            ratios.setdefault(k, []).append(v)
    for k, v in ratios.items():
        print(f"{k}: median {statistics.median(v):.2f} over {len(v)} rounds (lowest {min(v):.2f}, highest {max(v):.2f})")


if __name__ == "__main__":
    main()
