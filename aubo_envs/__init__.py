"""
Aubo i5 goal environments on MuJoCo, registered with gymnasium on import.

===========================  ==========================================================================================
id                           task
===========================  ==========================================================================================
``AuboReach-v0``             random start and goal joint configurations, joint-delta actions, sparse reward
``AuboReachDense-v0``        as ``AuboReach-v0`` with the dense reward ``-distance``
``AuboReachFixed-v0``        start at zero, the dissertation's fixed goal, absolute joint-target actions, sparse reward
``AuboReachFixedDense-v0``   as ``AuboReachFixed-v0`` with the dense reward
``DoorOpening-v0``           push a hinged door open to a sampled angle, Cartesian tool-tip actions, sparse reward
``DoorOpeningDense-v0``      as ``DoorOpening-v0`` with the dense reward ``-|angle error|``
===========================  ==========================================================================================

All episodes last 50 steps of 50 ms. Every constructor argument can be passed through ``gymnasium.make(id, **kwargs)``.
AuboReach also runs on a robot over ROS 1: ``backend=aubo_envs.ros.RosJointBackend(...)`` (see :mod:`aubo_envs.ros`).
"""

import gymnasium

from aubo_envs.door import DoorOpeningEnv
from aubo_envs.reach import AuboReachEnv

#: Every id this package registers, with the constructor arguments that define it.
ENV_IDS: dict[str, tuple[str, dict]] = {
    "AuboReach-v0": ("aubo_envs.reach:AuboReachEnv", {"goal": "random", "action_mode": "delta", "reward_type": "sparse"}),
    "AuboReachDense-v0": ("aubo_envs.reach:AuboReachEnv", {"goal": "random", "action_mode": "delta", "reward_type": "dense"}),
    "AuboReachFixed-v0": (
        "aubo_envs.reach:AuboReachEnv",
        {"goal": "fixed", "action_mode": "absolute", "reward_type": "sparse"},
    ),
    "AuboReachFixedDense-v0": (
        "aubo_envs.reach:AuboReachEnv",
        {"goal": "fixed", "action_mode": "absolute", "reward_type": "dense"},
    ),
    "DoorOpening-v0": ("aubo_envs.door:DoorOpeningEnv", {"reward_type": "sparse"}),
    "DoorOpeningDense-v0": ("aubo_envs.door:DoorOpeningEnv", {"reward_type": "dense"}),
}

for _env_id, (_entry_point, _kwargs) in ENV_IDS.items():
    # Importing twice (or after a reload) must not re-register and warn.
    if _env_id not in gymnasium.registry:
        gymnasium.register(id=_env_id, entry_point=_entry_point, kwargs=_kwargs, max_episode_steps=50)

__all__ = ["ENV_IDS", "AuboReachEnv", "DoorOpeningEnv"]
