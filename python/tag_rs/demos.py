"""Demonstration files (JSON Lines, the format of ``tag_envs::Demonstrations``): read any file (``load``), the
repository's own that ship inside the package (``load_packaged("sparse-reach-L10")``; ``packaged()`` lists them),
and write new ones from any policy, e.g. a Stable-Baselines3 model, that the Rust side and ``cargo xtask`` read
too (``record``)."""

from __future__ import annotations

import datetime
import sys
from importlib import resources
from typing import Any, Callable, Dict, List

import numpy as np

from ._tag_rs import load_demonstrations, save_demonstrations


def load(path) -> Dict[str, Any]:
    """A demonstrations file as a dict: ``states`` (n × state_dim) and ``actions`` (n × action_dim) over every
    pair, ``provenance``, and ``episodes`` (one dict per episode)."""
    return load_demonstrations(str(path))


def packaged() -> List[str]:
    """The names of the demonstration files inside the package (the repository's ``data/demos/*.jsonl``, the
    files the tables' teachers are fitted on): ``sparse-reach-L{10..50}``, ``sparse-reach-fixed-L{10..50}`` and
    ``delayed-{hopper,walker2d,halfcheetah}-v5``."""
    return sorted(f.name[: -len(".jsonl")] for f in resources.files(__package__).joinpath("data").iterdir()
                  if f.name.endswith(".jsonl"))


def load_packaged(name: str) -> Dict[str, Any]:
    """``load`` of the package's demonstration file ``name`` (one of ``packaged()``, e.g. ``"sparse-reach-L10"``:
    the 50 expert pairs of Table I's L = 10 teacher), from wherever tag_rs is installed."""
    names = packaged()
    if name not in names:
        raise ValueError(f"demonstrations {name!r}: not in the package; the packaged files are {', '.join(names)}")
    with resources.as_file(resources.files(__package__).joinpath("data", f"{name}.jsonl")) as path:
        return load(path)


def record(
    env,
    policy: Callable[[np.ndarray], Any],
    pairs: int,
    seed: int = 0,
    expert: str = "python policy",
    path=None,
) -> Dict[str, Any]:
    """Runs ``policy(obs) -> action`` on the Gymnasium ``env`` for ``pairs`` state–action pairs, episode ``i``
    reset with seed ``seed + i``. The last episode is cut at ``pairs`` and then run to its end unrecorded, for its
    full return (``full_return``: the r_max of T_r = 0.8 r_max counts whole episodes), as the Rust recorder does. With
    an SB3 model: ``policy=lambda o: model.predict(o, deterministic=True)[0]``. Writes the file when ``path`` is
    given. Returns what ``load`` returns: ``states`` and ``actions`` over every pair, ``provenance`` and
    ``episodes``."""
    if pairs < 1:
        raise ValueError(f"pairs: {pairs}; record at least 1 pair")
    def act(obs):
        return np.asarray(policy(obs), dtype=np.float64).reshape(-1)

    episodes: List[Dict[str, Any]] = []
    total = 0
    i = 0
    while total < pairs:
        obs, _ = env.reset(seed=seed + i)
        states, actions, rewards = [], [], []
        terminated = truncated = False
        while total < pairs:
            action = act(obs)
            states.append(np.asarray(obs, dtype=np.float64).reshape(-1))
            actions.append(action)
            obs, reward, terminated, truncated, _ = env.step(action)
            rewards.append(float(reward))
            total += 1
            if terminated or truncated:
                break
        cut = not (terminated or truncated)
        episode = {
            "states": np.array(states),
            "actions": np.array(actions),
            "rewards": np.array(rewards),
            "seed": seed + i,
            "terminated": bool(terminated),
            "truncated": bool(truncated),
            "cut": cut,
        }
        if cut:
            full = float(np.sum(rewards))
            while not (terminated or truncated):
                obs, reward, terminated, truncated, _ = env.step(act(obs))
                full += float(reward)
        else:
            full = None
        episode["full_return"] = full if cut else None
        episode["return"] = full if cut else float(np.sum(rewards))
        episodes.append(episode)
        i += 1
    spec = getattr(env, "spec", None)
    provenance = {
        "env": spec.id if spec is not None else type(env).__name__,
        "expert": expert,
        "seed": int(seed),
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d"),
        "command": " ".join(sys.argv) or "python",
    }
    if path is not None:
        save_demonstrations(str(path), episodes, provenance)
        return load(path)  # what was written, read back: the same dict as ``load`` gives
    return {
        "states": np.concatenate([e["states"] for e in episodes]),
        "actions": np.concatenate([e["actions"] for e in episodes]),
        "provenance": provenance,
        "episodes": episodes,
    }
