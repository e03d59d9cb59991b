"""Groups a `perf record --call-graph dwarf` profile of the SAC step by what each sample computes (gemm's
microkernels, its packing, the element-wise passes, …): the table "Where the paper-size step's time goes" in
docs/performance.md.

    cargo bench -p tag-agents --bench sac_update --no-run      # the bench binary it prints
    RAYON_NUM_THREADS=1 perf record --call-graph dwarf,16384 -F 1000 -o perf.data <bench binary> \
        --bench sac_gradient_step_paper --profile-time 6
    python3 crates/tag-agents/benches/profile_groups.py perf.data

or of the Hopper run end to end (the example's commands are in its doc comment):

    LD_LIBRARY_PATH=target/mujoco-3.17.0/lib RAYON_NUM_THREADS=1 perf record --call-graph dwarf,16384 -F 500 \
        -o perf.data target/release/examples/hopper_sac_throughput 1000 2500

A sample is put in a group by its own symbol, or for the element-wise loops (which run inside the dispatch of
`kernels::simd`) by the closure of host.rs, kernels.rs, adam.rs or nn.rs on its inlined call chain, or by the function of ours
that calls it where the chain has no inlined frames; MuJoCo's functions are one group.
"""
import collections
import re
import subprocess
import sys


def groups(perf_data):
    out = subprocess.run(
        ["perf", "report", "-i", perf_data, "--no-children", "--stdio", "--sort", "symbol",
         "-g", "caller,0,callee,function,percent", "--percent-limit", "0.05", "--max-stack", "14"],
        capture_output=True, text=True, check=True).stdout
    lines = out.splitlines()
    share = collections.Counter()
    for i, line in enumerate(lines):
        m = re.match(r"\s+([0-9.]+)%\s+\[\.\]\s+(.*?)\s+-\s+-", line)
        if not m:
            continue
        pct, sym = float(m.group(1)), m.group(2).strip()
        chain = []
        for nxt in lines[i + 1:i + 40]:
            if re.match(r"\s+[0-9.]+%\s+\[\.\]", nxt):
                break
            chain.append(nxt)
        chain = " ".join(chain)
        if "blocked::tile" in sym:
            g = "blocked kernel: tiles (the products, bias and ReLU)"
        elif "blocked::rows_of" in sym:
            g = "blocked kernel: the forward's Wᵀ copy"
        elif "LocalKey" in sym and "blocked" in chain:
            g = "blocked kernel: driver"
        elif "microkernel" in sym:
            g = "gemm: microkernels"
        elif "pack_" in chain or "pack_" in sym:
            g = "gemm: packing operands"
        elif "gemm" in sym or "LocalKey" in sym or "dyn_stack" in sym:
            g = "gemm: driver, workspace"
        elif "apply::{closure" in chain and "adam" not in chain:
            g = "bias + ReLU after a gemm product (forward)"
        elif "backward_in::{closure_env#1}" in chain:
            g = "ReLU mask, with the bias gradient's column sums (backward)"
        elif "backward_in::{closure_env#2}" in chain or "backward_in::{closure_env#3}" in chain:
            g = "bias gradient column sums, output layer"
        elif "vectorize" in sym and "backward_in" in chain and "adam" not in chain:
            # Without inlined frames in the chain (the Hopper example's profile), the innermost caller says it.
            g = "ReLU mask, with the bias gradient's column sums (backward)"
        elif "vectorize" in sym and "matmul_then" in chain and "adam" not in chain:
            g = "bias + ReLU after a gemm product (forward)"
        elif "adam" in chain:
            g = "Adam (with the targets' Polyak)"
        elif "cpu_fwd" in chain and "nn::{impl" in chain:
            g = "Polyak"
        elif any(k in sym for k in ["expm1", "logf", "tanhf", "expf", "Rng", "rand", "chacha"]):
            g = "sampling: ε draws, exp/log/tanh"
        elif any(k in sym for k in ["memmove", "memset", "memcpy", "concat_rows"]):
            g = "copies and zeroing"
        elif any(k in sym for k in ["malloc", "free", "_int_", "calloc", "memalign", "unlink_chunk"]):
            g = "allocation"
        elif "tag_envs::mujoco" in chain or sym.startswith(("mj", "fwd")):
            g = "MuJoCo: the env's step"
        else:
            g = "other: " + sym[:60]
        share[g] += pct
    return share


if __name__ == "__main__":
    share = groups(sys.argv[1])
    for g, v in share.most_common():
        print(f"{v:6.2f} %  {g}")
    print(f"{sum(share.values()):6.2f} %  total")
