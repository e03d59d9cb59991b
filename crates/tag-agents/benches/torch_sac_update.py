"""PyTorch counterpart of `sac_update.rs`: the same SAC gradient step (twin critics with Polyak targets,
tanh-squashed Gaussian actor, learned temperature, Adam lr 1e-3 for all three, batch 256) at the paper size
(obs 17, act 6, hidden 256-256) and the sparse-reach size (obs 4, act 2, hidden 64-64), plus one-state
deterministic inference and a DDPG step at the paper size, each on 1 and 2 threads.

    python3 -m venv /tmp/torchvenv && /tmp/torchvenv/bin/pip install torch
    /tmp/torchvenv/bin/python crates/tag-agents/benches/torch_sac_update.py [SECONDS] [THREADS, e.g. 1,2]

Prints min and median over repeats (milliseconds for updates, microseconds for inference).
"""

import math
import statistics
import sys
import time

import torch
from torch import nn

BATCH = 256
FILL = 10_000
GAMMA = 0.99
TAU = 0.005
LR = 1e-3
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


def mlp(sizes):
    layers = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class Replay:
    def __init__(self, obs_dim, act_dim, gen, batch=BATCH):
        self.batch = batch
        u = lambda *s: torch.rand(*s, generator=gen) * 2 - 1
        self.obs = u(FILL, obs_dim)
        self.act = u(FILL, act_dim)
        self.rew = u(FILL, 1)
        self.next_obs = u(FILL, obs_dim)
        self.term = (torch.arange(FILL) % 97 == 0).float().unsqueeze(1)
        self.gen = gen

    def sample(self):
        i = torch.randint(0, FILL, (self.batch,), generator=self.gen)
        return self.obs[i], self.act[i], self.rew[i], self.next_obs[i], self.term[i]


class Sac:
    def __init__(self, obs_dim, act_dim, hidden):
        self.act_dim = act_dim
        self.actor = mlp([obs_dim, hidden, hidden, 2 * act_dim])
        self.q1 = mlp([obs_dim + act_dim, hidden, hidden, 1])
        self.q2 = mlp([obs_dim + act_dim, hidden, hidden, 1])
        self.q1_t = mlp([obs_dim + act_dim, hidden, hidden, 1])
        self.q2_t = mlp([obs_dim + act_dim, hidden, hidden, 1])
        self.q1_t.load_state_dict(self.q1.state_dict())
        self.q2_t.load_state_dict(self.q2.state_dict())
        for p in list(self.q1_t.parameters()) + list(self.q2_t.parameters()):
            p.requires_grad_(False)
        self.log_alpha = torch.zeros(1, requires_grad=True)
        self.target_entropy = -float(act_dim)
        self.opt_actor = torch.optim.Adam(self.actor.parameters(), lr=LR)
        self.critic_params = list(self.q1.parameters()) + list(self.q2.parameters())
        self.opt_critic = torch.optim.Adam(self.critic_params, lr=LR)
        self.opt_alpha = torch.optim.Adam([self.log_alpha], lr=LR)

    def sample_squashed(self, obs):
        out = self.actor(obs)
        mu, log_std = out[:, : self.act_dim], out[:, self.act_dim :].clamp(LOG_STD_MIN, LOG_STD_MAX)
        eps = torch.randn_like(mu)
        u = mu + log_std.exp() * eps
        a = torch.tanh(u)
        log_n = -0.5 * eps.pow(2) - log_std - HALF_LOG_2PI
        log_jac = torch.log(1.0 - a.pow(2) + 1e-6)
        return a, (log_n - log_jac).sum(-1, keepdim=True)

    def gradient_step(self, batch):
        obs, act, rew, next_obs, term = batch
        alpha = self.log_alpha.detach().exp()
        with torch.no_grad():
            a2, logp2 = self.sample_squashed(next_obs)
            x2 = torch.cat([next_obs, a2], 1)
            q_next = torch.min(self.q1_t(x2), self.q2_t(x2))
            y = rew + GAMMA * (1.0 - term) * (q_next - alpha * logp2)
        x = torch.cat([obs, act], 1)
        critic_loss = 0.5 * (((self.q1(x) - y) ** 2).mean() + ((self.q2(x) - y) ** 2).mean())
        self.opt_critic.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.opt_critic.step()

        # The critics' parameters are frozen for the actor's loss (as in Spinning Up; tag-agents' Sac does the
        # same): only dQ/da is needed, the critic-parameter gradients would be thrown away.
        for p in self.critic_params:
            p.requires_grad_(False)
        a_new, logp = self.sample_squashed(obs)
        xn = torch.cat([obs, a_new], 1)
        q_new = torch.min(self.q1(xn), self.q2(xn))
        actor_loss = (alpha * logp - q_new).mean()
        self.opt_actor.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.opt_actor.step()
        for p in self.critic_params:
            p.requires_grad_(True)

        alpha_loss = -(self.log_alpha * (logp.detach() + self.target_entropy)).mean()
        self.opt_alpha.zero_grad(set_to_none=True)
        alpha_loss.backward()
        self.opt_alpha.step()

        with torch.no_grad():
            for t, o in ((self.q1_t, self.q1), (self.q2_t, self.q2)):
                for pt, po in zip(t.parameters(), o.parameters()):
                    pt.mul_(1.0 - TAU).add_(po, alpha=TAU)
        return critic_loss.item(), actor_loss.item(), alpha_loss.item()

    def act_deterministic(self, obs):
        with torch.no_grad():
            return torch.tanh(self.actor(obs)[:, : self.act_dim])


class Ddpg:
    def __init__(self, obs_dim, act_dim, hidden):
        self.actor = mlp([obs_dim, hidden, hidden, act_dim])
        self.critic = mlp([obs_dim + act_dim, hidden, hidden, 1])
        self.actor_t = mlp([obs_dim, hidden, hidden, act_dim])
        self.critic_t = mlp([obs_dim + act_dim, hidden, hidden, 1])
        self.actor_t.load_state_dict(self.actor.state_dict())
        self.critic_t.load_state_dict(self.critic.state_dict())
        self.opt_actor = torch.optim.Adam(self.actor.parameters(), lr=LR)
        self.opt_critic = torch.optim.Adam(self.critic.parameters(), lr=LR)

    def gradient_step(self, batch):
        obs, act, rew, next_obs, term = batch
        with torch.no_grad():
            q_next = self.critic_t(torch.cat([next_obs, torch.tanh(self.actor_t(next_obs))], 1))
            y = rew + GAMMA * (1.0 - term) * q_next
        critic_loss = ((self.critic(torch.cat([obs, act], 1)) - y) ** 2).mean()
        self.opt_critic.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.opt_critic.step()
        for p in self.critic.parameters():
            p.requires_grad_(False)
        actor_loss = -self.critic(torch.cat([obs, torch.tanh(self.actor(obs))], 1)).mean()
        self.opt_actor.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.opt_actor.step()
        for p in self.critic.parameters():
            p.requires_grad_(True)
        with torch.no_grad():
            for t, o in ((self.actor_t, self.actor), (self.critic_t, self.critic)):
                for pt, po in zip(t.parameters(), o.parameters()):
                    pt.mul_(1.0 - TAU).add_(po, alpha=TAU)
        return critic_loss.item(), actor_loss.item()


def timeit(f, seconds, unit):
    for _ in range(5):
        f()
    times = []
    end = time.perf_counter() + seconds
    while time.perf_counter() < end or len(times) < 20:
        t0 = time.perf_counter()
        f()
        times.append((time.perf_counter() - t0) * unit)
    return min(times), statistics.median(times), len(times)


def main():
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 5.0
    print(f"torch {torch.__version__}, MKL {torch.backends.mkl.is_available()}, "
          f"oneDNN {torch.backends.mkldnn.is_available()}, {seconds} s per figure")
    threads_list = [int(t) for t in sys.argv[2].split(",")] if len(sys.argv) > 2 else [1, 2]
    sizes = (
        ("paper_17x6_h256", 17, 6, 256, BATCH),
        ("sparse_reach_4x2_h64", 4, 2, 64, BATCH),
        ("sparse_reach_4x2_h64_batch64", 4, 2, 64, 64),
    )
    for threads in threads_list:
        torch.set_num_threads(threads)
        for name, o, a, h, batch in sizes:
            torch.manual_seed(7)
            replay = Replay(o, a, torch.Generator().manual_seed(11), batch)
            sac = Sac(o, a, h)
            for _ in range(3):
                sac.gradient_step(replay.sample())
            mn, md, n = timeit(lambda: sac.gradient_step(replay.sample()), seconds, 1e3)
            print(f"threads={threads} sac_gradient_step_{name}: min {mn:.3f} ms, median {md:.3f} ms ({n} runs)")
            if batch == BATCH:
                state = torch.tensor([[math.sin(0.3 * i) for i in range(o)]], dtype=torch.float32)
                mn, md, n = timeit(lambda: sac.act_deterministic(state).tolist(), min(seconds, 2.0), 1e6)
                print(f"threads={threads} sac_act_deterministic_{name}: min {mn:.1f} us, median {md:.1f} us ({n} runs)")
            torch.manual_seed(7)
            replay = Replay(o, a, torch.Generator().manual_seed(11), batch)
            ddpg = Ddpg(o, a, h)
            for _ in range(3):
                ddpg.gradient_step(replay.sample())
            mn, md, n = timeit(lambda: ddpg.gradient_step(replay.sample()), seconds, 1e3)
            print(f"threads={threads} ddpg_gradient_step_{name}: min {mn:.3f} ms, median {md:.3f} ms ({n} runs)")
        for m, k, n_ in ((256, 256, 256), (256, 64, 64)):
            a, b = torch.rand(m, k), torch.rand(k, n_)
            mn, md, n = timeit(lambda: torch.mm(a, b), min(seconds, 2.0), 1e6)
            print(f"threads={threads} anchor_torch_matmul_{m}x{k}x{n_}: min {mn:.1f} us, median {md:.1f} us ({n} runs)")


if __name__ == "__main__":
    main()
