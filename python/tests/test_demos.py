import numpy as np
import pytest

import tag_rs
from tag_rs.envs import SparseReachEnv


def test_committed_demonstrations_load(root):
    d = tag_rs.demos.load(root / "data/demos/sparse-reach-L10.jsonl")
    assert d["states"].shape == (50, 4) and d["actions"].shape == (50, 2)
    assert d["provenance"]["env"] == "SparseReach-L10"
    assert sum(len(e["states"]) for e in d["episodes"]) == 50


def test_record_save_load_round_trip(tmp_path):
    env = SparseReachEnv(size=10)

    def expert(obs):  # straight at the target, full step (the obs is (target, agent) / L)
        v = obs[:2] - obs[2:]
        return v / max(np.linalg.norm(v), 1e-12)

    rec = tag_rs.demos.record(env, expert, pairs=30, seed=11, expert="line", path=tmp_path / "d.jsonl")
    back = tag_rs.demos.load(tmp_path / "d.jsonl")
    states = np.vstack([e["states"] for e in rec["episodes"]])
    assert back["states"].tolist() == states.tolist()
    assert back["provenance"]["expert"] == "line" and back["provenance"]["seed"] == 11
    assert any(e["terminated"] for e in back["episodes"])  # the expert reaches the target
    t = tag_rs.GpTeacher.fit(back["states"], back["actions"])
    assert t.advise(back["states"][0])[1] < 0.04


def test_record_returns_what_load_returns(tmp_path):
    env = SparseReachEnv(size=10)

    def expert(obs):
        v = obs[:2] - obs[2:]
        return v / max(np.linalg.norm(v), 1e-12)

    rec = tag_rs.demos.record(env, expert, pairs=30, seed=11)
    back = tag_rs.demos.record(env, expert, pairs=30, seed=11, path=tmp_path / "d.jsonl")
    assert rec.keys() == back.keys()
    assert rec["states"].tolist() == back["states"].tolist() and rec["actions"].tolist() == back["actions"].tolist()
    assert len(rec["episodes"]) == len(back["episodes"])
    for a, b in zip(rec["episodes"], back["episodes"]):
        assert a.keys() == b.keys()
        assert (a["return"], a["full_return"], a["cut"]) == (b["return"], b["full_return"], b["cut"])


def test_a_cut_episode_is_run_to_its_end_for_its_full_return(tmp_path):
    """One pair fewer than the first episode's length cuts it; the file holds those pairs, and the episode's full
    return, of the steps run past the cut, is the one an uncut recording of it gives."""
    env = SparseReachEnv(size=10)

    def expert(obs):
        v = obs[:2] - obs[2:]
        return v / max(np.linalg.norm(v), 1e-12)

    whole = tag_rs.demos.record(env, expert, pairs=200, seed=3)["episodes"][0]
    n = len(whole["states"]) - 1
    assert not whole["cut"] and n >= 1
    tag_rs.demos.record(env, expert, pairs=n, seed=3, path=tmp_path / "cut.jsonl")
    (e,) = tag_rs.demos.load(tmp_path / "cut.jsonl")["episodes"]
    assert e["cut"] and len(e["states"]) == n
    assert e["full_return"] == float(np.sum(whole["rewards"]))


def test_bad_files_raise(tmp_path):
    with pytest.raises(OSError):
        tag_rs.demos.load(tmp_path / "missing.jsonl")
    (tmp_path / "bad.jsonl").write_text('{"kind": "pair"}\n')
    with pytest.raises(ValueError, match="line 1"):
        tag_rs.demos.load(tmp_path / "bad.jsonl")


def test_the_packaged_demonstrations_are_the_repositorys_files(root):
    """tag_rs ships data/demos/*.jsonl (its data/ holds links to them, resolved when the wheel is built), so
    load_packaged gives from any directory what load gives from the repository."""
    names = tag_rs.demos.packaged()
    assert names == sorted(p.stem for p in (root / "data/demos").glob("*.jsonl"))
    for name in names:
        mine, theirs = tag_rs.demos.load_packaged(name), tag_rs.demos.load(root / f"data/demos/{name}.jsonl")
        assert mine["states"].tolist() == theirs["states"].tolist() and mine["provenance"] == theirs["provenance"]
    with pytest.raises(ValueError, match="not in the package; the packaged files are delayed-halfcheetah-v5"):
        tag_rs.demos.load_packaged("sparse-reach-L11")
