"""OpenAI baselines' DDPG+HER in SB3 terms: its hyperparameters, and the DDPG class that accepts all of them.

The baselines defaults (``baselines/her/experiment/config.py``; SPEC sections 1-2) are gamma 0.98, polyak 0.95
(SB3 ``tau = 1 - polyak = 0.05``), Adam lr 1e-3 for actor and critic, ``random_eps`` 0.3, ``noise_eps`` 0.2, batch
256, a 1e6 replay buffer, HER ``future`` with k = 4, 3 hidden layers of 256, observations normalised (running mean
and std, clipped to +-5) and an L2 penalty on the actions (``action_l2`` 1.0; plain SB3 DDPG has no such term, AACHER
has it). :data:`BASELINES_DDPG_HER` holds the constructor keywords, :data:`BASELINES_NORMALIZE` the ``VecNormalize``
keywords.


:class:`BaselinesDDPG` is SB3's DDPG with separate actor and critic learning rates
(:class:`~sb3_aacher.common.learning_rates.SeparateLearningRatesMixin`; the GA tunes both) and with the baselines
exploration of :mod:`sb3_aacher.exploration`.
"""

from __future__ import annotations

from typing import Any

from sb3_aacher.common.learning_rates import SeparateLearningRatesMixin
from sb3_aacher.exploration import RandomEpsDDPG

#: polyak p of baselines is SB3's tau = 1 - p
BASELINES_POLYAK = 0.95

#: SB3 constructor keywords of baselines' DDPG+HER (with ``replay_buffer_class=HerReplayBuffer`` added by the caller)
BASELINES_DDPG_HER: dict[str, Any] = {
    "learning_rate": 1e-3,
    "buffer_size": 1_000_000,
    "batch_size": 256,
    "tau": round(1.0 - BASELINES_POLYAK, 6),
    "gamma": 0.98,
    "random_eps": 0.3,
    "noise_eps": 0.2,
    "learning_starts": 0,
    "replay_buffer_kwargs": {"goal_selection_strategy": "future", "n_sampled_goal": 4},
    "policy_kwargs": {"net_arch": [256, 256, 256]},
}

#: ``VecNormalize`` keywords: observations only, clipped to +-5 as in baselines
BASELINES_NORMALIZE: dict[str, Any] = {"norm_obs": True, "norm_reward": False, "clip_obs": 5.0}


class BaselinesDDPG(SeparateLearningRatesMixin, RandomEpsDDPG):
    """SB3 DDPG with the baselines behaviour policy (``random_eps``, ``noise_eps``) and separate actor and critic
    learning rates (``actor_learning_rate``, ``critic_learning_rate``): the DDPG+HER that GA+DDPG+HER tunes."""
