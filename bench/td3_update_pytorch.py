"""The TD3 update of roam's `orchestrator bench learner`, in PyTorch on the CPU:
same shapes (actor obs→h→h→act with tanh, twin critics obs+act→h→h→1), batch,
Adam (lr 3e-4), target policy smoothing (σ 0.2, clip 0.5), clipped double-Q target,
summed twin-critic MSE, policy delay 2, Polyak τ 0.005, on one fixed synthetic
batch. During the actor step the critic's parameters are frozen, so PyTorch does
the same arithmetic as roam (which computes only dQ/da there).

    bench/.venv/bin/python bench/td3_update_pytorch.py --threads 1 --seconds 5

Prints one JSON object with updates_per_sec.
"""
import argparse
import copy
import json
import time

import torch
import torch.nn as nn
import torch.nn.functional as F


def mlp(inp, hidden, out, out_act):
    layers, d = [], inp
    for h in hidden:
        layers += [nn.Linear(d, h), nn.ReLU()]
        d = h
    layers.append(nn.Linear(d, out))
    if out_act is not None:
        layers.append(out_act)
    return nn.Sequential(*layers)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--hidden", default="256,256")
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--obs", type=int, default=24)
    ap.add_argument("--act", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=5.0)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    hidden = [int(h) for h in a.hidden.split(",")]
    actor = mlp(a.obs, hidden, a.act, nn.Tanh())
    q1 = mlp(a.obs + a.act, hidden, 1, None)
    q2 = mlp(a.obs + a.act, hidden, 1, None)
    actor_t, q1_t, q2_t = copy.deepcopy(actor), copy.deepcopy(q1), copy.deepcopy(q2)
    for n in (actor_t, q1_t, q2_t):
        n.requires_grad_(False)
    actor_opt = torch.optim.Adam(actor.parameters(), lr=3e-4)
    q_opt = torch.optim.Adam(list(q1.parameters()) + list(q2.parameters()), lr=3e-4)
    gamma, tau, pn, nc, delay = 0.99, 0.005, 0.2, 0.5, 2
    b = a.batch
    obs = torch.rand(b, a.obs) * 2 - 1
    next_obs = torch.rand(b, a.obs) * 2 - 1
    act = torch.rand(b, a.act) * 2 - 1
    rew = torch.rand(b, 1) * 2 - 1
    done = torch.zeros(b, 1)
    pairs = [(list(actor_t.parameters()), list(actor.parameters())),
             (list(q1_t.parameters()), list(q1.parameters())),
             (list(q2_t.parameters()), list(q2.parameters()))]
    it = 0

    def update():
        nonlocal it
        it += 1
        with torch.no_grad():
            noise = (torch.randn_like(act) * pn).clamp(-nc, nc)
            na = (actor_t(next_obs) + noise).clamp(-1, 1)
            nsa = torch.cat([next_obs, na], 1)
            y = rew + gamma * (1 - done) * torch.min(q1_t(nsa), q2_t(nsa))
        sa = torch.cat([obs, act], 1)
        q_loss = F.mse_loss(q1(sa), y) + F.mse_loss(q2(sa), y)
        q_opt.zero_grad()
        q_loss.backward()
        q_opt.step()
        if it % delay == 0:
            q1.requires_grad_(False)
            actor_loss = -q1(torch.cat([obs, actor(obs)], 1)).mean()
            actor_opt.zero_grad()
            actor_loss.backward()
            actor_opt.step()
            q1.requires_grad_(True)
            with torch.no_grad():
                for tgt, src in pairs:
                    torch._foreach_lerp_(tgt, src, tau)

    for _ in range(10):
        update()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < a.seconds or n < 10:
        update()
        n += 1
    dt = time.perf_counter() - t0
    print(json.dumps({"impl": "pytorch", "torch": torch.__version__, "threads": a.threads, "hidden": hidden,
                      "batch": b, "obs": a.obs, "act": a.act, "updates": n, "seconds": dt,
                      "updates_per_sec": n / dt}))


if __name__ == "__main__":
    main()
