"""Crowd simulation: ORCA humans, a pymunk world, CrowdNav scenarios and a Gymnasium env.

Importing the package registers ``crowdenv/CircleCrossing-v0`` and ``crowdenv/SquareCrossing-v0``
(``gymnasium.make(id, **EnvConfig fields)``); the env module itself is imported lazily so that
``import crowdenv`` stays cheap.
"""

from __future__ import annotations

import gymnasium

ENV_IDS = {
    "crowdenv/CircleCrossing-v0": "circle_crossing",
    "crowdenv/SquareCrossing-v0": "square_crossing",
}

for _env_id, _scenario in ENV_IDS.items():
    if _env_id not in gymnasium.registry:
        gymnasium.register(id=_env_id, entry_point="crowdenv.env:CrowdEnv", kwargs={"scenario": _scenario})

__all__ = ["CrowdEnv", "EnvConfig", "save_episode", "ENV_IDS"]


def __getattr__(name: str):
    if name in ("CrowdEnv", "EnvConfig"):
        from crowdenv import env

        return getattr(env, name)
    if name == "save_episode":
        from crowdenv.render import save_episode

        return save_episode
    raise AttributeError(f"module 'crowdenv' has no attribute {name!r}")
