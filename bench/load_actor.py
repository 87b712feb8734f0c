"""Loads the served network of a roam checkpoint (TD3/DDPG actor `actor.*`,
Double DQN Q-network `q.*`) into torch.nn.Sequential with the activation of every
layer its `roam.checkpoint` metadata names (relu, tanh, identity; files without
the metadata: ReLU hidden, tanh output), and checks that it reproduces roam's
outputs on the probe written by
`cargo run --release -p roam-rl --example export_actor -- CKPT probe.json`.

    bench/.venv/bin/python bench/load_actor.py CKPT probe.json
"""
import json
import sys

import torch
from safetensors import safe_open
from safetensors.torch import load_file

ACTIVATIONS = {"relu": torch.nn.ReLU, "tanh": torch.nn.Tanh, "identity": torch.nn.Identity}


def load_actor(path):
    with safe_open(path, "pt") as f:
        header = f.metadata() or {}
    prefix = "q" if header.get("algo") == "ddqn" else "actor"
    state = load_file(path)
    net_sd = {k[len(prefix) + 1:]: v for k, v in state.items() if k.startswith(prefix + ".")}
    n = len([k for k in net_sd if k.endswith(".weight")])
    if "roam.checkpoint" in header:
        acts = json.loads(header["roam.checkpoint"])["network"]["activations"]
    else:
        acts = ["relu"] * (n - 1) + ["tanh"]
    if len(acts) != n:
        raise SystemExit(f"{path}: {len(acts)} activations for {n} layers")
    layers = []
    for i, act in enumerate(acts):
        if act not in ACTIVATIONS:
            raise SystemExit(f"{path}: layer {i}: unknown activation {act!r}")
        w = net_sd[f"{2 * i}.weight"]
        layers.append(torch.nn.Linear(w.shape[1], w.shape[0]))
        layers.append(ACTIVATIONS[act]())
    net = torch.nn.Sequential(*layers)
    net.load_state_dict(net_sd)  # strict: every name and shape must match
    return net


def main():
    net = load_actor(sys.argv[1])
    probe = json.load(open(sys.argv[2]))
    x = torch.tensor(probe["inputs"], dtype=torch.float32)
    with torch.no_grad():
        y = net(x)
    diff = (y - torch.tensor(probe["outputs"])).abs().max().item()
    print(json.dumps({"dims": probe["dims"], "rows": len(probe["inputs"]), "max_abs_diff": diff}))
    sys.exit(0 if diff < 1e-5 else 1)


if __name__ == "__main__":
    main()
