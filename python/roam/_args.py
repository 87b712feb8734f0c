"""Argument checks shared by :class:`roam.env.RoamEnv` and :class:`roam.vector.RoamVectorEnv`."""

import os

RENDER_MODES = ["rgb_array"]


def config_path(config):
    """``config`` (a path, ``os.PathLike`` or ``None``) as a string for the native module."""
    if config is None:
        return None
    path = os.fspath(config)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"roam configuration file {path!r} does not exist")
    return path


def render_mode(mode):
    """``mode`` if it is one roam renders (``None`` or ``"rgb_array"``)."""
    if mode is not None and mode not in RENDER_MODES:
        raise ValueError(f"render_mode={mode!r}; allowed: None, {', '.join(map(repr, RENDER_MODES))}")
    return mode


def overrides(kwargs: dict) -> dict:
    """Configuration keywords with path-like values turned into strings."""
    return {k: os.fspath(v) if isinstance(v, os.PathLike) else v for k, v in kwargs.items()}
