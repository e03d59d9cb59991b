"""examples/python/ runs: each script at a small budget, in a fresh interpreter, from another directory (the
scripts find the repository's files themselves). Skipped without SB3 (or MuJoCo), except in CI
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
