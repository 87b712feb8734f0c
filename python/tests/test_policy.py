"""roam's checkpoint policy outside roam: ``python/roam/policy.py`` (numpy) and the
ONNX model of ``orchestrator export`` (run by onnxruntime) give the actions roam's
own forward gives, to 1e-5, on the 1,000 observations ``orchestrator eval
--dump-actions`` records, for every activation (relu, tanh, identity), the actor
of TD3 and DDPG and the Q-network of Double DQN, behind min-pooling and behind the
NMF encoder (``env.reduction = "nmf"``, a small basis fitted on 300 scans).

The checkpoints are trained here, briefly and seeded, by the orchestrator binary:
``$ROAM_ORCHESTRATOR``, else ``target/release/orchestrator`` (build it first:
``cargo build --release -p roam-orchestrator``). ``orchestrator/tests/policy_python.rs``
runs this file with the binary cargo built.
"""

import importlib.util
import json
import os
import pathlib
import subprocess

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
RECORDED = 1000
TOL = 1e-5
NMF_ITERS = 30

# name: (env, algorithm, hidden activation, extra --set)
CASES = {
    "nav_td3_relu": ("nav", "td3", "relu", ["env.scene=1"]),
    "nav_ddqn_tanh": ("nav", "ddqn", "tanh", ["env.scene=3", "env.laser_bins=7"]),
    "pendulum_ddpg_identity": ("pendulum", "ddpg", "identity", []),
    "nav_td3_nmf": (
        "nav",
        "td3",
        "relu",
        [
            'env.reduction="nmf"',
            "env.scene=1",
            "env.nav.beams=24",
            "env.laser_bins=8",
            "env.nmf.scans=300",
            "env.nmf.fit_iters=50",
            # Some rows stop early, others run every sweep (test_laser_reduction_is_the_checkpoints).
            f"env.nmf.encode_iters={NMF_ITERS}",
            "env.nmf.encode_tol=0.003",
        ],
    ),
}


def _policy_module():
    # By file, so the package's __init__ (and its native module) need not be built.
    spec = importlib.util.spec_from_file_location("roam_policy", ROOT / "python" / "roam" / "policy.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


policy_mod = _policy_module()


def _orchestrator():
    exe = pathlib.Path(os.environ.get("ROAM_ORCHESTRATOR", ROOT / "target" / "release" / "orchestrator"))
    if not exe.is_file():
        pytest.fail(f"no orchestrator binary at {exe}: run `cargo build --release -p roam-orchestrator` first")
    return exe


def _run(*args):
    r = subprocess.run([str(_orchestrator()), *map(str, args)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, f"orchestrator {' '.join(map(str, args))} failed:\n{r.stdout}\n{r.stderr}"
    return r


@pytest.fixture(scope="module", params=sorted(CASES))
def case(request, tmp_path_factory):
    name = request.param
    env, algo, act, sets = CASES[name]
    d = tmp_path_factory.mktemp(name)
    run = d / "run"
    all_sets = [
        "network.hidden=[16,16]",
        f'network.activation="{act}"',
        "run.random_steps=100",
        "replay.min_size=100",
        "replay.samples_per_insert=1.0",
        "run.eval_every=200",
        "run.eval_episodes=1",
        f"algo.{algo}.batch_size=32",
        *sets,
    ]
    train = ["train", "--env", env, "--algo", algo, "--steps", "300", "--seed", "1", "--run-dir", run]
    for s in all_sets:
        train += ["--set", s]
    _run(*train)
    dump = d / "dump.json"
    _run("eval", "--checkpoint", run, "--episodes", "60", "--seed", "5", "--dump-actions", dump, "--json")
    onnx = d / "policy.onnx"
    _run("export", "--checkpoint", run, "--onnx", onnx)
    ck = run / "checkpoints" / (run / "checkpoints" / "latest").read_text().strip()
    if not ck.is_file():
        ck = sorted((run / "checkpoints").glob("*.safetensors"))[-1]
    with open(dump) as f:
        data = json.load(f)
    obs = np.asarray(data["observations"], dtype=np.float32)
    actions = np.asarray(data["actions"], dtype=np.float32)
    assert obs.shape[0] == RECORDED, f"{name}: eval recorded {obs.shape[0]} steps, wanted {RECORDED}"
    return {"name": name, "act": act, "checkpoint": ck, "obs": obs, "actions": actions, "onnx": onnx}


def test_checkpoint_names_its_activations_and_layout(case):
    p = policy_mod.load(case["checkpoint"])
    acts = p.meta["network"]["activations"]
    assert acts[:-1] == [case["act"]] * (len(acts) - 1)
    assert p.layers[0][0].shape[1] == p.obs_dim == p.reduce(np.zeros((1, p.raw_obs_dim), np.float32)).shape[1]
    order = p.meta["observation"]["order"]
    if p.meta["env"]["kind"] == "nav":
        assert order[1:] == ["rho", "theta", "v", "omega"]
        beams = p.meta["env"]["config"]["nav"]["beams"]
        if p.nmf is not None:
            assert p.nmf.w.shape == (beams, p.meta["observation"]["laser_bins"]) and p.pool_bounds is None
        else:
            assert p.pool_bounds[0] == 0 and p.pool_bounds[-1] == beams


def test_laser_reduction_is_the_checkpoints(case):
    p = policy_mod.load(case["checkpoint"])
    if "nmf" not in case["name"]:
        assert p.nmf is None
        return
    assert (p.nmf.iters, p.nmf.tol) == (NMF_ITERS, np.float32(0.003))
    beams = p.nmf.beams
    h, sweeps = p.nmf.encode(case["obs"][:, :beams])
    assert h.shape == (RECORDED, p.nmf.rank) and h.dtype == np.float32
    assert np.all(h >= 0) and np.all(np.isfinite(h))
    # The recorded scans exercise the per-row early stop: the comparisons below
    # hold for rows that stopped at different sweeps and for rows that ran them all.
    assert sweeps.min() < NMF_ITERS and (sweeps == NMF_ITERS).any(), np.bincount(sweeps)
    assert len(np.unique(sweeps)) >= 5, np.bincount(sweeps)
    print(f"{case['name']}: rows stop after {sweeps.min()}..{sweeps.max()} sweeps")
    # The ONNX model normalises metres in f32, an ulp off the simulator's f64 for
    # some beams; on these scans that moves no row's stop (else test_onnx_model_matches_roam
    # would compare features about encode_tol apart).
    seen = _onnx_inputs(p, case["obs"])["scan"]
    nav = p.meta["env"]["config"]["nav"]
    lo, hi = np.float32(nav["min_range"]), np.float32(nav["max_range"])
    seen = np.clip(seen, lo, hi) * np.float32(1.0 / nav["max_range"])
    assert (seen != case["obs"][:, :beams]).any()
    assert np.array_equal(p.nmf.encode(seen)[1], sweeps)


def test_numpy_forward_matches_roam(case):
    p = policy_mod.load(case["checkpoint"])
    got = p.act(case["obs"])
    want = case["actions"]
    assert got.shape == want.shape
    diff = np.abs(got - want).max()
    print(f"{case['name']}: numpy vs roam, max |diff| {diff:.2g} over {len(want)} observations")
    assert diff <= TOL, f"{case['name']}: numpy forward differs from roam's by {diff}"
    if p.grid is None:
        # Not trivially equal: the actor's actions vary with the observation.
        assert np.ptp(want, axis=0).max() > 1e-3


def _onnx_inputs(p, obs):
    nav = p.meta["env"]["kind"] == "nav"
    if not nav:
        return {"obs": obs}
    nav_cfg = p.meta["env"]["config"]["nav"]
    beams = nav_cfg["beams"]
    # The env's observation is range / max_range: back to metres.
    scan = (obs[:, :beams].astype(np.float64) * nav_cfg["max_range"]).astype(np.float32)
    return {"scan": scan, "state": obs[:, beams:]}


def test_onnx_model_matches_roam(case):
    import onnxruntime as ort

    p = policy_mod.load(case["checkpoint"])
    sess = ort.InferenceSession(str(case["onnx"]), providers=["CPUExecutionProvider"])
    feeds = _onnx_inputs(p, case["obs"])
    assert sorted(i.name for i in sess.get_inputs()) == sorted(feeds)
    out = sess.run(["action"], feeds)[0]
    diff = np.abs(out - case["actions"]).max()
    print(f"{case['name']}: onnxruntime vs roam, max |diff| {diff:.2g} over {len(out)} observations")
    assert diff <= TOL, f"{case['name']}: onnxruntime differs from roam's forward by {diff}"
    # One row at a time too (the batch dimension is symbolic).
    one = sess.run(["action"], {k: v[:1] for k, v in feeds.items()})[0]
    assert np.abs(one - case["actions"][:1]).max() <= TOL


def test_unknown_activation_is_refused(case, tmp_path):
    tensors, header = policy_mod.read_safetensors(case["checkpoint"])
    meta = json.loads(header["roam.checkpoint"])
    meta["network"]["activations"][0] = "gelu"
    p = tmp_path / "bad.safetensors"
    _write_safetensors(p, tensors, {**header, "roam.checkpoint": json.dumps(meta)})
    with pytest.raises(ValueError, match="unknown activation 'gelu'"):
        policy_mod.load(p)


def _write_safetensors(path, tensors, meta):
    header = {"__metadata__": meta}
    blobs, off = [], 0
    for name, arr in tensors.items():
        b = np.ascontiguousarray(arr).tobytes()
        header[name] = {"dtype": "F32", "shape": list(arr.shape), "data_offsets": [off, off + len(b)]}
        blobs.append(b)
        off += len(b)
    h = json.dumps(header).encode()
    with open(path, "wb") as f:
        f.write(len(h).to_bytes(8, "little") + h + b"".join(blobs))
