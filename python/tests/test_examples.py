"""examples/python/ runs: each script at a small budget, in a fresh interpreter, from an empty directory (they
need only the installed package). Skipped without SB3 (or MuJoCo), except in CI
(TAG_RS_REQUIRE_SB3=1)."""

import os
import re
import subprocess
import sys

import pytest

if not os.environ.get("TAG_RS_REQUIRE_SB3"):
    pytest.importorskip("stable_baselines3")


def run(root, tmp_path, script, *args):
    out = subprocess.run([sys.executable, str(root / "examples/python" / script), *args], cwd=tmp_path,
                         capture_output=True, text=True, timeout=600, env=dict(os.environ, OMP_NUM_THREADS="1"))
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


def returns(stdout):
    return {m[0]: float(m[1]) for m in re.findall(r"^(\w+): .*test return (-?[0-9.]+)", stdout, re.M)}


def test_tag_sac_sparse_reach_example(root, tmp_path):
    out = run(root, tmp_path, "tag_sac_sparse_reach.py", "300")
    assert re.search(r"teacher: .*'guided': [1-9]", out)  # the teacher acted
    assert set(returns(out)) == {"TagSAC", "SAC"}


def test_tag_sac_delayed_hopper_example(root, tmp_path):
    if not os.environ.get("TAG_RS_REQUIRE_SB3"):
        pytest.importorskip("mujoco")
    out = run(root, tmp_path, "tag_sac_delayed_hopper.py", "--expert-steps", "200", "--steps", "200", "--pairs",
              "100", "--warmup", "100")
    assert (tmp_path / "hopper-expert.zip").exists() and (tmp_path / "hopper-demos.jsonl").exists()
    assert re.search(r"teacher \(r_max [0-9.]+\): .*'guided': [1-9]", out)
    assert set(returns(out)) == {"TagSAC", "SAC"}


def test_tag_sac_mountain_car_example_reaches_the_flag_where_sac_does_not(root, tmp_path):
    """The showcase at a small budget, seed 0: by 6000 steps TagSAC drives to the flag (the expert's return is
    ≈ 89; the committed 5-seed runs reach it by 6000 steps on every seed) and SAC has not found it (it stands
    still, return ≈ 0, on 2 of the committed 5 seeds through 20 000 steps)."""
    out = run(root, tmp_path, "tag_sac_mountain_car.py", "run", "--seeds", "0", "--steps", "6000", "--out", "runs")
    got = {m[0]: float(m[1]) for m in re.findall(r"^(\w+) seed 0: test return (-?[0-9.]+)", out, re.M)}
    assert got["TagSAC"] >= 80.0, out
    assert got["TagSAC"] - got["SAC"] >= 50.0, out
    table = run(root, tmp_path, "tag_sac_mountain_car.py", "table", "runs")
    assert re.search(r"\| TagSAC \| 1 \| [0-9.]+ ± 0.0 \|", table), table
