"""A Python twin of tag-rs's sparse-reach env (`crates/tag-envs/src/sparse_reach.rs` + `wrappers.rs` `TimeLimit`).

Bit-exact by construction, and checked against the Rust env by `crates/tag-envs/tests/twin.rs` (which replays the
trajectory `make_trajectory.py` writes):

* the random stream is `rand_chacha::ChaCha8Rng::seed_from_u64(seed)` (rand_core 0.9.5 / rand_chacha 0.9.0) with
  `rng.random::<f64>()` (rand 0.9.5), written out here in plain Python: PCG32 seed expansion → 32-byte key,
  ChaCha with 8 rounds (4 double rounds), 64-bit block counter in words 12–13, stream (nonce) 0 in words 14–15,
  four blocks (64 u32 words) per refill, `BlockRng::next_u64` = two consecutive words, low word first,
  f64 = (u64 >> 11) × 2⁻⁵³;
* the arithmetic is the same sequence of IEEE-754 double operations as the Rust code, and `hypot` is the C
  library's (`f64::hypot` in Rust's std calls libm's `hypot`), called through ctypes;
* the env: `reset` draws the agent (x then y), then the target (x then y), redrawing the target while it lies
  within the reach radius (`sparse-reach`); `sparse-reach-fixed` puts the target at (L/2, L/2) and redraws the
  agent instead. A step clips the action into [-1, 1]², scales it to length 1 when longer, moves the agent and
  clips it to the arena [0, L]², pays -0.5 × the step length (after clip/scale, before the arena clip) plus 100
  when the new distance is <= the reach radius, which terminates. `TimeLimit`: the step that reaches
  `time_limit_factor × L` steps has `truncated = True`, also when it terminated.

`reset(seed=s)` reseeds the stream like the Rust `reset(Some(s))`; `reset()` continues it. A fresh env's stream is
seeded with 0, as the Rust env's.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import math

import gymnasium as gym
import numpy as np

__all__ = [
    "ChaCha8Rng",
    "SparseReachTwin",
    "make",
    "FAMILIES",
    "REACH_RADIUS",
    "GOAL_REWARD",
    "STEP_COST",
    "MAX_STEP_LENGTH",
]

REACH_RADIUS = 1.0
GOAL_REWARD = 100.0
STEP_COST = 0.5
MAX_STEP_LENGTH = 1.0
FAMILIES = ("sparse-reach", "sparse-reach-fixed")

_M32 = 0xFFFFFFFF
_M64 = 0xFFFFFFFFFFFFFFFF


def _load_hypot():
    name = ctypes.util.find_library("m")
    if name is None:  # pragma: no cover - every glibc system has libm
        return math.hypot, "math.hypot (no libm found: may differ from Rust by an ulp)"
    lib = ctypes.CDLL(name)
    fn = lib.hypot
    fn.restype = ctypes.c_double
    fn.argtypes = [ctypes.c_double, ctypes.c_double]
    return fn, f"libm hypot ({name})"


hypot, HYPOT_SOURCE = _load_hypot()


# ---------------------------------------------------------------------------------------------------------------
# ChaCha8Rng::seed_from_u64 and random::<f64>()
# ---------------------------------------------------------------------------------------------------------------


def _pcg32_key(state: int) -> list[int]:
    """rand_core's default `SeedableRng::seed_from_u64`: eight PCG32 outputs, each the next 4 bytes (LE) of the
    32-byte seed; ChaCha reads its key words LE from the seed, so key word i is PCG32 output i."""
    mul = 6364136223846793005
    inc = 11634580027462260723
    state &= _M64
    words = []
    for _ in range(8):
        state = (state * mul + inc) & _M64
        xorshifted = (((state >> 18) ^ state) >> 27) & _M32
        rot = state >> 59
        words.append(((xorshifted >> rot) | (xorshifted << ((32 - rot) & 31))) & _M32)
    return words


def _rotl(x: int, n: int) -> int:
    return ((x << n) | (x >> (32 - n))) & _M32


def _chacha_block(key: list[int], counter: int, stream: int, double_rounds: int) -> list[int]:
    """One ChaCha block (16 u32 words): constants, 8 key words, 64-bit counter (low word first), 64-bit stream."""
    s = [
        0x61707865, 0x3320646E, 0x79622D32, 0x6B206574,
        *key,
        counter & _M32, (counter >> 32) & _M32,
        stream & _M32, (stream >> 32) & _M32,
    ]  # fmt: skip
    x = list(s)

    def qr(a, b, c, d):
        x[a] = (x[a] + x[b]) & _M32
        x[d] = _rotl(x[d] ^ x[a], 16)
        x[c] = (x[c] + x[d]) & _M32
        x[b] = _rotl(x[b] ^ x[c], 12)
        x[a] = (x[a] + x[b]) & _M32
        x[d] = _rotl(x[d] ^ x[a], 8)
        x[c] = (x[c] + x[d]) & _M32
        x[b] = _rotl(x[b] ^ x[c], 7)

    for _ in range(double_rounds):
        qr(0, 4, 8, 12)
        qr(1, 5, 9, 13)
        qr(2, 6, 10, 14)
        qr(3, 7, 11, 15)
        qr(0, 5, 10, 15)
        qr(1, 6, 11, 12)
        qr(2, 7, 8, 13)
        qr(3, 4, 9, 14)
    return [(x[i] + s[i]) & _M32 for i in range(16)]


class ChaCha8Rng:
    """`rand_chacha::ChaCha8Rng` as `BlockRng<ChaCha8Core>`: a buffer of 4 blocks (64 words) refilled at once."""

    BUF_WORDS = 64

    def __init__(self, key: list[int], double_rounds: int = 4, stream: int = 0):
        assert len(key) == 8
        self._key = [k & _M32 for k in key]
        self._double_rounds = double_rounds
        self._stream = stream
        self._counter = 0  # the block counter of the next refill
        self._buf: list[int] = [0] * self.BUF_WORDS
        self._index = self.BUF_WORDS  # BlockRng::new: empty buffer, the first read refills

    @classmethod
    def seed_from_u64(cls, seed: int) -> "ChaCha8Rng":
        return cls(_pcg32_key(seed))

    @classmethod
    def from_seed_bytes(cls, seed: bytes, double_rounds: int = 4) -> "ChaCha8Rng":
        assert len(seed) == 32
        return cls([int.from_bytes(seed[4 * i : 4 * i + 4], "little") for i in range(8)], double_rounds)

    def _refill(self, index: int) -> None:
        buf = []
        for b in range(4):
            buf.extend(_chacha_block(self._key, (self._counter + b) & _M64, self._stream, self._double_rounds))
        self._counter = (self._counter + 4) & _M64
        self._buf = buf
        self._index = index

    def next_u32(self) -> int:
        if self._index >= self.BUF_WORDS:
            self._refill(0)
        v = self._buf[self._index]
        self._index += 1
        return v

    def next_u64(self) -> int:
        n = self.BUF_WORDS
        i = self._index
        if i < n - 1:
            self._index += 2
            return (self._buf[i + 1] << 32) | self._buf[i]
        if i >= n:
            self._refill(2)
            return (self._buf[1] << 32) | self._buf[0]
        lo = self._buf[n - 1]
        self._refill(1)
        return (self._buf[0] << 32) | lo

    def random_f64(self) -> float:
        """rand 0.9 `StandardUniform` for f64: the top 53 bits of a u64, times 2⁻⁵³ (in [0, 1))."""
        return float(self.next_u64() >> 11) * (1.0 / 9007199254740992.0)


# ---------------------------------------------------------------------------------------------------------------
# The env
# ---------------------------------------------------------------------------------------------------------------


def _clamp(x: float, lo: float, hi: float) -> float:
    # Rust's f64::clamp: `if x < min { min }`, then `if x > max { max }` (keeps -0.0 as -0.0).
    if x < lo:
        x = lo
    if x > hi:
        x = hi
    return x


def step_vector(a0: float, a1: float) -> tuple[float, float]:
    """`SparseReach::step_vector`: clip into [-1, 1]², then scale down to length 1 when longer."""
    a0 = _clamp(a0, -1.0, 1.0)
    a1 = _clamp(a1, -1.0, 1.0)
    length = hypot(a0, a1)
    if length > MAX_STEP_LENGTH:
        return a0 / length * MAX_STEP_LENGTH, a1 / length * MAX_STEP_LENGTH
    return a0, a1


class SparseReachTwin(gym.Env):
    """`SparseReachFamily::parse(family)?.make_with(size, options)`: sparse-reach of size L with its time limit.

    Options as `SparseReachOptions`: `observation` = "unit" ((target, agent)/L, the default) or "arena";
    `time_limit_factor` (default 2: 2L steps); `reach_radius` (default 1).
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        size: int,
        family: str = "sparse-reach",
        observation: str = "unit",
        time_limit_factor: int = 2,
        reach_radius: float = REACH_RADIUS,
    ):
        super().__init__()
        if not (isinstance(size, int) and 2 <= size <= 1_000_000):
            raise ValueError(f"sparse-reach size L = {size}; give 2 <= L <= 1000000")
        if family not in FAMILIES:
            raise ValueError(f"sparse-reach family `{family}`; give one of {FAMILIES}")
        if observation not in ("unit", "arena"):
            raise ValueError(f"observation `{observation}`; give `unit` or `arena`")
        if not (1 <= time_limit_factor <= 1000):
            raise ValueError(f"time_limit_factor = {time_limit_factor}; give 1 <= factor <= 1000")
        l = float(size)
        if not (math.isfinite(reach_radius) and 0.0 < reach_radius <= l / 2.0):
            raise ValueError(f"reach_radius = {reach_radius} at L = {size}; give 0 < radius <= L/2")
        self.size = size
        self.family = family
        self.observation = observation
        self.reach_radius = float(reach_radius)
        self.max_steps = time_limit_factor * size
        self.fixed_target = (l / 2.0, l / 2.0) if family == "sparse-reach-fixed" else None
        high = 1.0 if observation == "unit" else l
        self.observation_space = gym.spaces.Box(0.0, high, shape=(4,), dtype=np.float64)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float64)
        self.rng = ChaCha8Rng.seed_from_u64(0)
        self.agent = (0.0, 0.0)
        self.target = (0.0, 0.0)
        self.elapsed = 0
        self.phase = "never-reset"

    # -- helpers ------------------------------------------------------------------------------------------------
    def distance(self) -> float:
        return hypot(self.target[0] - self.agent[0], self.target[1] - self.agent[1])

    def _draw_point(self) -> tuple[float, float]:
        l = float(self.size)
        x = self.rng.random_f64() * l
        y = self.rng.random_f64() * l
        return x, y

    def _obs(self) -> np.ndarray:
        d = float(self.size) if self.observation == "unit" else 1.0
        return np.array(
            [self.target[0] / d, self.target[1] / d, self.agent[0] / d, self.agent[1] / d], dtype=np.float64
        )

    # -- Gymnasium API ------------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.rng = ChaCha8Rng.seed_from_u64(int(seed))
        self.agent = self._draw_point()
        if self.fixed_target is not None:
            self.target = self.fixed_target
            while self.distance() <= self.reach_radius:
                self.agent = self._draw_point()
        else:
            self.target = self._draw_point()
            while self.distance() <= self.reach_radius:
                self.target = self._draw_point()
        self.elapsed = 0
        self.phase = "running"
        return self._obs(), {}

    def step(self, action):
        if self.phase != "running":
            raise RuntimeError(f"sparse-reach: step in phase `{self.phase}`; call reset first")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (2,) or not np.all(np.isfinite(a)):
            raise ValueError(f"sparse-reach action {action!r}: give 2 finite numbers")
        s0, s1 = step_vector(float(a[0]), float(a[1]))
        length = hypot(s0, s1)
        l = float(self.size)
        self.agent = (_clamp(self.agent[0] + s0, 0.0, l), _clamp(self.agent[1] + s1, 0.0, l))
        distance = self.distance()
        reached = distance <= self.reach_radius
        step_cost = -STEP_COST * length
        goal = GOAL_REWARD if reached else 0.0
        reward = step_cost + goal
        self.elapsed += 1
        truncated = self.elapsed >= self.max_steps
        if reached or truncated:
            self.phase = "over"
        info = {"distance": distance, "step_length": length, "success": reached, "step_cost": step_cost, "goal": goal}
        return self._obs(), reward, reached, truncated, info


def make(name: str, size: int, **options) -> SparseReachTwin:
    """`tag_envs::SparseReachFamily::parse(name)?.make(size)` (options as `make_with`)."""
    return SparseReachTwin(size, family=name, **options)


def _self_test() -> None:
    # rand_chacha's own ChaCha20 test vector (test_chacha_true_values_a: the all-zero seed; RFC 7539 block 0).
    r = ChaCha8Rng.from_seed_bytes(bytes(32), double_rounds=10)
    first = [r.next_u32() for _ in range(16)]
    want = [
        0xADE0B876, 0x903DF1A0, 0xE56A5D40, 0x28BD8653, 0xB819D2BD, 0x1AED8DA0, 0xCCEF36A8, 0xC70D778B,
        0x7C5941DA, 0x8D485751, 0x3FE02477, 0x374AD8B8, 0xF4B8436A, 0x1CA11815, 0x69B687C3, 0x8665EEB2,
    ]  # fmt: skip
    assert first == want, [hex(w) for w in first]


if __name__ == "__main__":
    _self_test()
    env = make("sparse-reach", 10)
    print(HYPOT_SOURCE)
    print(env.reset(seed=0))
