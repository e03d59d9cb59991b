"""tag_rs.sb3: Stable-Baselines3's SAC, TD3 and DDPG with TAG around them. Skipped where SB3 is not installed,
except in CI (TAG_RS_REQUIRE_SB3=1), where a missing SB3 is a failure."""

import inspect
import os
import pydoc

import gymnasium as gym
import numpy as np
import pytest

if os.environ.get("TAG_RS_REQUIRE_SB3"):
    import stable_baselines3  # noqa: F401
else:
    pytest.importorskip("stable_baselines3")

import torch
from stable_baselines3 import DDPG, PPO, SAC, TD3
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.evaluation import evaluate_policy

import tag_rs
from tag_rs.sb3 import TagDDPG, TagEvalCallback, TagPPO, TagSAC, TagTD3

torch.set_num_threads(1)
ENV = "tag_rs/SparseReachFixed-v0"  # the target at the centre: the reading under which the GP teacher is confident
def settings(**over):
    """The tables' learner settings (64-64 nets, batch 64, warm-up 200, lr 1e-3, γ 0.99), a fresh dict per learner
    (SB3 writes into its policy_kwargs)."""
    s = dict(policy_kwargs=dict(net_arch=[64, 64]), batch_size=64, learning_starts=200, learning_rate=1e-3,
             gamma=0.99, verbose=0)
    s.update(over)
    return s


@pytest.fixture(scope="module")
def teacher(root):
    d = tag_rs.demos.load(root / "data/demos/sparse-reach-fixed-L10.jsonl")
    return tag_rs.GpTeacher.fit(d["states"], d["actions"])


def test_tag_sac_beats_sac_at_a_small_budget(teacher):
    """1000 steps on sparse-reach L = 10 (fixed target), 4 seeds each, the same SB3 settings for both. Measured
    (2026-12-21, AMD EPYC, torch 2.16 on 1 thread): TagSAC 17.8, 33.1, 98.3, 38.2 (mean 47), SAC 12.1, 23.5, 2.4,
    17.8 (mean 14); the teacher acted on ≈ 20 % of the steps."""
    tag, sac = [], []
    for seed in range(4):
        m = TagSAC("MlpPolicy", gym.make(ENV, size=10), teacher=teacher, seed=seed, **settings())
        m.learn(1000, callback=TagEvalCallback(gym.make(ENV, size=10), eval_freq=200, n_eval_episodes=10, verbose=0))
        assert m.tag_stats()["ratio"] > 0.05
        tag.append(evaluate_policy(m, gym.make(ENV, size=10), n_eval_episodes=20)[0])
        b = SAC("MlpPolicy", gym.make(ENV, size=10), seed=seed, **settings()).learn(1000)
        sac.append(evaluate_policy(b, gym.make(ENV, size=10), n_eval_episodes=20)[0])
    print(f"TagSAC {np.round(tag, 1)} (mean {np.mean(tag):.1f}); SAC {np.round(sac, 1)} (mean {np.mean(sac):.1f})")
    assert np.mean(tag) >= 25.0
    assert np.mean(tag) > np.mean(sac)


PPO_SETTINGS = dict(policy_kwargs=dict(net_arch=[64, 64]), learning_rate=1e-3, gamma=0.99, n_steps=500,
                    batch_size=100, verbose=0)


def test_tag_ppo_beats_ppo_at_a_small_budget(teacher):
    """3000 steps on sparse-reach L = 10 (fixed target), 4 seeds each, the same SB3 settings for both. Measured
    (2026-12-21, AMD EPYC, torch 2.16 on 1 thread): TagPPO 98.5 on every seed, PPO 53.4, 8.8, 28.7, 68.5 (mean
    40); the teacher acted on ≈ 20 % of the steps. At 2000 steps: TagPPO mean 59, PPO 32."""
    tag, ppo = [], []
    for seed in range(4):
        m = TagPPO("MlpPolicy", gym.make(ENV, size=10), teacher=teacher, seed=seed, **PPO_SETTINGS)
        m.learn(3000, callback=TagEvalCallback(gym.make(ENV, size=10), eval_freq=500, n_eval_episodes=10, verbose=0))
        assert m.tag_stats()["ratio"] > 0.05
        tag.append(evaluate_policy(m, gym.make(ENV, size=10), n_eval_episodes=20)[0])
        b = PPO("MlpPolicy", gym.make(ENV, size=10), seed=seed, **PPO_SETTINGS).learn(3000)
        ppo.append(evaluate_policy(b, gym.make(ENV, size=10), n_eval_episodes=20)[0])
    print(f"TagPPO {np.round(tag, 1)} (mean {np.mean(tag):.1f}); PPO {np.round(ppo, 1)} (mean {np.mean(ppo):.1f})")
    assert np.mean(tag) >= 70.0
    assert np.mean(tag) > np.mean(ppo)


class _RolloutCheck(BaseCallback):
    """At the end of each collection, before PPO's update: the stored actions and their stored log-probabilities
    against the teacher's advice and the policy that collected them."""

    def __init__(self, teacher, delta):
        super().__init__()
        self.teacher, self.delta, self.checked = teacher, delta, 0

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        buf = self.model.rollout_buffer
        obs = buf.observations[:, 0].astype(np.float64)
        actions = self.model.policy.unscale_action(buf.actions[:, 0]) if self.model.policy.squash_output \
            else buf.actions[:, 0].astype(np.float64)
        f, _ = self.teacher.advise_batch(obs)
        assert np.all(np.abs(actions - np.clip(f, -1, 1)) <= self.delta + 1e-5)  # eq. 15's δ-box around f(s)
        assert np.any(np.abs(actions) > 1 - 1e-3)  # some on the box's edge (f(s) beyond it, clipped)
        with torch.no_grad():
            _, logp, _ = self.model.policy.evaluate_actions(torch.as_tensor(buf.observations[:, 0]),
                                                            torch.as_tensor(buf.actions[:, 0]))
        np.testing.assert_allclose(buf.log_probs[:, 0], logp.numpy(), rtol=1e-5, atol=1e-5)  # ρ = 1 at the start
        self.checked += 1


@pytest.mark.parametrize("policy", [{}, dict(use_sde=True, policy_kwargs=dict(net_arch=[64, 64], squash_output=True))],
                         ids=["gaussian", "gsde-squashed"])
def test_tag_ppo_rollout_holds_the_teachers_actions_and_their_log_probs(teacher, policy):
    """With β = 1, T_r = ∞ and a T_gp no σ² reaches, the teacher acts at every step: every action in the rollout
    is in the δ-box around f(s) (eq. 15) and its stored log π(a|s) is the collecting policy's (eq. 22), also for
    a tanh-squashed policy, whose log-probability at the box's edge is the delicate case."""
    delta = 0.05
    m = TagPPO("MlpPolicy", gym.make(ENV, size=10), teacher=teacher, beta=1.0, t_gp=1e9, t_r=np.inf, delta=delta,
               seed=0, **dict(PPO_SETTINGS, n_steps=64, batch_size=32, **policy))
    check = _RolloutCheck(teacher, delta)
    m.learn(128, callback=check)
    assert check.checked == 2
    assert m.tag_stats()["ratio"] == 1.0


def test_tag_ppo_with_beta_0_is_ppo(teacher):
    """β = 0: the teacher is never consulted (ξ < 0 never holds) and TagPPO is PPO, parameter for parameter, for
    the same seed; the guided policy draws from its own RNG, not torch's."""
    kw = dict(PPO_SETTINGS, n_steps=64, batch_size=32)
    m = TagPPO("MlpPolicy", gym.make(ENV, size=10), teacher=teacher, beta=0.0, seed=3, **kw).learn(128)
    b = PPO("MlpPolicy", gym.make(ENV, size=10), seed=3, **kw).learn(128)
    assert m.tag_stats()["guided"] == 0
    for x, y in zip(m.policy.parameters(), b.policy.parameters()):
        assert torch.equal(x, y)


@pytest.mark.parametrize("cls", [TagSAC, TagTD3, TagDDPG])
def test_the_buffer_stores_the_executed_action_and_the_shaped_reward(teacher, cls):
    """With β = 1, T_r = ∞ and a T_gp no σ² reaches, the teacher acts at every step: every stored action is
    inside the δ-box around f(s) (eq. 15) and every stored reward carries the bonus c (eq. 24)."""
    c, delta = 1000.0, 0.05
    m = cls("MlpPolicy", gym.make(ENV, size=10), teacher=teacher, beta=1.0, t_gp=1e9, t_r=np.inf, delta=delta,
            c=c, seed=0, **settings(learning_starts=50))
    m.learn(120)
    n = m.replay_buffer.pos
    obs = m.replay_buffer.observations[:n, 0].astype(np.float64)
    stored = m.policy.unscale_action(m.replay_buffer.actions[:n, 0])
    f, _ = teacher.advise_batch(obs)
    assert np.all(np.abs(stored - np.clip(f, -1, 1)) <= delta + 1e-5)
    assert np.all(m.replay_buffer.rewards[:n, 0] >= c - 1.0)  # an env step pays at least −0.5
    assert m.tag_stats()["ratio"] == 1.0


def test_kappa_at_t_r_turns_the_teacher_off(teacher):
    m = TagSAC("MlpPolicy", gym.make(ENV, size=10), teacher=teacher, beta=1.0, t_gp=1e9, t_r=80.0, seed=0,
               **settings())
    m.tag_kappa = 90.0
    m.learn(100)
    assert m.tag_stats()["guided"] == 0


@pytest.mark.parametrize("cls", [TagSAC, TagPPO])
def test_save_and_load_keep_the_teacher(teacher, tmp_path, cls):
    kw = settings() if cls is TagSAC else dict(PPO_SETTINGS, n_steps=32, batch_size=16)
    m = cls("MlpPolicy", gym.make(ENV, size=10), teacher=teacher, seed=0, **kw)
    m.learn(50)
    m.save(tmp_path / "tag")
    n = cls.load(tmp_path / "tag", env=gym.make(ENV, size=10))
    s = np.full(4, 0.3)
    assert n.tag_teacher.advise(s)[1] == teacher.advise(s)[1]
    assert n.tag_params == m.tag_params and n.tag_c == m.tag_c
    n.learn(20)
    assert n.tag_stats()["steps"] > 0


def test_bad_tag_arguments_raise_value_error(teacher):
    with pytest.raises(ValueError, match="beta"):
        TagSAC("MlpPolicy", gym.make(ENV, size=10), teacher=teacher, beta=2.0)
    with pytest.raises(ValueError, match="teacher"):
        TagSAC("MlpPolicy", gym.make(ENV, size=10), teacher="not a teacher")
    with pytest.raises(ValueError, match="t_gp"):
        TagPPO("MlpPolicy", gym.make(ENV, size=10), teacher=teacher, t_gp=-1.0)
    with pytest.raises(ValueError, match="c: 1.0; TagPPO takes no shaping"):
        TagPPO("MlpPolicy", gym.make(ENV, size=10), teacher=teacher, c=1.0)


def test_the_tag_counts_reach_sb3s_logger_and_are_read_without_reset(teacher, tmp_path):
    """SB3's progress.csv holds the four tag/* columns at its log interval; tag_stats() reads without resetting,
    tag_reset_stats() resets."""
    import csv

    from stable_baselines3.common.logger import configure

    m = TagSAC("MlpPolicy", gym.make(ENV, size=10), teacher=teacher, beta=1.0, t_gp=1e9, t_r=np.inf, seed=0,
               **settings(learning_starts=20))
    m.set_logger(configure(str(tmp_path), ["csv"]))
    m.learn(100, log_interval=1)  # an episode is at most 20 steps: a row per episode
    rows = list(csv.DictReader(open(tmp_path / "progress.csv")))
    assert rows, "no row logged"
    for k in ("tag/guided_ratio", "tag/asked_ratio", "tag/confident_ratio", "tag/kappa"):
        assert k in rows[-1] and rows[-1][k] != "", (k, rows[-1].keys())
    assert float(rows[-1]["tag/guided_ratio"]) == 1.0 and float(rows[-1]["tag/asked_ratio"]) == 1.0
    first, second = m.tag_stats(), m.tag_stats()
    assert first == second and first["steps"] == 100
    m.tag_reset_stats()
    assert m.tag_stats()["steps"] == 0


def test_sb3s_own_eval_callback_sets_kappa(teacher):
    from stable_baselines3.common.callbacks import EvalCallback

    m = TagSAC("MlpPolicy", gym.make(ENV, size=10), teacher=teacher, seed=0, **settings(learning_starts=20))
    cb = EvalCallback(gym.make(ENV, size=10), eval_freq=40, n_eval_episodes=2, verbose=0)
    m.learn(100, callback=[cb])
    assert np.isfinite(cb.last_mean_reward)
    assert m.tag_kappa == cb.last_mean_reward and m.tag_stats()["kappa"] == cb.last_mean_reward


def test_a_finite_t_r_without_an_eval_callback_warns_once(teacher):
    m = TagSAC("MlpPolicy", gym.make(ENV, size=10), teacher=teacher, seed=0, **settings(learning_starts=20))
    with pytest.warns(UserWarning, match="no EvalCallback"):
        m.learn(30)
    import warnings

    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        m.learn(10)  # once per model
        TagSAC("MlpPolicy", gym.make(ENV, size=10), teacher=teacher, t_r=np.inf, seed=0,
               **settings(learning_starts=20)).learn(10)  # T_r = ∞: nothing to warn about
    assert not [w for w in seen if "no EvalCallback" in str(w.message)]


class _DictObs(gym.ObservationWrapper):
    def __init__(self, env):
        super().__init__(env)
        self.observation_space = gym.spaces.Dict({"s": env.observation_space})

    def observation(self, obs):
        return {"s": obs}


class _DiscreteActions(gym.ActionWrapper):
    def __init__(self, env):
        super().__init__(env)
        self.action_space = gym.spaces.Discrete(4)

    def action(self, a):
        return np.array([[1, 0], [-1, 0], [0, 1], [0, -1]][a], dtype=np.float32)


def test_unsupported_spaces_and_a_teacher_of_other_dimensions_fail_at_construction(teacher):
    env = gym.make(ENV, size=10)
    with pytest.raises(ValueError, match="observation space Dict.*Box"):
        TagSAC("MultiInputPolicy", _DictObs(env), teacher=teacher)
    with pytest.raises(ValueError, match="action space Discrete.*Box"):
        TagPPO("MlpPolicy", _DiscreteActions(env), teacher=teacher)
    rng = np.random.default_rng(0)
    other_states = tag_rs.GpTeacher.fit(rng.normal(size=(20, 3)), rng.normal(size=(20, 2)))
    with pytest.raises(ValueError, match="teacher: fitted on 3-dimensional states.*has 4 dimensions"):
        TagSAC("MlpPolicy", env, teacher=other_states)
    other_actions = tag_rs.GpTeacher.fit(rng.normal(size=(20, 4)), rng.normal(size=(20, 1)))
    with pytest.raises(ValueError, match="teacher: fitted on 1-dimensional actions.*has 2 dimensions"):
        TagPPO("MlpPolicy", env, teacher=other_actions)


def test_the_classes_report_their_module():
    for cls in (TagSAC, TagTD3, TagDDPG, TagPPO, TagEvalCallback):
        assert cls.__module__ == "tag_rs.sb3", cls
    assert "env's units" in TagSAC.__doc__ and "env's units" in TagPPO.__doc__


@pytest.mark.parametrize("cls,base", [(TagSAC, SAC), (TagTD3, TD3), (TagDDPG, DDPG), (TagPPO, PPO)])
def test_help_shows_tags_and_the_learners_own_arguments(cls, base):
    """The SB3 arguments reach the learner through **kwargs; the signature help() prints names each of them."""
    shown = inspect.signature(cls).parameters
    own = [p for p in inspect.signature(base.__init__).parameters if p not in ("self", "policy", "env")]
    assert list(shown)[:3] == ["policy", "env", "teacher"] and {"beta", "t_gp", "t_r", "delta"} <= set(shown)
    assert set(own) <= set(shown), set(own) - set(shown)
    assert shown["learning_rate"].default == inspect.signature(base.__init__).parameters["learning_rate"].default
    arg = "n_steps" if cls is TagPPO else "buffer_size"
    assert f"{arg}: int = " in pydoc.render_doc(cls)
