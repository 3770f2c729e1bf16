#!/usr/bin/env python3
"""Side-by-side speed of serl-bench against PyTorch and Gymnasium on this machine (issue 12).

    python3 tools/bench_vs_torch.py                 # everything, 3 repeats
    python3 tools/bench_vs_torch.py --only env --repeats 5
    python3 tools/bench_vs_torch.py --only td3bc,cgan --json /tmp/bench.json

What it does, in one invocation:

1. Creates its own venv (default ~/.cache/serl-bench/bench-venv, `--venv DIR`) and installs from the
   default PyPI index the plain `torch` wheel (used on CPU only), `gymnasium[mujoco]==1.4.0` and
   `mujoco==3.17.0`. Exits 2 with a message if that fails (no network, no venv module, ...).
2. For each repeat, runs each pair back to back (PyTorch/Gymnasium first, then ours), on one
   thread (torch.set_num_threads(1); serl-bench's networks are single-threaded):
   - td3bc: one TD3+BC iteration with the paper's Hopper shapes (obs 11, act 3, twin critics
     256-256, actor 256-256, batch 256, Adam 3e-4, policy_freq 2, target smoothing 0.2 clip 0.5,
     alpha 2.5, tau 0.005), PyTorch written after the TD3+BC reference code (Fujimoto & Gu 2021,
     sfujim/TD3_BC: TD3_BC.py and utils.ReplayBuffer.sample, minibatch sampling included);
   - td3bc-lapse: the same plus Lapse's policy-smoothing term (Eq. 41: weight 0.1, 10 perturbations
     on the first 64 states of the batch), as algos/src/backbones/td3_bc.rs computes it;
   - cgan: one reconstruction cGAN iteration (paper Eq. 1-3; generator 11-64-64-11, discriminator
     22-64-64-1, batch 256, Adam 3e-4, one discriminator step then one generator step on
     BCE + lambda * L2, lambda = 10), PyTorch written in the pix2pix manner of the authors' code;
   - ppo: PPO's env steps/s on Hopper-v5 (rollouts of 2048 steps and their update, 10 epochs x 32
     minibatches, 64-64 tanh actor and critic, Adam 3e-4 eps 1e-5 annealed, clipped surrogate and
     value loss, joint grad-norm clip 0.5), PyTorch written in the manner of CleanRL's
     ppo_continuous_action.py with its wrapper stack (ClipAction, NormalizeObservation, clip 10,
     NormalizeReward, clip 10) on gym.make("Hopper-v5"): `--ppo-iters` iterations after one untimed
     one, against `serl-bench train --algo ppo --env hopper --steps 2048 * --ppo-ours-iters`
     (summary.json's env_steps_per_sec: training only, no evaluation);
   - env: random-action steps/s, resets included, `gym.make(ID)` against
     `serl-bench env bench --env ID --steps 200000`, for Hopper, HalfCheetah, Walker2d and Ant v5.
   Both sides train on the same data: D_1 of a one-stage protocol run on the `official` schedule
   (Hopper keeps its 11 observations), 10 trajectories of π_0 (`--preset paper`: the paper's
   Wocar-PPO π_0, from serl-bench's π_0 cache or trained once, ≈ 6 min), which the PyTorch side
   reads from the run's data-0.npz. Ours goes through the protocol CLI (there is no bench
   subcommand): `--algo offline` (plain TD3+BC, alpha 2.5), `--algo lapse --no-recon` (Lapse's
   TD3+BC with the smoothing term) or `--algo lapse --no-offline` (the cGAN alone), once with 50
   and once with 50 + N iterations; stages.csv's wall_s of stage 1 differ by the cost of
   iterations 51..50+N (the fixed costs, collecting D_1 and one evaluation episode, cancel up to
   the episode's length). The PyTorch side runs 50 untimed iterations, then times N: the same
   window. Ours' cost per iteration grows over a stage (measured: 4.5 ms over iterations 50-1050,
   10.4 ms over 4050-10050 on weak-π_0 data), so a longer N gives a lower rate for us; the
   PyTorch worker also records the rate of each quarter of its window (--json).
3. Prints a table of ratios, ours / theirs (higher = serl-bench faster): the median over repeats
   and the spread (min-max), plus the absolute rates. `--json FILE` writes every sample.

The worker side (`--worker ...`) is this same file run by the venv's python.
"""
import argparse
import csv
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_VENV = Path.home() / ".cache" / "serl-bench" / "bench-venv"
WHEELS = Path.home() / ".cache" / "serl-bench" / "wheels"  # tools/provision_mujoco.py's, if present
PACKAGES = ["torch", "gymnasium[mujoco]==1.4.0", "mujoco==3.17.0"]
ENVS = [("hopper", "Hopper-v5"), ("halfcheetah", "HalfCheetah-v5"),
        ("walker", "Walker2d-v5"), ("ant", "Ant-v5")]


# ----------------------------------------------------------------------------------------------
# Worker side: runs inside the venv.
# ----------------------------------------------------------------------------------------------

def _torch_setup():
    import torch
    torch.set_num_threads(1)
    torch.set_num_interop_threads(1)
    torch.manual_seed(0)
    return torch


def timed(step, iters, warmup, torch):
    """`warmup` untimed calls, then `iters` timed ones; also the rate of each quarter."""
    for _ in range(warmup):
        step()
    marks = [time.perf_counter()]
    for q in range(4):
        for _ in range(iters // 4 + (q < iters % 4)):
            step()
        marks.append(time.perf_counter())
    dt = marks[-1] - marks[0]
    quarters = [(iters // 4 + (q < iters % 4)) / (marks[q + 1] - marks[q]) for q in range(4)]
    return {"iters": iters, "seconds": dt, "per_sec": iters / dt, "quarters_per_sec": quarters,
            "torch": torch.__version__}


def load_dn(path):
    """D_1 as the protocol saved it (data-0.npz): stage-1 observations, raw actions, rewards."""
    import numpy as np
    d = np.load(path)
    s = d["obs_next_stage"] if "obs_next_stage" in d.files else d["obs"]
    s2 = d["next_obs_next_stage"] if "next_obs_next_stage" in d.files else d["next_obs"]
    return (d["obs"].astype(np.float32), s.astype(np.float32), s2.astype(np.float32),
            d["actions"].astype(np.float32), d["rewards"].astype(np.float32).reshape(-1, 1),
            1.0 - d["terminated"].astype(np.float32).reshape(-1, 1))


def worker_td3bc(iters, warmup, smoothing, data):
    """TD3+BC after sfujim/TD3_BC (TD3_BC.py, utils.py), Hopper shapes, CPU, one thread."""
    import copy
    import numpy as np
    torch = _torch_setup()
    import torch.nn as nn
    import torch.nn.functional as F

    state_dim, action_dim, max_action = 11, 3, 1.0

    class Actor(nn.Module):
        def __init__(self):
            super().__init__()
            self.l1 = nn.Linear(state_dim, 256)
            self.l2 = nn.Linear(256, 256)
            self.l3 = nn.Linear(256, action_dim)

        def forward(self, state):
            a = F.relu(self.l1(state))
            a = F.relu(self.l2(a))
            return max_action * torch.tanh(self.l3(a))

    class Critic(nn.Module):
        def __init__(self):
            super().__init__()
            self.l1 = nn.Linear(state_dim + action_dim, 256)
            self.l2 = nn.Linear(256, 256)
            self.l3 = nn.Linear(256, 1)
            self.l4 = nn.Linear(state_dim + action_dim, 256)
            self.l5 = nn.Linear(256, 256)
            self.l6 = nn.Linear(256, 1)

        def forward(self, state, action):
            sa = torch.cat([state, action], 1)
            q1 = F.relu(self.l1(sa))
            q1 = F.relu(self.l2(q1))
            q1 = self.l3(q1)
            q2 = F.relu(self.l4(sa))
            q2 = F.relu(self.l5(q2))
            q2 = self.l6(q2)
            return q1, q2

        def Q1(self, state, action):
            sa = torch.cat([state, action], 1)
            q1 = F.relu(self.l1(sa))
            q1 = F.relu(self.l2(q1))
            return self.l3(q1)

    # The replay buffer: the same D_1 serl-bench trains on, states normalised as in the reference
    # (normalize_states: mean, std + 1e-3); sampled uniformly with replacement, converted per batch.
    _, state, next_state, action, reward, not_done = load_dn(data)
    mean, std = state.mean(0, keepdims=True), state.std(0, keepdims=True) + 1e-3
    state, next_state = (state - mean) / std, (next_state - mean) / std
    n = len(state)
    radius = torch.from_numpy(0.001 * np.abs(load_dn(data)[1]).mean() / std[0])

    def sample(batch_size):
        ind = np.random.randint(0, n, size=batch_size)
        return (torch.FloatTensor(state[ind]), torch.FloatTensor(action[ind]),
                torch.FloatTensor(next_state[ind]), torch.FloatTensor(reward[ind]),
                torch.FloatTensor(not_done[ind]))

    actor = Actor()
    actor_target = copy.deepcopy(actor)
    actor_optimizer = torch.optim.Adam(actor.parameters(), lr=3e-4)
    critic = Critic()
    critic_target = copy.deepcopy(critic)
    critic_optimizer = torch.optim.Adam(critic.parameters(), lr=3e-4)
    discount, tau, alpha, policy_freq = 0.99, 0.005, 2.5, 2
    policy_noise, noise_clip = 0.2 * max_action, 0.5 * max_action  # main.py scales by max_action
    total_it = 0

    def train(batch_size=256):
        nonlocal total_it
        total_it += 1
        s, a, s2, r, nd = sample(batch_size)
        with torch.no_grad():
            noise = (torch.randn_like(a) * policy_noise).clamp(-noise_clip, noise_clip)
            next_action = (actor_target(s2) + noise).clamp(-max_action, max_action)
            target_Q1, target_Q2 = critic_target(s2, next_action)
            target_Q = torch.min(target_Q1, target_Q2)
            target_Q = r + nd * discount * target_Q
        current_Q1, current_Q2 = critic(s, a)
        critic_loss = F.mse_loss(current_Q1, target_Q) + F.mse_loss(current_Q2, target_Q)
        critic_optimizer.zero_grad()
        critic_loss.backward()
        critic_optimizer.step()
        if total_it % policy_freq == 0:
            pi = actor(s)
            Q = critic.Q1(s, pi)
            lmbda = alpha / Q.abs().mean().detach()
            actor_loss = -lmbda * Q.mean() + F.mse_loss(pi, a)
            if smoothing:
                # Eq. 41 as td3_bc.rs: E_s max_k ||pi(s + d_k) - pi(s)||^2, 64 states x 10 draws.
                sub = s[:64]
                delta = (torch.rand(10, state_dim) * 2 - 1) * radius
                pert = (sub.unsqueeze(1) + delta.unsqueeze(0)).reshape(-1, state_dim)
                pi_s = actor(sub)
                pi_p = actor(pert).reshape(64, 10, action_dim)
                smooth = (pi_p - pi_s.unsqueeze(1)).pow(2).sum(2).max(1).values.mean()
                actor_loss = actor_loss + 0.1 * smooth
            actor_optimizer.zero_grad()
            actor_loss.backward()
            actor_optimizer.step()
            for param, target_param in zip(critic.parameters(), critic_target.parameters()):
                target_param.data.copy_(tau * param.data + (1 - tau) * target_param.data)
            for param, target_param in zip(actor.parameters(), actor_target.parameters()):
                target_param.data.copy_(tau * param.data + (1 - tau) * target_param.data)

    return timed(train, iters, warmup, torch)


def worker_cgan(iters, warmup, data):
    """The reconstruction cGAN (Eq. 1-3) in the pix2pix manner: D step, then G step, batch 256."""
    import numpy as np
    torch = _torch_setup()
    import torch.nn as nn

    new_dim, old_dim, b, lam = 11, 11, 256, 10.0

    def mlp(i, o):
        return nn.Sequential(nn.Linear(i, 64), nn.ReLU(), nn.Linear(64, 64), nn.ReLU(),
                             nn.Linear(64, o))

    G = mlp(new_dim, old_dim)
    D = mlp(new_dim + old_dim, 1)  # logit; BCEWithLogits = sigmoid + BCE, as pix2pix's GANLoss
    g_opt = torch.optim.Adam(G.parameters(), lr=3e-4)
    d_opt = torch.optim.Adam(D.parameters(), lr=3e-4)
    bce = nn.BCEWithLogitsLoss()
    l2 = nn.MSELoss()
    old, new = load_dn(data)[:2]  # the pairs (s_n, s_{n+1}) of D_1, standardised (+1e-3)
    xs = torch.from_numpy((new - new.mean(0)) / (new.std(0) + 1e-3))
    ys = torch.from_numpy((old - old.mean(0)) / (old.std(0) + 1e-3))
    n = len(xs)
    ones, zeros = torch.ones(b, 1), torch.zeros(b, 1)

    def set_requires_grad(net, flag):
        for p in net.parameters():
            p.requires_grad = flag

    def step():
        idx = torch.randint(0, n, (b,))
        s_new, s_old = xs[idx], ys[idx]
        fake = G(s_new)
        # discriminator: 1/2 (BCE(d(real), 1) + BCE(d(fake), 0)) on the detached fake
        set_requires_grad(D, True)
        d_opt.zero_grad()
        d_real = D(torch.cat([s_new, s_old], 1))
        d_fake = D(torch.cat([s_new, fake.detach()], 1))
        d_loss = 0.5 * (bce(d_real, ones) + bce(d_fake, zeros))
        d_loss.backward()
        d_opt.step()
        # generator: BCE(d(fake), 1) + lambda * L2
        set_requires_grad(D, False)
        g_opt.zero_grad()
        g_loss = bce(D(torch.cat([s_new, fake], 1)), ones) + lam * l2(fake, s_old)
        g_loss.backward()
        g_opt.step()

    return timed(step, iters, warmup, torch)


def worker_ppo(iters, warmup):
    """CleanRL-style PPO on Hopper-v5, one env, one thread: env steps/s over `iters` iterations
    (rollout + update) after `warmup` untimed ones."""
    import gymnasium as gym
    import numpy as np
    torch = _torch_setup()
    nn = torch.nn
    env = gym.make("Hopper-v5")
    env = gym.wrappers.RecordEpisodeStatistics(env)
    env = gym.wrappers.ClipAction(env)
    env = gym.wrappers.NormalizeObservation(env)
    env = gym.wrappers.TransformObservation(env, lambda o: np.clip(o, -10, 10),
                                            env.observation_space)
    env = gym.wrappers.NormalizeReward(env, gamma=0.99)
    env = gym.wrappers.TransformReward(env, lambda r: float(np.clip(r, -10, 10)))
    od, ad = env.observation_space.shape[0], env.action_space.shape[0]

    def layer(i, o, gain=np.sqrt(2)):
        lin = nn.Linear(i, o)
        nn.init.orthogonal_(lin.weight, gain)
        nn.init.constant_(lin.bias, 0.0)
        return lin

    critic = nn.Sequential(layer(od, 64), nn.Tanh(), layer(64, 64), nn.Tanh(), layer(64, 1, 1.0))
    actor = nn.Sequential(layer(od, 64), nn.Tanh(), layer(64, 64), nn.Tanh(), layer(64, ad, 0.01))
    log_std = nn.Parameter(torch.zeros(1, ad))
    params = list(actor.parameters()) + list(critic.parameters()) + [log_std]
    opt = torch.optim.Adam(params, lr=3e-4, eps=1e-5)
    T, epochs, nmb, gamma, lam, clip = 2048, 10, 32, 0.99, 0.95, 0.2
    total_iters = warmup + iters
    obs_b = torch.zeros(T, od)
    act_b, logp_b = torch.zeros(T, ad), torch.zeros(T)
    rew_b, done_b, val_b = torch.zeros(T), torch.zeros(T), torch.zeros(T)
    next_obs = torch.tensor(env.reset(seed=1)[0], dtype=torch.float32)
    next_done = 0.0

    def dist(x):
        return torch.distributions.Normal(actor(x), log_std.expand(x.shape[0], ad).exp())

    def iteration(it):
        nonlocal next_obs, next_done
        for g in opt.param_groups:
            g["lr"] = (1.0 - it / total_iters) * 3e-4
        for t in range(T):
            obs_b[t], done_b[t] = next_obs, next_done
            with torch.no_grad():
                d = dist(next_obs[None])
                a = d.sample()
                logp_b[t] = d.log_prob(a).sum(1)[0]
                val_b[t] = critic(next_obs[None])[0, 0]
            act_b[t] = a[0]
            o, r, term, trunc, _ = env.step(a[0].numpy())
            rew_b[t] = r
            next_done = float(term or trunc)
            if term or trunc:
                o, _ = env.reset()
            next_obs = torch.tensor(o, dtype=torch.float32)
        with torch.no_grad():
            nv = critic(next_obs[None])[0, 0]
            adv = torch.zeros(T)
            last = 0.0
            for t in reversed(range(T)):
                nonterm = 1.0 - (next_done if t == T - 1 else done_b[t + 1])
                v_next = nv if t == T - 1 else val_b[t + 1]
                delta = rew_b[t] + gamma * v_next * nonterm - val_b[t]
                last = delta + gamma * lam * nonterm * last
                adv[t] = last
            ret = adv + val_b
        idx = np.arange(T)
        mb = T // nmb
        for _ in range(epochs):
            np.random.shuffle(idx)
            for s0 in range(0, T, mb):
                j = idx[s0:s0 + mb]
                d = dist(obs_b[j])
                new_lp = d.log_prob(act_b[j]).sum(1)
                ratio = (new_lp - logp_b[j]).exp()
                a_j = adv[j]
                a_j = (a_j - a_j.mean()) / (a_j.std() + 1e-8)
                pg = torch.max(-a_j * ratio, -a_j * ratio.clamp(1 - clip, 1 + clip)).mean()
                v = critic(obs_b[j]).view(-1)
                v_clip = val_b[j] + (v - val_b[j]).clamp(-clip, clip)
                v_loss = 0.5 * torch.max((v - ret[j]) ** 2, (v_clip - ret[j]) ** 2).mean()
                loss = pg - 0.0 * d.entropy().sum(1).mean() + 0.5 * v_loss
                opt.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(params, 0.5)
                opt.step()

    for it in range(warmup):
        iteration(it)
    t0 = time.perf_counter()
    for it in range(warmup, total_iters):
        iteration(it)
    dt = time.perf_counter() - t0
    return {"iters": iters, "steps": iters * T, "seconds": dt, "per_sec": iters * T / dt,
            "torch": torch.__version__, "gymnasium": gym.__version__}


def ours_ppo(binary, tmp, iters):
    out = tmp / "ppo"
    shutil.rmtree(out, ignore_errors=True)
    serl(binary, "train", "--algo", "ppo", "--env", "hopper", "--steps", 2048 * iters,
         "--seed", 1, "--eval-episodes", 1, "--out", out)
    d = json.loads((out / "summary.json").read_text())
    return {"steps": d["steps"], "seconds": d["wall_s"], "per_sec": d["env_steps_per_sec"]}


def worker_gym(env_id, steps):
    """gym.make(env_id) random-action steps/s, resets included (as `serl-bench env bench`)."""
    import gymnasium as gym
    env = gym.make(env_id)
    env.reset(seed=0)
    env.action_space.seed(0)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
    dt = time.perf_counter() - t0
    return {"steps": steps, "seconds": dt, "per_sec": steps / dt, "gymnasium": gym.__version__}


def run_worker(args):
    if args.worker == "td3bc":
        out = worker_td3bc(args.iters, args.warmup, False, args.data)
    elif args.worker == "td3bc-lapse":
        out = worker_td3bc(args.iters, args.warmup, True, args.data)
    elif args.worker == "cgan":
        out = worker_cgan(args.iters, args.warmup, args.data)
    elif args.worker == "ppo":
        out = worker_ppo(args.iters, args.warmup)
    elif args.worker == "gym":
        out = worker_gym(args.env_id, args.steps)
    else:
        raise SystemExit(f"unknown worker {args.worker}")
    print(json.dumps(out))


# ----------------------------------------------------------------------------------------------
# Driver side: plain python3, stdlib only.
# ----------------------------------------------------------------------------------------------

def die(msg):
    print(f"bench_vs_torch: {msg}", file=sys.stderr)
    sys.exit(2)


def venv_python(venv):
    return venv / "bin" / "python"


def setup_venv(venv):
    py = venv_python(venv)
    check = ("import torch, gymnasium, mujoco; "
             "assert gymnasium.__version__ == '1.4.0' and mujoco.__version__ == '3.17.0'")
    if py.exists() and subprocess.run([str(py), "-c", check], capture_output=True).returncode == 0:
        return py
    print(f"setting up {venv} (CPU PyTorch, gymnasium[mujoco]==1.4.0, mujoco==3.17.0 from PyPI)...",
          file=sys.stderr)
    if not py.exists():
        r = subprocess.run([sys.executable, "-m", "venv", str(venv)])
        if r.returncode != 0 or not py.exists():
            die(f"could not create the venv {venv} with `{sys.executable} -m venv` "
                "(on Debian: apt-get install python3-venv)")
    cmd = [str(py), "-m", "pip", "install", "--disable-pip-version-check", *PACKAGES]
    if WHEELS.is_dir():
        cmd[5:5] = ["--find-links", str(WHEELS)]
    r = subprocess.run(cmd)
    if r.returncode != 0:
        die(f"`{' '.join(cmd)}` failed (exit {r.returncode}): is the default PyPI index "
            "reachable? Nothing was measured.")
    r = subprocess.run([str(py), "-c", check], capture_output=True, text=True)
    if r.returncode != 0:
        die(f"the venv {venv} was installed but `import torch, gymnasium, mujoco` fails:\n"
            f"{r.stderr.strip()}")
    return py


def worker(py, *wargs, cwd=None):
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    r = subprocess.run([str(py), str(Path(__file__).resolve()), "--worker", *map(str, wargs)],
                       capture_output=True, text=True, env=env, cwd=cwd)
    if r.returncode != 0:
        die(f"worker {' '.join(map(str, wargs))} failed:\n{r.stderr.strip()[-3000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def pin_binary(binary, tmp):
    """A copy of the binary, so that a rebuild during the run cannot change our side half-way;
    its RUNPATH ($ORIGIN/../mujoco-3.17.0/lib, $ORIGIN/../../...) is kept by symlinks."""
    d = tmp / "pinned" / "bin"
    d.mkdir(parents=True)
    copy = d / binary.name
    shutil.copy2(binary, copy)
    src = binary.resolve().parent
    for up in (1, 2):
        lib = src.parents[up - 1] / "mujoco-3.17.0"
        if lib.is_dir():
            link = d.parents[up - 1] / "mujoco-3.17.0"
            if not link.exists():
                link.symlink_to(lib)
    return copy


def serl(binary, *args, cwd=None):
    r = subprocess.run([str(binary), *map(str, args)], capture_output=True, text=True, cwd=cwd)
    if r.returncode != 0:
        die(f"`{binary} {' '.join(map(str, args))}` failed:\n{r.stderr.strip()[-3000:]}")
    return r.stdout


def protocol_args(a):
    """One stage of the `official` schedule (Hopper keeps its 11 observations), D_1 of the
    paper's 10 trajectories, one evaluation episode."""
    return ["--env", "hopper", "--preset", a.preset, "--seeds", str(a.seed), "--schedule",
            "official", "--stages", "1", "--set", "protocol.trajectories=10",
            "--set", "protocol.eval_episodes=1",
            *(["--cache", str(a.cache)] if a.cache else [])]


def stage1_wall(binary, tmp, a, algo_args, iters_key, iters, extra):
    out = Path(tempfile.mkdtemp(dir=tmp))
    shutil.rmtree(out)  # an existing folder would be resumed
    serl(binary, *algo_args, *protocol_args(a), "--set", f"{iters_key}={iters}", *extra,
         "--out", out)
    with open(out / "stages.csv") as f:
        rows = [r for r in csv.DictReader(f) if r["stage"] == "1"]
    shutil.rmtree(out, ignore_errors=True)
    return float(rows[0]["wall_s"])


def ours_iterations(binary, tmp, a, kind, few, many):
    if kind == "td3bc":
        algo = ["--algo", "offline"]
        key, extra = "offline.iterations", ["--set", "offline.batch_size=256",
                                            "--set", "offline.hidden=[256,256]"]
    elif kind == "td3bc-lapse":
        algo = ["--algo", "lapse", "--no-recon"]
        key, extra = "lapse.offline.iterations", [
            "--set", "lapse.offline.batch_size=256", "--set", "lapse.offline.hidden=[256,256]",
            "--set", "lapse.offline.smoothing_weight=0.1",
            "--set", "lapse.offline.smoothing_samples=10",
            "--set", "lapse.offline.smoothing_batch=64"]
    else:
        algo = ["--algo", "lapse", "--no-offline"]
        key, extra = "lapse.recon.iterations", ["--set", "lapse.recon.batch_size=256",
                                                "--set", "lapse.recon.hidden=[64,64]"]
    w_few = stage1_wall(binary, tmp, a, algo, key, few, extra)
    w_many = stage1_wall(binary, tmp, a, algo, key, many, extra)
    dt = w_many - w_few
    return {"iters": many - few, "seconds": dt, "per_sec": (many - few) / dt,
            "wall_few": w_few, "wall_many": w_many}


def ours_env(binary, alias, steps):
    out = serl(binary, "env", "bench", "--env", alias, "--steps", steps)
    d = json.loads(out.strip().splitlines()[-1])
    return {"steps": d["steps"], "seconds": d["seconds"], "per_sec": d["steps_per_sec"]}


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--only", default="td3bc,td3bc-lapse,cgan,ppo,env",
                   help="comma-separated subset of td3bc, td3bc-lapse, cgan, ppo, env")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--venv", type=Path, default=DEFAULT_VENV)
    p.add_argument("--binary", type=Path, default=ROOT / "target" / "release" / "serl-bench")
    p.add_argument("--td3-iters", type=int, default=4000,
                   help="timed TD3+BC iterations per side (ours: the difference of two runs)")
    p.add_argument("--td3-lapse-iters", type=int, default=2000)
    p.add_argument("--cgan-iters", type=int, default=5000)
    p.add_argument("--ppo-iters", type=int, default=6,
                   help="timed PyTorch PPO iterations of 2048 steps (after one untimed)")
    p.add_argument("--ppo-ours-iters", type=int, default=100,
                   help="our PPO iterations of 2048 steps (`serl-bench train --steps`)")
    p.add_argument("--env-steps", type=int, default=200000, help="serl-bench env bench --steps")
    p.add_argument("--gym-steps", type=int, default=50000, help="Gymnasium steps per sample")
    p.add_argument("--envs", default="hopper,halfcheetah,walker,ant")
    p.add_argument("--json", type=Path, help="write all samples here")
    p.add_argument("--preset", default="paper", choices=["quick", "paper"],
                   help="whose π_0 collects D_1: paper (Wocar-PPO 1M steps, ≈ 6 min the first "
                   "time, then cached; 10 trajectories of 1,000 steps, as a real stage) or quick "
                   "(seconds; short episodes; ours runs ≈ 2x faster on such data, so it "
                   "flatters us)")
    p.add_argument("--seed", type=int, default=0, help="the protocol seed (whose π_0 and D_1)")
    p.add_argument("--cache", type=Path,
                   help="π_0 cache folder (default: serl-bench's, $SERL_BENCH_CACHE or "
                   "~/.cache/serl-bench/pi0)")
    # worker mode
    p.add_argument("--worker", help=argparse.SUPPRESS)
    p.add_argument("--iters", type=int, default=1000, help=argparse.SUPPRESS)
    p.add_argument("--warmup", type=int, default=50, help=argparse.SUPPRESS)
    p.add_argument("--steps", type=int, default=50000, help=argparse.SUPPRESS)
    p.add_argument("--env-id", help=argparse.SUPPRESS)
    p.add_argument("--data", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.worker:
        return run_worker(args)

    only = [s.strip() for s in args.only.split(",") if s.strip()]
    bad = set(only) - {"td3bc", "td3bc-lapse", "cgan", "ppo", "env"}
    if bad:
        die(f"unknown --only item(s): {', '.join(sorted(bad))}")
    if not args.binary.exists():
        die(f"{args.binary} not found: build it first (cargo build --release)")
    py = setup_venv(args.venv)
    versions = subprocess.run(
        [str(py), "-c", "import torch, gymnasium, mujoco; "
         "print(torch.__version__, gymnasium.__version__, mujoco.__version__)"],
        capture_output=True, text=True).stdout.split()
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                            capture_output=True, text=True).stdout.strip()
    print(f"torch {versions[0]}, gymnasium {versions[1]}, mujoco {versions[2]}; "
          f"serl-bench {args.binary} (tree at {commit}); load before: {os.getloadavg()[0]:.2f}",
          file=sys.stderr)

    tmp = Path(tempfile.mkdtemp(prefix="bench-vs-torch-"))
    built = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime(args.binary.stat().st_mtime))
    dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
                           capture_output=True, text=True).stdout.strip()
    print(f"binary built {built}; work tree {'has uncommitted changes' if dirty else 'clean'}",
          file=sys.stderr)
    args.binary = pin_binary(args.binary, tmp)
    envs = {a: i for a, i in ENVS}
    env_list = [e.strip() for e in args.envs.split(",") if e.strip()]
    for e in env_list:
        if e not in envs:
            die(f"unknown env alias {e} (one of {', '.join(envs)})")
    samples = {}  # row -> list of (ours, theirs)
    few = 50
    try:
        if any(k not in ("env", "ppo") for k in only):
            # π_0 (cached) and D_1, shared by every ours-run and given to the PyTorch side.
            serl(args.binary, "--algo", "offline", *protocol_args(args),
                 "--set", "offline.iterations=1", "--out", tmp / "warm")
            data = tmp / "warm" / f"seed-{args.seed}" / "data-0.npz"
            if not data.exists():
                die(f"the protocol run left no {data}")
        for rep in range(args.repeats):
            for kind in only:
                if kind == "env":
                    for alias in env_list:
                        th = worker(py, "gym", "--env-id", envs[alias], "--steps", args.gym_steps,
                                    cwd=tmp)  # MuJoCo may write MUJOCO_LOG.TXT into the cwd
                        ou = ours_env(args.binary, alias, args.env_steps)
                        samples.setdefault(f"env {envs[alias]}", []).append((ou, th))
                        print(f"[{rep + 1}/{args.repeats}] {envs[alias]}: ours "
                              f"{ou['per_sec']:.0f}/s, gymnasium {th['per_sec']:.0f}/s, "
                              f"{ou['per_sec'] / th['per_sec']:.2f}x", file=sys.stderr)
                    continue
                if kind == "ppo":
                    th = worker(py, "ppo", "--iters", args.ppo_iters, "--warmup", 1, cwd=tmp)
                    ou = ours_ppo(args.binary, tmp, args.ppo_ours_iters)
                    samples.setdefault(kind, []).append((ou, th))
                    print(f"[{rep + 1}/{args.repeats}] ppo: ours {ou['per_sec']:.0f} steps/s, "
                          f"torch {th['per_sec']:.0f} steps/s, {ou['per_sec'] / th['per_sec']:.2f}x",
                          file=sys.stderr)
                    continue
                n = {"cgan": args.cgan_iters, "td3bc": args.td3_iters,
                     "td3bc-lapse": args.td3_lapse_iters}[kind]
                th = worker(py, kind, "--iters", n, "--warmup", few, "--data", data)
                ou = ours_iterations(args.binary, tmp, args, kind, few, few + n)
                samples.setdefault(kind, []).append((ou, th))
                print(f"[{rep + 1}/{args.repeats}] {kind}: ours {ou['per_sec']:.1f} it/s, "
                      f"torch {th['per_sec']:.1f} it/s, {ou['per_sec'] / th['per_sec']:.2f}x",
                      file=sys.stderr)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    names = {"td3bc": "TD3+BC iteration (Hopper, 256-256 x3, batch 256)",
             "td3bc-lapse": "TD3+BC + Lapse smoothing term (64 x 10)",
             "cgan": "cGAN iteration (11-64-64-11 / 22-64-64-1, batch 256)",
             "ppo": "PPO on Hopper-v5, env steps/s (rollout + update; vs CleanRL-style torch)"}
    print(f"\nside by side, {args.repeats} repeats, one thread; ratio = ours / theirs "
          f"(higher = serl-bench faster); load after: {os.getloadavg()[0]:.2f}\n")
    print("| what | serl-bench (median) | PyTorch / Gymnasium (median) | ratio, median | "
          "ratio, min–max |")
    print("|---|---|---|---|---|")
    for key, pairs in samples.items():
        ratios = [o["per_sec"] / t["per_sec"] for o, t in pairs]
        unit = "steps/s" if key.startswith("env") or key == "ppo" else "it/s"
        mo = statistics.median(o["per_sec"] for o, _ in pairs)
        mt = statistics.median(t["per_sec"] for _, t in pairs)
        name = names.get(key, key[4:] + " random-action steps (vs gym.make)")
        fmt = (lambda v: f"{v:,.0f}") if unit == "steps/s" else (lambda v: f"{v:,.1f}")
        print(f"| {name} | {fmt(mo)} {unit} | {fmt(mt)} {unit} | "
              f"**{statistics.median(ratios):.2f}×** | {min(ratios):.2f}–{max(ratios):.2f}× |")
    if args.json:
        args.json.write_text(json.dumps(
            {"versions": versions, "commit": commit, "binary_built": built, "dirty": bool(dirty),
             "repeats": args.repeats, "argv": sys.argv[1:],
             "samples": {k: [{"ours": o, "theirs": t} for o, t in v] for k, v in samples.items()}},
            indent=1))


if __name__ == "__main__":
    main()
