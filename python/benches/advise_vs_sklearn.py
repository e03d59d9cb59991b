"""One advice from Python: tag_rs.GpTeacher.advise (f(s) and σ²(s), eq. 14) against scikit-learn's
GaussianProcessRegressor.predict(x, return_std=True) on the same fitted posterior, at n = 50 and 1000 demonstration
pairs (exact GP, hyperparameters fixed so both sides hold the same model) and n = 100 000 (ours: the local GP;
scikit-learn's exact GP would need an n × n matrix, 80 GB). Also a batch of 1000 advices. Both sides 1 thread.

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 RAYON_NUM_THREADS=1 python python/benches/advise_vs_sklearn.py

Prints the best and median time over repeats, in microseconds per advice.
"""
import platform
import time

import numpy as np
import sklearn
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF

import tag_rs

DIM, M, LENGTH, NOISE = 17, 6, 1.0, 1e-3


def data(n, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, size=(n, DIM))
    y = np.sin(x @ rng.normal(size=(DIM, M)))
    return x, y


def per_call(f, calls, reps=7):
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        for _ in range(calls):
            f()
        ts.append((time.perf_counter() - t) / calls * 1e6)
    return min(ts), float(np.median(ts))


def row(name, ours, theirs):
    ratio = f"{theirs[0] / ours[0]:.1f}x" if theirs else "-"
    th = f"{theirs[0]:.1f} ({theirs[1]:.1f})" if theirs else "not feasible"
    print(f"| {name} | {th} | {ours[0]:.2f} ({ours[1]:.2f}) | {ratio} |")


def main():
    print(f"tag_rs {tag_rs.__version__}, scikit-learn {sklearn.__version__}, numpy {np.__version__}, "
          f"{platform.processor() or platform.machine()}")
    print("| work (µs per advice: best (median)) | scikit-learn | tag_rs | ratio |")
    print("|---|---|---|---|")
    fixed = {"kernel": {"length_scale": LENGTH}, "noise": {"fixed": NOISE}, "fit": {"optimize": False},
             "mode": "shared"}
    probe = data(1000, seed=1)[0]
    for n in (50, 1000):
        x, y = data(n)
        ours = tag_rs.GpTeacher.fit(x, y, fixed)
        sk = GaussianProcessRegressor(RBF(LENGTH, "fixed"), alpha=NOISE, optimizer=None).fit(x, y)
        a, v = ours.advise(probe[0])
        m, sd = sk.predict(probe[:1], return_std=True)
        assert np.allclose(a, m[0], atol=1e-6) and np.isclose(v, (sd[0] ** 2).max(), atol=1e-6)
        calls = 2000 if n == 50 else 200
        s = probe[0]
        s2 = probe[:1]
        row(f"one advice, n = {n}", per_call(lambda: ours.advise(s), calls),
            per_call(lambda: sk.predict(s2, return_std=True), calls // 10))
        per_advice = lambda t: (t[0] / len(probe), t[1] / len(probe))  # noqa: E731
        row(f"batch of 1000, n = {n} (per advice)", per_advice(per_call(lambda: ours.advise_batch(probe), 1, 5)),
            per_advice(per_call(lambda: sk.predict(probe, return_std=True), 1, 5)))
    n = 100_000
    x, y = data(n)
    t = time.perf_counter()
    local = tag_rs.GpTeacher.fit(x, y, dict(fixed, local={}))
    fit_s = time.perf_counter() - t
    s = probe[0]
    row(f"one advice, n = {n} (local GP; fit {fit_s:.1f} s)", per_call(lambda: local.advise(s), 2000), None)


if __name__ == "__main__":
    main()
