"""The Python front door, fuzzed: every entry point called with hostile arguments (NaN, ±inf, huge and tiny
numbers, wrong shapes, wrong types, empty arrays) either returns or raises ``ValueError``, ``OSError`` or
``TypeError`` (PyO3's for a wrong Python type). Never a ``PanicException`` (a ``BaseException``, which
``except Exception`` does not catch), never a crash. Seeded: the same cases every run."""

import numpy as np
import pytest

import tag_rs

ALLOWED = (ValueError, OSError, TypeError)
CASES = 300

HOSTILE_SCALARS = [0.0, -0.0, 1.0, -1.0, 0.5, 1e-17, 5e-324, 1e308, -1e308, float("nan"), float("inf"),
                   -float("inf"), 2**63, -(2**63), 10**30]


def hostile_array(rng, shape_hint):
    """An array that is sometimes right, often wrong: its shape, dtype or values."""
    kind = rng.integers(0, 7)
    shape = list(shape_hint)
    if kind == 0:
        return np.zeros([0] + shape[1:])
    if kind == 1:
        shape[rng.integers(0, len(shape))] += int(rng.integers(1, 3))
    if kind == 2:
        return rng.normal(size=shape[-1:])
    if kind == 3:
        return [["a"] * shape[-1]]
    a = rng.normal(size=shape) * 10.0 ** rng.integers(-3, 4)
    if kind == 4:
        a.flat[rng.integers(0, a.size)] = HOSTILE_SCALARS[rng.integers(0, len(HOSTILE_SCALARS))]
    if kind == 5:
        a = a.astype(np.float32)
    return a


def call(f, *args, **kwargs):
    try:
        return f(*args, **kwargs)
    except ALLOWED:
        return None
    except BaseException as e:  # a PanicException or anything else is the bug this test looks for
        pytest.fail(f"{type(e).__name__} from {getattr(f, '__name__', f)}: {e}")


@pytest.fixture(scope="module")
def teacher(root):
    d = tag_rs.demos.load(root / "data/demos/sparse-reach-L10.jsonl")
    return tag_rs.GpTeacher.fit(d["states"], d["actions"]), d


def test_teacher_fit_and_advice_take_any_input(teacher):
    t, d = teacher
    rng = np.random.default_rng(42)
    configs = [None, {"fit": {"n_restarts": 10**12}}, {"fit": {"max_iters": 0}}, {"kernel": {"length_scale": -1.0}},
               {"kernel": {"length_scale": float("nan")}}, {"noise": {"fixed": 0.0}}, {"mode": "shared"},
               {"local": {"leaf_size": 1}}, {"local": {"leaf_size": 10**9}}, {"fit": {"tol_grad": -1.0}}, []]
    for _ in range(CASES // 3):
        n = int(rng.integers(1, 12))
        call(tag_rs.GpTeacher.fit, hostile_array(rng, (n, 4)), hostile_array(rng, (n, 2)),
             configs[rng.integers(0, len(configs))])
        rows = hostile_array(rng, (1, 4))
        row = rows[0] if rng.integers(0, 2) and len(rows) else hostile_array(rng, (4,))
        call(t.advise, row)
        call(t.advise_batch, hostile_array(rng, (3, 4)))


def test_guided_policy_takes_any_input(teacher):
    t, d = teacher
    rng = np.random.default_rng(7)
    pick = lambda: HOSTILE_SCALARS[rng.integers(0, len(HOSTILE_SCALARS))]  # noqa: E731
    for _ in range(CASES):
        kw = dict(beta=pick(), t_gp=pick(), t_r=pick(), delta=pick() if rng.integers(0, 3) else [pick(), pick()],
                  low=[pick(), pick()] if rng.integers(0, 2) else [-1.0, -1.0],
                  high=[pick(), pick()] if rng.integers(0, 2) else [1.0, 1.0], seed=int(rng.integers(0, 2**63)))
        g = call(tag_rs.GuidedPolicy, t, **kw)
        if g is None:
            continue
        s = hostile_array(rng, (4,))
        call(g.decide, s, pick(), hostile_array(rng, (2,)))
        call(g.decide_batch, hostile_array(rng, (3, 4)), pick(), hostile_array(rng, (3, 2)))
        call(tag_rs.shaped_reward, pick(), bool(rng.integers(0, 2)), pick())


def test_envs_and_demo_files_take_any_input(tmp_path):
    import gymnasium as gym

    rng = np.random.default_rng(3)
    for i in range(CASES // 10):
        size = [0, 1, 10, 2**40, -3, 10.5, -(2**70)][rng.integers(0, 7)]
        env = call(gym.make, "tag_rs/SparseReach-v0", size=size)
        if env is not None:
            call(env.reset, seed=int(rng.integers(0, 2**31)))
            for _ in range(3):
                call(env.step, hostile_array(rng, (2,)))
        p = tmp_path / f"demo-{i}.jsonl"
        p.write_bytes(rng.integers(0, 256, size=int(rng.integers(0, 400)), dtype=np.uint8).tobytes())
        call(tag_rs.demos.load, p)


def test_a_panic_in_rust_is_a_runtime_error_that_except_exception_catches():
    from tag_rs import _tag_rs

    try:
        _tag_rs._panic_for_tests()
    except Exception as e:  # noqa: BLE001 - the point: a plain `except Exception` sees it
        assert isinstance(e, RuntimeError) and "a deliberate panic" in str(e), repr(e)
    else:
        pytest.fail("no error")
