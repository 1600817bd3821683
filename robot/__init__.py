"""The filming robot, simulated or real: world, dynamics, framing sensors, the dolly-in
gymnasium envs, the scripted expert and the robot agent. Imports nothing of ours.

Importing `robot` registers `DollyIn-Base-v0` and `DollyIn-Full-v0` with gymnasium.
"""

from gymnasium.envs.registration import register, registry

from robot.config import TaskConfig

ENV_IDS = {"base": "DollyIn-Base-v0", "full": "DollyIn-Full-v0"}

for _task, _env_id in ENV_IDS.items():
    if _env_id not in registry:
        register(
            id=_env_id,
            entry_point="robot.envs.dolly_in:DollyInEnv",
            kwargs={"task": _task},
            max_episode_steps=TaskConfig().max_episode_steps,
        )

__all__ = ["ENV_IDS", "TaskConfig"]
