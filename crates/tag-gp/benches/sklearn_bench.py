"""scikit-learn on the same work as benches/gp.rs, for ratios measured in the same session.

    /tmp/skvenv/bin/python crates/tag-gp/benches/sklearn_bench.py

Fit: RBF(1.0) + WhiteKernel(1e-2), shared hyperparameters (2-D y), L-BFGS-B limited to 10 iterations.
Predict: one state with return_std=True, and a batch of 1000.
"""
import time
import warnings

warnings.filterwarnings("ignore")  # ConvergenceWarning: the noise of this smooth data sits at its lower bound

import numpy as np
import scipy
import sklearn
from scipy.optimize import minimize
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, WhiteKernel

try:
    from threadpoolctl import threadpool_info
    BLAS = ", ".join(f"{i['internal_api']} {i.get('version')} ({i['num_threads']} threads)" for i in threadpool_info())
except Exception:  # noqa: BLE001
    BLAS = "unknown"

NFEV = []


def opt10(obj_func, initial_theta, bounds):
    res = minimize(obj_func, initial_theta, method="L-BFGS-B", jac=True, bounds=bounds, options={"maxiter": 10})
    NFEV.append(res.nfev)
    return res.x, res.fun


def data(n, dim, m):
    i = np.arange(n, dtype=float)[:, None]
    d = np.arange(dim, dtype=float)[None, :]
    x = np.sin(0.1 * i * (d + 1) + 0.7 * d)
    s = x.sum(axis=1, keepdims=True)
    c = np.arange(m, dtype=float)[None, :]
    return x, np.sin(s * (c + 1) / dim)


def best_of(f, reps):
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    return min(ts), float(np.median(ts))


print(f"scikit-learn {sklearn.__version__}, numpy {np.__version__}, scipy {scipy.__version__}, BLAS: {BLAS}")
for n, dim, m, reps in [(1000, 17, 6, 5), (50, 4, 2, 50)]:
    x, y = data(n, dim, m)
    mk = lambda: GaussianProcessRegressor(kernel=RBF(1.0) + WhiteKernel(1e-2), optimizer=opt10, alpha=1e-10)
    NFEV.clear()
    tmin, tmed = best_of(lambda: mk().fit(x, y), reps)
    print(f"fit n={n} d={dim} m={m} shared 10 iter: min {tmin*1e3:.2f} ms, median {tmed*1e3:.2f} ms, nfev {NFEV[-1]}")
    gp = mk().fit(x, y)
    q = np.cos(0.33 * np.arange(dim) + 0.1)[None, :]
    tmin, tmed = best_of(lambda: gp.predict(q, return_std=True), 2000 if n == 50 else 500)
    print(f"predict one state n={n}: min {tmin*1e6:.1f} us, median {tmed*1e6:.1f} us")
    if n == 1000:
        ii = np.arange(1000, dtype=float)[:, None]
        dd = np.arange(dim, dtype=float)[None, :]
        qs = np.sin(0.05 * ii * (dd + 2) + 0.3)
        tmin, tmed = best_of(lambda: gp.predict(qs, return_std=True), 10)
        print(f"predict batch 1000 n={n}: min {tmin*1e3:.2f} ms, median {tmed*1e3:.2f} ms")
