"""sb3-aacher: AACHER (multi-actor multi-critic DDPG + HER) and DDPG+HER helpers for Stable-Baselines3."""

from sb3_aacher.aacher import AACHER
from sb3_aacher.common.her_buffer import FastHerReplayBuffer
from sb3_aacher.exploration import RandomActionMixin, RandomEpsDDPG, with_random_actions

__all__ = ["AACHER", "FastHerReplayBuffer", "RandomActionMixin", "RandomEpsDDPG", "with_random_actions"]
__version__ = "0.1.0"
