"""The Gymnasium ids of roam's environments, registered on ``import roam``.

Each id has an ``entry_point`` (one :class:`roam.env.RoamEnv`) and a
``vector_entry_point`` (:class:`roam.vector.RoamVectorEnv`), so
``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``
gives the batched Rust env. Episode limits are the simulators' own (they truncate
by themselves), so no ``TimeLimit`` wrapper is added.
"""

import gymnasium

from roam._roam import scenes

ENTRY_POINT = "roam.env:RoamEnv"
VECTOR_ENTRY_POINT = "roam.vector:RoamVectorEnv"


def _ids() -> dict:
    ids = {"roam/Nav-v0": {"kind": "nav"}}
    for n in scenes():
        ids[f"roam/NavScene{n}-v0"] = {"kind": "nav", "scene": n}
    ids["roam/Tracking-v0"] = {"kind": "tracking"}
    ids["roam/Pendulum-v0"] = {"kind": "pendulum"}
    return ids


ENV_IDS: dict = _ids()


def register_envs() -> None:
    """Registers every id of :data:`ENV_IDS` that is not registered yet."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point=ENTRY_POINT,
                vector_entry_point=VECTOR_ENTRY_POINT,
                kwargs=dict(kwargs),
            )
