#!/usr/bin/env python3
"""PyTorch (CPU) counterpart of `aerodash bench ppo`: the same computation, timed the same way.

Networks: actor and critic 23 -> 256 -> 256 -> {4, 1}, ReLU, float32, a state-independent log-std.
One update = PPO clipped-surrogate loss + value loss (mean squared error, coefficient 0.5) on a
minibatch, backward through both networks, global gradient-norm clipping (0.5), one Adam step
(eps 1e-5). Reported as samples (= sample·epochs) per second, median of several repetitions after a
warm-up, at minibatch 4096, 16384 and 65536. The forward figure: observation normalisation +
actor + critic forward for 500 observations under torch.no_grad(), calls per second.

Usage: python3 benchmarks/ppo_torch.py [--threads 1 2] [--reps 7] [--json]
Needs PyTorch (not needed by CI): `pip install torch`, or without the CUDA packages
`bash benchmarks/torch_cpu_venv.sh target/torch-venv` and run it with `target/torch-venv/bin/python`.
`benchmarks/vs_torch.py` runs this and `aerodash bench ppo` back to back and prints the ratios.
"""
import argparse
import json
import math
import os
import statistics
import sys
import time

# Lazy binding: in the CPU environment of benchmarks/torch_cpu_venv.sh the CUDA libraries are
# stubs, and their entry points must not be resolved at load time. Harmless with a full install.
sys.setdlopenflags(os.RTLD_LAZY | os.RTLD_GLOBAL)
import torch  # noqa: E402
import torch.nn as nn  # noqa: E402

OBS, ACT, H = 23, 4, 256


def mlp(out):
    return nn.Sequential(nn.Linear(OBS, H), nn.ReLU(), nn.Linear(H, H), nn.ReLU(), nn.Linear(H, out))


def make():
    torch.manual_seed(0)
    actor, critic = mlp(ACT), mlp(1)
    log_std = nn.Parameter(torch.full((ACT,), -0.5))
    params = list(actor.parameters()) + list(critic.parameters()) + [log_std]
    opt = torch.optim.Adam(params, lr=1e-5, eps=1e-5)
    return actor, critic, log_std, params, opt


def update_rate(m, reps):
    actor, critic, log_std, params, opt = make()
    obs = torch.rand(m, OBS) * 2 - 1
    act = torch.rand(m, ACT) * 2 - 1
    old_logp = torch.rand(m) * 2 - 4
    adv = torch.rand(m) * 2 - 1
    ret = torch.rand(m) * 2 - 1
    half_ln_2pi = 0.5 * math.log(2 * math.pi)

    def step():
        mu = actor(obs)
        v = critic(obs).squeeze(-1)
        z = (act - mu) * torch.exp(-log_std)
        logp = (-0.5 * z * z - log_std - half_ln_2pi).sum(-1)
        ratio = torch.exp(logp - old_logp)
        pg = -torch.min(ratio * adv, ratio.clamp(0.8, 1.2) * adv).mean()
        vf = ((v - ret) ** 2).mean()
        loss = pg + 0.5 * vf
        opt.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(params, 0.5)
        opt.step()

    step()
    rates = []
    for _ in range(reps):
        t = time.perf_counter()
        step()
        rates.append(m / (time.perf_counter() - t))
    return statistics.median(rates)


def forward_rate(reps, calls):
    actor, critic, _, _, _ = make()
    raw = torch.rand(500, OBS) * 2 - 1
    mean, inv_std = raw.mean(0), 1.0 / torch.sqrt(raw.var(0) + 1e-8)
    with torch.no_grad():
        def call():
            x = ((raw - mean) * inv_std).clamp(-10, 10)
            actor(x)
            critic(x)
        for _ in range(20):
            call()
        rates = []
        for _ in range(reps):
            t = time.perf_counter()
            for _ in range(calls):
                call()
            rates.append(calls / (time.perf_counter() - t))
    return statistics.median(rates)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    out = {"torch": torch.__version__}
    for t in a.threads:
        torch.set_num_threads(t)
        for m in (4096, 16384, 65536):
            out[f"torch_update_mb{m}_t{t}_samples_per_s"] = update_rate(m, a.reps)
        out[f"torch_forward_batch500_t{t}_per_s"] = forward_rate(a.reps, 400)
    if a.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:<40} {v:>14.1f}" if isinstance(v, float) else f"{k:<40} {v}")


if __name__ == "__main__":
    main()
