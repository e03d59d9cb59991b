"""Stable-Baselines3's learners with TAG around them: ``TagSAC``, ``TagTD3``, ``TagDDPG`` and ``TagPPO``.

Each is SB3's learner with the changes of Algorithm 1, as TAG wraps an agent that never knows a teacher exists:

- the action collected at each step is the guided policy's (eq. 16): the teacher's action, drawn from the δ-box
  of eq. 15 around f(s), when σ²(s) < T_gp, ξ < β and κ < T_r; the learner's own action otherwise. The buffer
  stores the action that was executed;
- value-based learners (SAC, TD3, DDPG): the reward stored for a step whose action came from the teacher is
  r + c (eq. 24);
- PPO (policy-based): no shaping; a teacher's action enters the rollout with its log-probability under the
  policy that collected the rollout, so the update is eq. 22's gradient on the guided policy's data with no
  importance weight toward the guided policy (ρ = 1 for that action in the first minibatch), as our Rust
  TAG-PPO does.

κ is the learner's average test return at its last evaluation: an ``EvalCallback`` passed to ``learn`` (SB3's
own, or ``TagEvalCallback``) sets it from its last mean reward; before the first evaluation κ = −∞, so the teacher
is consulted. With a finite T_r and no evaluation callback, ``learn`` warns once: κ would never be set and the T_r
gate never closes. The teacher sees the env's own observations (the demonstrations' units): VecNormalize is not
supported, and only flat Box observation and action spaces are, checked at construction with the teacher's
dimensions against the env's.

At SB3's log interval every learner records, through ``self.logger`` (stdout, ``progress.csv``, TensorBoard),
``tag/guided_ratio`` (the share of steps whose action was the teacher's), ``tag/asked_ratio`` (of steps on which
the teacher was asked: ξ < β and κ < T_r), ``tag/confident_ratio`` (of the asked steps, those with σ²(s) < T_gp)
and ``tag/kappa``, counted since learning began (or the last ``tag_reset_stats()``).

    teacher = tag_rs.GpTeacher.fit(demos["states"], demos["actions"])
    model = TagSAC("MlpPolicy", env, teacher=teacher, beta=0.5, t_gp=0.04, t_r=80.0, delta=0.1, c=1.0)
    model.learn(10_000, callback=TagEvalCallback(eval_env, eval_freq=400, n_eval_episodes=10))
"""

from __future__ import annotations

import inspect
import warnings
from typing import Any, Optional

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import DDPG, PPO, SAC, TD3
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, EvalCallback

from ._tag_rs import GpTeacher, GuidedPolicy

__all__ = ["TagSAC", "TagTD3", "TagDDPG", "TagPPO", "TagEvalCallback"]


class _Tag:
    """The TAG part shared by every learner (a mixin before SB3's class): the teacher, eq. 16's parameters, κ, and
    for value-based learners eq. 24's bonus c (``_tag_shapes``)."""

    _tag_shapes = True

    def __init__(
        self,
        policy,
        env,
        teacher: Optional[GpTeacher] = None,
        *,
        beta: float = 0.5,
        t_gp: float = 0.04,
        t_r: float = 80.0,
        delta: Any = 0.1,
        c: Optional[float] = None,
        guide_seed: int = 0,
        **kwargs,
    ):
        if teacher is not None and not isinstance(teacher, GpTeacher):
            raise ValueError(f"teacher: expected a tag_rs.GpTeacher, got {type(teacher).__name__}")
        # Before SB3's own checks (an AssertionError, or a failure at the first step of learn): an env object's
        # spaces are known now; one made from an id is checked once SB3 has made it.
        _check_spaces(getattr(env, "observation_space", None), getattr(env, "action_space", None))
        super().__init__(policy, env, **kwargs)
        _check_spaces(self.observation_space, self.action_space)
        if c is None:
            c = 1.0 if self._tag_shapes else 0.0
        elif not self._tag_shapes:
            raise ValueError(f"c: {c}; {type(self).__name__} takes no shaping bonus (eq. 22 uses the teacher's "
                             "actions, not rewards)")
        if not np.isfinite(c):
            raise ValueError(f"c: {c}; the shaping bonus of eq. 24 must be finite")
        self.tag_teacher = teacher
        self.tag_params = dict(beta=beta, t_gp=t_gp, t_r=t_r, delta=delta, seed=guide_seed)
        self.tag_c = float(c)
        self.tag_kappa = -np.inf
        self._tag_guided = None
        self._tag_policy = None
        self._tag_evals = []  # the EvalCallbacks of the current learn() call, which set κ
        self._tag_eval_seen = {}
        self._tag_warned = False
        if teacher is not None:
            self.tag_policy  # built now, so that bad parameters fail before any learning

    @property
    def tag_policy(self) -> GuidedPolicy:
        """The guided policy (eq. 16) around the teacher, over the env's action box."""
        if self._tag_policy is None:
            if self.tag_teacher is None:
                raise ValueError("teacher: none set; pass teacher=tag_rs.GpTeacher.fit(...) or set model.tag_teacher")
            _check_teacher(self.tag_teacher, self.observation_space, self.action_space)
            self._tag_policy = GuidedPolicy(
                self.tag_teacher, low=self.action_space.low, high=self.action_space.high, **self.tag_params
            )
        return self._tag_policy

    def _excluded_save_params(self):
        # The guided policy is rebuilt from the teacher and tag_params after loading (its RNG starts afresh); the
        # evaluation callbacks belong to a learn() call.
        return super()._excluded_save_params() + ["_tag_policy", "_tag_guided", "_tag_evals", "_tag_eval_seen"]

    def _init_callback(self, callback, progress_bar: bool = False) -> BaseCallback:
        callback = super()._init_callback(callback, progress_bar)
        self._tag_evals = _eval_callbacks(callback)
        self._tag_eval_seen = {id(cb): cb.last_mean_reward for cb in self._tag_evals}
        # κ set by hand (finite) is the caller's to manage: no warning then.
        if (self.tag_teacher is not None and np.isfinite(self.tag_params["t_r"]) and not self._tag_evals
                and self.tag_kappa == -np.inf and not self._tag_warned):
            self._tag_warned = True
            warnings.warn(
                f"{type(self).__name__}: t_r = {self.tag_params['t_r']} but learn() has no EvalCallback, so κ (the "
                "agent's test return) is never set and the κ < T_r gate of eq. 16 never turns the teacher off; pass "
                "callback=EvalCallback(eval_env, ...) (or TagEvalCallback), or t_r=float('inf')",
                UserWarning,
                stacklevel=3,
            )
        return callback

    def _tag_kappa_now(self) -> float:
        """κ for the next decision: an evaluation callback's newest mean reward, else the value set by hand."""
        for cb in self._tag_evals:
            v = cb.last_mean_reward
            if np.isfinite(v) and v != self._tag_eval_seen.get(id(cb)):
                self._tag_eval_seen[id(cb)] = v
                self.tag_kappa = float(v)
        return self.tag_kappa

    def dump_logs(self, *args) -> None:
        if self.tag_teacher is not None:
            for k, v in self.tag_stats().items():
                if k.endswith("_ratio") or k == "kappa":
                    self.logger.record(f"tag/{k}", v)
        super().dump_logs(*args)

    def _tag_check_env(self):
        if self._vec_normalize_env is not None:
            raise ValueError("TAG's teacher reads the env's own observations; train without VecNormalize")

    def tag_stats(self) -> dict:
        """The guided policy's counts since learning began or the last ``tag_reset_stats()``, read without
        resetting them: ``steps``, ``guided``, ``asked``, ``ratio`` (= ``guided_ratio``: guided / steps),
        ``asked_ratio`` (asked / steps), ``confident_ratio`` (guided / asked: the share of the asked states on
        which σ² < T_gp) and ``kappa`` (κ, the last evaluation's mean return)."""
        s = dict(self.tag_policy.stats())
        steps, asked = s["steps"], s["asked"]
        s["guided_ratio"] = s["guided"] / steps if steps else 0.0
        s["asked_ratio"] = asked / steps if steps else 0.0
        s["confident_ratio"] = s["guided"] / asked if asked else 0.0
        s["kappa"] = float(self.tag_kappa)
        return s

    def tag_reset_stats(self) -> None:
        """Starts the counts of ``tag_stats`` afresh."""
        self.tag_policy.take_stats()


def _eval_callbacks(cb) -> list:
    """The EvalCallbacks in a callback tree (a CallbackList, an EvalCallback's own callbacks)."""
    found = []
    if isinstance(cb, EvalCallback):
        found.append(cb)
    if isinstance(cb, CallbackList):
        for c in cb.callbacks:
            found += _eval_callbacks(c)
    return found


def _check_spaces(obs_space, action_space) -> None:
    """TAG's teacher maps a flat state vector to a flat action vector: Box spaces only."""
    if obs_space is not None and not isinstance(obs_space, spaces.Box):
        raise ValueError(
            f"observation space {obs_space}: TAG's teacher reads a flat Box observation (a vector of floats); "
            f"{type(obs_space).__name__} is not supported (a Dict space can be flattened with "
            "gymnasium.wrappers.FlattenObservation, if the teacher was fitted on the flattened vectors)"
        )
    if action_space is not None and not isinstance(action_space, spaces.Box):
        raise ValueError(
            f"action space {action_space}: TAG's teacher advises a continuous action in a Box (eq. 15's δ-box "
            f"around it); {type(action_space).__name__} is not supported"
        )


def _check_teacher(teacher: GpTeacher, obs_space, action_space) -> None:
    """The teacher's state and action dimensions against the env's (their units cannot be checked)."""
    d, m = int(np.prod(obs_space.shape)), int(np.prod(action_space.shape))
    if teacher.state_dim != d:
        raise ValueError(
            f"teacher: fitted on {teacher.state_dim}-dimensional states, but the env's observation space "
            f"{obs_space} has {d} dimensions; fit the teacher on this env's observations"
        )
    if teacher.action_dim != m:
        raise ValueError(
            f"teacher: fitted on {teacher.action_dim}-dimensional actions, but the env's action space "
            f"{action_space} has {m} dimensions; fit the teacher on this env's actions"
        )


class _TagOffPolicy(_Tag):
    """TAG around an off-policy learner: the guided action at collection, eq. 24's bonus in the replay buffer."""

    def _sample_action(self, learning_starts: int, action_noise=None, n_envs: int = 1):
        action, buffer_action = super()._sample_action(learning_starts, action_noise, n_envs)
        self._tag_check_env()
        obs = np.asarray(self._last_obs, dtype=np.float64).reshape(n_envs, -1)
        agent = np.asarray(action, dtype=np.float64).reshape(n_envs, -1)
        actions, guided, _ = self.tag_policy.decide_batch(obs, self._tag_kappa_now(), agent)
        if guided.any():
            action = actions.astype(np.asarray(action).dtype).reshape(np.shape(action))
            buffer_action = self.policy.scale_action(action)
        self._tag_guided = guided
        return action, buffer_action

    def _store_transition(self, replay_buffer, buffer_action, new_obs, reward, dones, infos) -> None:
        if self._tag_guided is not None and self.tag_c != 0.0:
            reward = reward + self.tag_c * self._tag_guided  # eq. 24: r⁺ = r + c · 1{guided}
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)


_TEACHER_UNITS = (
    "The teacher is fitted on the env's own observations and actions, in the env's units: its states are the "
    "observation vectors the env returns (no VecNormalize, no frame stacking it was not fitted on), its actions lie "
    "in the env's action box (not SB3's [−1, 1] scaling). Only the dimensions can be checked (at construction); a "
    "teacher fitted in other units gives wrong advice silently."
)


def _off_policy_doc(base) -> str:
    return (
        f"SB3's {base.__name__} with TAG (eqs. 15, 16 and 24): ``teacher`` a fitted ``tag_rs.GpTeacher``; ``beta`` "
        "β ∈ [0, 1]; ``t_gp`` T_gp; ``t_r`` T_r; ``delta`` δ (one or one per action component, in (0, 1)); ``c`` "
        "the bonus of eq. 24 (default 1); ``guide_seed`` the RNG of ξ and of eq. 15's draw; every other argument is "
        f"{base.__name__}'s. The defaults are the paper's sparse-reach setting (β = 0.5, T_gp = 0.04, T_r = 80) and "
        "ours for δ and c. " + _TEACHER_UNITS
    )


def _signature(base) -> inspect.Signature:
    """TAG's arguments and then the SB3 learner's own, keyword-only (they reach it through ``**kwargs``), so that
    ``help()`` and ``inspect.signature`` show every argument the class takes with its default."""
    tag = list(inspect.signature(_Tag.__init__).parameters.values())[1:-1]  # without self and **kwargs
    taken = {p.name for p in tag}
    sb3 = [p.replace(kind=inspect.Parameter.KEYWORD_ONLY)
           for p in list(inspect.signature(base.__init__).parameters.values())[1:]
           if p.name not in taken and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
    return inspect.Signature(tag + sb3)


class TagSAC(_TagOffPolicy, SAC):
    __doc__ = _off_policy_doc(SAC)


class TagTD3(_TagOffPolicy, TD3):
    __doc__ = _off_policy_doc(TD3)


class TagDDPG(_TagOffPolicy, DDPG):
    __doc__ = _off_policy_doc(DDPG)


# help() and inspect.signature show every argument each class takes: TAG's, then its SB3 learner's.
for _cls, _base in ((TagSAC, SAC), (TagTD3, TD3), (TagDDPG, DDPG)):
    _cls.__signature__ = _signature(_base)  # type: ignore[attr-defined]
del _cls, _base


class TagPPO(_Tag, PPO):
    """SB3's PPO with TAG (eqs. 15, 16 and 22): ``teacher`` a fitted ``tag_rs.GpTeacher``; ``beta`` β ∈ [0, 1];
    ``t_gp`` T_gp; ``t_r`` T_r; ``delta`` δ (one or one per action component, in (0, 1)); ``guide_seed`` the RNG
    of ξ and of eq. 15's draw; every other argument is PPO's. No reward shaping (no ``c``): eq. 22 is the
    policy-based learners' use of the teacher.

    SB3's rollout loop calls the policy once per step for (action, V(s), log π(a|s)). During collection TAG
    wraps that call: where eq. 16 picks the teacher, the action becomes the teacher's and its log-probability is
    recomputed under the same policy; V(s) does not depend on the action. Everything else is PPO's own loop."""

    _tag_shapes = False

    def collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps: int) -> bool:
        self._tag_check_env()
        policy, forward = self.policy, self.policy.forward

        def guided_forward(obs, deterministic: bool = False):
            actions, values, log_probs = forward(obs, deterministic)
            n = actions.shape[0]
            agent = actions.detach().cpu().numpy().astype(np.float64).reshape(n, -1)
            if policy.squash_output:  # the policy's units are [−1, 1]; the teacher's are the env's
                agent = policy.unscale_action(agent)
            states = obs.detach().cpu().numpy().astype(np.float64).reshape(n, -1)
            chosen, guided, _ = self.tag_policy.decide_batch(states, self._tag_kappa_now(), agent)
            self._tag_guided = guided
            if guided.any():
                taught = chosen[guided]
                if policy.squash_output:
                    # A tanh-squashed policy never reaches ±1 itself, and at ±1 its log-probability depends on the
                    # float precision it is computed in (SB3 clamps atanh's argument by that precision's ε), so
                    # the rollout's float32 value and the update's float64 one would differ by tens of nats. A
                    # teacher's action on the box's edge is kept 1e-6 inside it.
                    taught = np.clip(policy.scale_action(taught), -1.0 + 1e-6, 1.0 - 1e-6)
                rows = torch.as_tensor(guided, device=actions.device)
                actions, log_probs = actions.clone(), log_probs.clone()
                actions[rows] = torch.as_tensor(taught, dtype=actions.dtype, device=actions.device).reshape(
                    actions[rows].shape
                )
                # eq. 22: the teacher's action is scored by π_θ, the policy this rollout's ratios start from.
                log_probs[rows] = policy.get_distribution(obs[rows]).log_prob(actions[rows])
            return actions, values, log_probs

        policy.forward = guided_forward
        try:
            return super().collect_rollouts(env, callback, rollout_buffer, n_rollout_steps)
        finally:
            del policy.forward  # back to the class's forward


TagPPO.__doc__ += "\n\n    " + _TEACHER_UNITS
TagPPO.__signature__ = _signature(PPO)  # type: ignore[attr-defined]


class TagEvalCallback(EvalCallback):
    """SB3's ``EvalCallback`` that also sets the learner's κ (``tag_kappa``) to the mean test return after each
    evaluation: the κ < T_r gate of eq. 16 turns the teacher off once the agent's test return reaches T_r. SB3's
    own ``EvalCallback`` sets κ as well (the learner reads its last mean reward); this one sets it at once, also
    for code that reads ``tag_kappa`` between evaluations and decisions."""

    def _on_step(self) -> bool:
        go_on = super()._on_step()
        if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0 and hasattr(self.model, "tag_kappa"):
            self.model.tag_kappa = float(self.last_mean_reward)
        return go_on
