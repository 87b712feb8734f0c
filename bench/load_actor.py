"""Loads a roam actor checkpoint into torch.nn.Sequential and checks that it
reproduces roam's outputs on the probe written by
`cargo run --release -p roam-rl --example export_actor -- CKPT probe.json`.

    bench/.venv/bin/python bench/load_actor.py CKPT probe.json
"""
import json
import sys

import torch
from safetensors.torch import load_file


def load_actor(path):
    state = load_file(path)
    actor = {k[len("actor."):]: v for k, v in state.items() if k.startswith("actor.")}
    n = len([k for k in actor if k.endswith(".weight")])
    layers = []
    for i in range(n):
        w = actor[f"{2 * i}.weight"]
        layers.append(torch.nn.Linear(w.shape[1], w.shape[0]))
        layers.append(torch.nn.ReLU() if i < n - 1 else torch.nn.Tanh())
    net = torch.nn.Sequential(*layers)
    net.load_state_dict(actor)  # strict: every name and shape must match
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
