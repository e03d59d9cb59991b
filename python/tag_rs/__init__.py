"""TAG for Python: the teacher-advice mechanism of *TAG: Teacher-Advice Mechanism With Gaussian Process for
Reinforcement Learning* (IEEE TNNLS, 2023), computed by the tag-rs Rust crates.

- :class:`GpTeacher` — the GP teacher (eqs. 13–14): fit on demonstration states and actions, then
  ``advise(obs) -> (f(s), σ²(s))``.
- :class:`GuidedPolicy` — eq. 16: the teacher's action, drawn from the δ-box of eq. 15, when σ²(s) < T_gp,
  ξ < β and κ < T_r; the agent's otherwise.
- :func:`shaped_reward` — eq. 24: r⁺ = r + c·1{guided}, for value-based learners.
- :mod:`tag_rs.envs` — sparse-reach and the delayed-reward wrapper as Gymnasium envs
  (``gymnasium.make("tag_rs/SparseReach-v0", size=30)`` after ``import tag_rs``).
- :mod:`tag_rs.demos` — demonstration files: load the repository's, record new ones.
- :mod:`tag_rs.sb3` — Stable-Baselines3's SAC, TD3, DDPG and PPO with TAG around them (``import tag_rs.sb3``; needs
  stable-baselines3).

Errors from Rust arrive as ``ValueError`` (bad input; the message says what to change) or ``OSError`` (files).
"""

from ._tag_rs import GpTeacher, GuidedPolicy, __version__, shaped_reward
from . import demos, envs

envs.register_envs()

__all__ = ["GpTeacher", "GuidedPolicy", "shaped_reward", "demos", "envs", "__version__"]
