import numpy as np
import pytest

import tag_rs


@pytest.fixture(scope="module")
def teacher(root):
    d = tag_rs.demos.load(root / "data/demos/sparse-reach-L10.jsonl")
    return tag_rs.GpTeacher.fit(d["states"], d["actions"]), d


def policy(teacher, **kw):
    args = dict(beta=1.0, t_gp=0.04, t_r=80.0, delta=0.05, low=[-1.0, -1.0], high=[1.0, 1.0], seed=7)
    args.update(kw)
    return tag_rs.GuidedPolicy(teacher, **args)


def test_confident_teacher_acts_inside_the_delta_box(teacher):
    t, d = teacher
    g = policy(t)
    s = d["states"][0]  # a demonstration state: σ²(s) is about the noise, far below T_gp
    f, s2 = t.advise(s)
    assert s2 < 0.04
    calls = []
    action, source, sigma2 = g.decide(s, 0.0, lambda o: calls.append(o) or np.zeros(2))
    assert source == "teacher" and sigma2 == s2 and not calls
    assert np.all(np.abs(action - f) <= 0.05 + 1e-12)  # eq. 15's box (f is inside [-1, 1] here)
    assert g.stats()["guided"] == 1


def test_each_gate_hands_over_to_the_agent(teacher):
    t, d = teacher
    s = d["states"][0]
    # ξ < β fails always with β = 0; κ ≥ T_r; σ²(s) ≥ T_gp with a tiny T_gp.
    for kw, kappa in (({"beta": 0.0}, 0.0), ({}, 80.0), ({"t_gp": 1e-300}, 0.0)):
        g = policy(t, **kw)
        action, source, _ = g.decide(s, kappa, np.array([0.25, -0.5]))
        assert source == "agent" and action.tolist() == [0.25, -0.5]


def test_a_nan_kappa_is_a_value_error(teacher):
    t, d = teacher
    g = policy(t)
    for call in (lambda: g.decide(d["states"][0], float("nan"), np.zeros(2)),
                 lambda: g.decide_batch(d["states"][:3], float("nan"), np.zeros((3, 2)))):
        with pytest.raises(ValueError, match="kappa"):
            call()


def test_batch_is_the_same_draws_as_one_at_a_time(teacher):
    t, d = teacher
    states = np.vstack([d["states"][:10], np.random.default_rng(0).uniform(0, 1, (10, 4))])
    agent = np.tile([0.1, 0.2], (20, 1))
    one, batch = policy(t, beta=0.5, seed=3), policy(t, beta=0.5, seed=3)
    actions, guided, sigma2 = batch.decide_batch(states, 0.0, agent)
    for i, s in enumerate(states):
        a, src, v = one.decide(s, 0.0, agent[i])
        assert a.tolist() == actions[i].tolist()
        assert (src == "teacher") == guided[i]
        assert (v is None and np.isnan(sigma2[i])) or v == sigma2[i]
    assert one.stats() == batch.stats()
    assert 0 < guided.sum() < 20


def test_shaped_reward_is_eq_24():
    assert tag_rs.shaped_reward(-0.5, True, 0.1) == -0.5 + 0.1
    assert tag_rs.shaped_reward(-0.5, False, 0.1) == -0.5
    with pytest.raises(ValueError, match="finite"):
        tag_rs.shaped_reward(float("nan"), True, 0.1)


@pytest.mark.parametrize(
    "kw,match",
    [({"beta": 1.5}, "beta"), ({"t_gp": 0.0}, "T_gp"), ({"delta": 1.0}, "delta"),
     ({"delta": [0.1, 0.1, 0.1]}, "delta"), ({"delta": 1e-17}, "spacing of f64"), ({"low": [-1.0]}, "low"),
     ({"low": [1.0, 1.0]}, "action space")],
)
def test_bad_parameters_raise_value_error(teacher, kw, match):
    with pytest.raises(ValueError, match=match):
        policy(teacher[0], **kw)
