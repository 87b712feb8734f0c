"""A roam checkpoint's policy in numpy (docs/checkpoints.md).

Reads a ``.safetensors`` checkpoint without the safetensors package (8-byte
little-endian header length, JSON header, raw tensors), rebuilds the served
network from the ``roam.checkpoint`` metadata (layer sizes and one activation
per layer: relu, tanh, identity), and runs it the way roam does: reduce the
laser beams (min-pool them into sectors, or encode them into NMF features with
the checkpoint's basis: :class:`NmfEncoder`), forward, for Double DQN take the
grid action of the largest Q-value, then scale the normalised action to the
env's bounds. ``orchestrator eval --dump-actions`` writes roam's own actions to
compare with.
"""

import json
import struct

import numpy as np

META_KEY = "roam.checkpoint"
FORMAT_VERSION = 1
BASIS_TENSOR = "reduction.nmf.basis"
_DTYPES = {"F32": np.float32, "F64": np.float64, "I64": np.int64, "I32": np.int32, "U8": np.uint8}
_ACTIVATIONS = {
    "relu": lambda x: np.maximum(x, np.float32(0.0)),
    "tanh": np.tanh,
    "identity": lambda x: x,
}


def read_safetensors(path):
    """(tensors: name -> ndarray, metadata: dict of str) of a safetensors file."""
    with open(path, "rb") as f:
        data = f.read()
    if len(data) < 8:
        raise ValueError(f"{path}: too short for a safetensors file ({len(data)} bytes)")
    (n,) = struct.unpack("<Q", data[:8])
    if 8 + n > len(data):
        raise ValueError(f"{path}: header of {n} bytes but the file has {len(data)}")
    header = json.loads(data[8 : 8 + n].decode("utf-8"))
    meta = header.pop("__metadata__", {}) or {}
    body = memoryview(data)[8 + n :]
    tensors = {}
    for name, t in header.items():
        if t["dtype"] not in _DTYPES:
            raise ValueError(f"{path}: tensor {name}: dtype {t['dtype']} not supported")
        start, end = t["data_offsets"]
        arr = np.frombuffer(body[start:end], dtype=_DTYPES[t["dtype"]]).reshape(t["shape"])
        tensors[name] = arr
    return tensors, meta


class Policy:
    """The policy of one checkpoint: ``act(obs)`` maps raw env observations
    (one row, or a batch ``[n, raw_obs_dim]``) to env actions."""

    def __init__(self, meta, layers, path="<checkpoint>", nmf_basis=None):
        self.meta = meta
        self.path = path
        self.layers = layers  # [(weight [out, in] f32, bias [out] f32, activation name)]
        obs = meta["observation"]
        self.obs_dim = obs["obs_dim"]
        self.pool_bounds = obs.get("pool_bounds")
        self.nmf = None
        if obs.get("reduction") == "nmf":
            self.nmf = NmfEncoder.from_checkpoint(obs, nmf_basis, path)
        elif obs.get("reduction") not in (None, "minpool"):
            raise ValueError(f"{path}: unknown laser reduction {obs['reduction']!r} (known: minpool, nmf)")
        elif obs.get("laser_bins") is not None and self.pool_bounds is None:
            beams, bins = obs["laser_beams"], obs["laser_bins"]
            self.pool_bounds = [j * beams // bins for j in range(bins + 1)]
        self.raw_obs_dim = obs.get("raw_obs_dim") or self.obs_dim
        action = meta["action"]
        self.act_dim = action["act_dim"]
        self.grid = None
        if action["kind"] == "grid":
            self.grid = grid_table(action["bins"], self.act_dim)
        env = meta.get("env") or {}
        self.action_low = np.asarray(env.get("action_low") or [-1.0] * self.act_dim, dtype=np.float32)
        self.action_high = np.asarray(env.get("action_high") or [1.0] * self.act_dim, dtype=np.float32)

    @classmethod
    def load(cls, path):
        tensors, header = read_safetensors(path)
        if META_KEY not in header:
            raise ValueError(
                f"{path}: no {META_KEY} metadata (a format-0 checkpoint of roam before the schema); "
                "resume its run once with this roam to write a format-1 checkpoint"
            )
        meta = json.loads(header[META_KEY])
        if meta.get("format_version") != FORMAT_VERSION:
            raise ValueError(
                f"{path}: checkpoint format version {meta.get('format_version')}, this reader reads {FORMAT_VERSION}"
            )
        dims, acts = meta["network"]["layers"], meta["network"]["activations"]
        if len(acts) != len(dims) - 1:
            raise ValueError(f"{path}: {len(acts)} activations for layers {dims}")
        prefix = "q" if meta["algorithm"] == "ddqn" else "actor"
        layers = []
        for i, act in enumerate(acts):
            if act not in _ACTIVATIONS:
                raise ValueError(f"{path}: layer {i}: unknown activation {act!r} (known: {sorted(_ACTIVATIONS)})")
            w = tensors.get(f"{prefix}.{2 * i}.weight")
            b = tensors.get(f"{prefix}.{2 * i}.bias")
            if w is None or b is None or w.shape != (dims[i + 1], dims[i]) or b.shape != (dims[i + 1],):
                raise ValueError(f"{path}: {prefix}.{2 * i}.weight/bias missing or not [{dims[i + 1]}, {dims[i]}]")
            layers.append((w.astype(np.float32), b.astype(np.float32), act))
        return cls(meta, layers, path, nmf_basis=tensors.get(BASIS_TENSOR))

    def reduce(self, obs):
        """Reduces the laser part of raw observations ``[n, raw_obs_dim]``: NMF
        features or sector minima, the rest passed through."""
        if self.nmf is not None:
            h, _ = self.nmf.encode(obs[:, : self.nmf.beams])
            return np.concatenate([h, obs[:, self.nmf.beams :]], axis=1)
        if self.pool_bounds is None:
            return obs
        b = self.pool_bounds
        pooled = [obs[:, b[j] : b[j + 1]].min(axis=1) for j in range(len(b) - 1)]
        return np.concatenate([np.stack(pooled, axis=1), obs[:, b[-1] :]], axis=1)

    def forward(self, x):
        """The network's output (normalised action, or Q-values) for reduced inputs."""
        h = np.asarray(x, dtype=np.float32)
        for w, b, act in self.layers:
            h = _ACTIVATIONS[act](h @ w.T + b).astype(np.float32)
        return h

    def act(self, obs):
        """Env actions for raw observations (one row or a batch)."""
        obs = np.asarray(obs, dtype=np.float32)
        single = obs.ndim == 1
        obs = obs.reshape(-1, self.raw_obs_dim)
        y = self.forward(self.reduce(obs))
        a = self.grid[np.argmax(y, axis=1)] if self.grid is not None else y
        a = np.clip(a, np.float32(-1.0), np.float32(1.0))
        out = self.action_low + (a + np.float32(1.0)) * np.float32(0.5) * (self.action_high - self.action_low)
        out = out.astype(np.float32)
        return out[0] if single else out


def _ordered_sum(x, axis):
    """Sum along ``axis`` adding in index order (``np.sum`` adds pairwise), in
    ``x``'s dtype: the last entry of the running sum."""
    return np.add.accumulate(x, axis=axis).take(-1, axis=axis)


class NmfEncoder:
    """roam's NMF encoder (``roam_rl::nmf::encode``, defined step by step in
    docs/nmf.md) in float32: scans ``v`` ``[n, beams]`` to features ``h >= 0`` ``[n, rank]``
    for the fixed basis ``W`` ``[beams, rank]``, every sum in roam's index order and
    every operation roam's, so the features are roam's bits (the per-row early
    stop compares two sums: a different order could stop a row a sweep apart)."""

    def __init__(self, basis, iters, tol):
        self.w = np.ascontiguousarray(basis, dtype=np.float32)
        self.beams, self.rank = self.w.shape
        self.iters = int(iters)
        self.tol = np.float32(tol)  # roam compares in f32: `tol as f32`
        # G = WᵀW, G_ab = Σ_i W_ia W_ib over i in order (roam_rl::nmf::gram).
        g = np.zeros((self.rank, self.rank), dtype=np.float32)
        for row in self.w:
            g += np.outer(row, row)
        self.gram = g
        self.gram_sum = _ordered_sum(g.ravel(), 0)

    @classmethod
    def from_checkpoint(cls, obs, basis, path):
        enc, beams, bins = obs.get("nmf_encoder"), obs.get("laser_beams"), obs.get("laser_bins")
        if enc is None:
            raise ValueError(f"{path}: NMF reduction without its encoder settings (observation.nmf_encoder)")
        if basis is None:
            raise ValueError(f"{path}: NMF reduction but no basis tensor {BASIS_TENSOR!r}")
        if basis.shape != (beams, bins):
            raise ValueError(f"{path}: NMF basis of shape {list(basis.shape)}, the observation needs [{beams}, {bins}]")
        if not np.all(np.isfinite(basis) & (basis >= 0)):
            raise ValueError(f"{path}: NMF basis has negative or non-finite entries")
        return cls(basis, enc["iters"], enc["tol"])

    def encode(self, v):
        """(features ``[n, rank]`` float32, sweeps run per row ``[n]``)."""
        v = np.asarray(v, dtype=np.float32)
        n, r = v.shape[0], self.rank
        # Step 1: v⁺ = max(v, 0), b_a = Σ_i W_ia v⁺_i over i in order.
        vplus = np.where(v > 0, v, np.float32(0.0))
        b = np.zeros((n, r), dtype=np.float32)
        for i in range(self.beams):
            b += vplus[:, i : i + 1] * self.w[i]
        # Step 2: h = α, α = Σ_a b_a / Σ_ac G_ac (0 unless that is > 0).
        if self.gram_sum > 0:
            alpha = _ordered_sum(b, 1) / self.gram_sum
        else:
            alpha = np.zeros(n, dtype=np.float32)
        h = np.repeat(alpha[:, None], r, axis=1).astype(np.float32)
        # Step 3: Jacobi sweeps; a row stops after the sweep that changed it little.
        running = np.ones(n, dtype=bool)
        sweeps = np.zeros(n, dtype=np.int64)
        for _ in range(self.iters):
            if not running.any():
                break
            d = np.zeros((n, r), dtype=np.float32)
            for c in range(r):
                d += h[:, c : c + 1] * self.gram[c]
            with np.errstate(divide="ignore", invalid="ignore"):
                new = np.where(d > 0, h * (b / d), h)
            old, h = h, np.where(running[:, None], new, h)
            sweeps += running
            if self.tol > 0:
                # An entry that was not updated adds |h - h| = 0, as in roam.
                change = _ordered_sum(np.abs(new - old), 1)
                running &= ~(change <= self.tol * _ordered_sum(new, 1))
        return h, sweeps


def grid_table(bins, act_dim):
    """Row k: grid action k, normalised (``rl::action_grid::ActionGrid::action_of``)."""
    table = np.zeros((bins**act_dim, act_dim), dtype=np.float32)
    for k in range(bins**act_dim):
        r = k
        for d in range(act_dim):
            table[k, d] = np.float32(-1.0) + np.float32(2.0) * np.float32(r % bins) / np.float32(bins - 1)
            r //= bins
    return table


def load(path):
    """The policy of the checkpoint at ``path``."""
    return Policy.load(path)
