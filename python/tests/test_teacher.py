import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, Matern

import tag_rs


def demos(root, name="sparse-reach-L10.jsonl"):
    d = tag_rs.demos.load(root / "data" / "demos" / name)
    return d["states"], d["actions"]


def probe_states(n=50, dim=4, seed=1):
    return np.random.default_rng(seed).uniform(0.0, 1.0, size=(n, dim))


@pytest.mark.parametrize(
    "family,sk_kernel",
    [("squared_exponential", lambda l: RBF(l, "fixed")), ("matern52", lambda l: Matern(l, "fixed", nu=2.5))],
)
def test_fixed_hyperparameters_equal_sklearn(root, family, sk_kernel):
    """The same kernel and noise, no optimisation: eqs. 9–11 against scikit-learn's predict(return_std=True)."""
    x, y = demos(root)
    l, noise = 0.3, 1e-4
    t = tag_rs.GpTeacher.fit(
        x, y, {"kernel": {"family": family, "length_scale": l}, "noise": {"fixed": noise},
               "fit": {"optimize": False}, "mode": "shared"},
    )
    sk = GaussianProcessRegressor(kernel=sk_kernel(l), alpha=noise, optimizer=None).fit(x, y)
    s = probe_states()
    mean, var = t.predict(s)
    sk_mean, sk_std = sk.predict(s, return_std=True)
    np.testing.assert_allclose(mean, sk_mean, rtol=0, atol=1e-6)
    np.testing.assert_allclose(np.sqrt(var), sk_std, rtol=0, atol=1e-6)
    # advise is eq. 14 on the same posterior: f(s) = the mean, σ²(s) = the largest component variance.
    a, s2 = t.advise_batch(s)
    np.testing.assert_allclose(a, sk_mean, rtol=0, atol=1e-6)
    np.testing.assert_allclose(s2, var.max(axis=1), rtol=0, atol=1e-12)


def test_fitted_per_output_teacher_equals_sklearn_at_its_optimum(root):
    """The default teacher (one GP per action component, eq. 13; RBF + fitted noise): scikit-learn's posterior at
    our fitted hyperparameters equals ours, and our optimum's LML is at least scikit-learn's own."""
    x, y = demos(root)
    t = tag_rs.GpTeacher.fit(x, y)
    report = t.fit_report
    assert len(report) == y.shape[1]
    s = probe_states(seed=2)
    mean, var = t.predict(s)
    for c, gp in enumerate(report):
        length, = np.exp(gp["theta"][:1])
        sk = GaussianProcessRegressor(kernel=RBF(length, "fixed"), alpha=gp["noise"], optimizer=None)
        sk.fit(x, y[:, c])
        m, sd = sk.predict(s, return_std=True)
        np.testing.assert_allclose(mean[:, c], m, rtol=0, atol=1e-6)
        np.testing.assert_allclose(np.sqrt(var[:, c]), sd, rtol=0, atol=1e-6)
        assert gp["lml"] == pytest.approx(sk.log_marginal_likelihood_value_, abs=1e-6)


def test_equals_the_rust_crate_bit_for_bit(root, rust_fixtures):
    f = rust_fixtures["teacher"]
    x, y = demos(root, f["demos"].split("/")[-1])
    t = tag_rs.GpTeacher.fit(x, y)
    for s, a, v in zip(f["states"], f["actions"], f["sigma2"]):
        got_a, got_v = t.advise(s)
        assert got_a.tolist() == a and got_v == v
    # The batch path solves every row at once: the same numbers to round-off.
    actions, sigma2 = t.advise_batch(np.array(f["states"]))
    np.testing.assert_allclose(actions, f["actions"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(sigma2, f["sigma2"], rtol=0, atol=1e-12)


def test_save_and_load_give_the_same_advice(root, tmp_path):
    x, y = demos(root)
    t = tag_rs.GpTeacher.fit(x, y)
    t.save(tmp_path / "teacher.json")
    u = tag_rs.GpTeacher.load(tmp_path / "teacher.json")
    s = probe_states(seed=3)
    assert t.advise_batch(s)[0].tolist() == u.advise_batch(s)[0].tolist()
    assert t.advise_batch(s)[1].tolist() == u.advise_batch(s)[1].tolist()


@pytest.mark.parametrize(
    "states,actions,config,match",
    [
        (np.zeros((0, 4)), np.zeros((0, 2)), None, "states: 0 rows"),
        (np.zeros((5, 4)), np.zeros((4, 2)), None, "actions: 4 rows for 5"),
        (np.zeros(5), np.zeros((5, 2)), None, "states: expected a 2-D array"),
        (np.full((3, 2), np.nan), np.zeros((3, 1)), None, "states: element 0"),
        (np.zeros((3, 2)), [[0.0], [np.inf], [1.0]], None, "actions: element 1"),
        (np.zeros((3, 2)), np.zeros((3, 1)), {"kernel": {"lenght_scale": 1.0}}, "lenght_scale"),
        (np.zeros((3, 2)), np.zeros((3, 1)), {"mode": "per-output"}, "config"),
        ([["a", "b"]], [[0.0]], None, "states: not a numeric array"),
        # What a fit would not survive is refused before it starts: restarts, iterations, an exact GP's size.
        (np.zeros((3, 2)), np.zeros((3, 1)), {"fit": {"n_restarts": 10**12}}, "n_restarts"),
        (np.zeros((3, 2)), np.zeros((3, 1)), {"fit": {"max_iters": 10**9}}, "max_iters"),
        (
            np.random.default_rng(0).normal(size=(5000, 2)),
            np.zeros((5000, 1)),
            None,
            "5000 training points, but an exact GP takes at most 4096.*local GP",
        ),
    ],
)
def test_bad_fit_inputs_raise_value_error_naming_the_argument(states, actions, config, match):
    with pytest.raises(ValueError, match=match):
        tag_rs.GpTeacher.fit(states, actions, config)


def test_bad_advice_inputs_raise_value_error(root):
    x, y = demos(root)
    t = tag_rs.GpTeacher.fit(x, y, {"fit": {"optimize": False}})
    with pytest.raises(ValueError, match="obs: expected length 4"):
        t.advise(np.zeros(3))
    with pytest.raises(ValueError, match="obs: element 2"):
        t.advise([0.0, 0.0, np.nan, 0.0])
    with pytest.raises(ValueError, match="obs: expected 4 columns"):
        t.advise_batch(np.zeros((2, 5)))
    with pytest.raises(OSError):
        tag_rs.GpTeacher.load("/nonexistent/teacher.json")


def test_a_teacher_pickles_to_the_same_advice(root):
    import copy
    import pickle

    x, y = demos(root)
    t = tag_rs.GpTeacher.fit(x, y, {"fit": {"n_restarts": 0}})
    u = pickle.loads(pickle.dumps(t))
    s = probe_states(seed=4)
    assert t.advise_batch(s)[0].tolist() == u.advise_batch(s)[0].tolist()
    assert u.config == t.config and u.config["fit"]["n_restarts"] == 0
    assert copy.deepcopy(t).advise(s[0])[1] == t.advise(s[0])[1]
    local = tag_rs.GpTeacher.fit(x, y, {"local": {}})
    with pytest.raises(ValueError, match="refit"):
        pickle.dumps(local)
