"""OpenAI baselines' DDPG+HER in SB3 terms: its hyperparameters, and the class that has all of its parts.

The baselines defaults (``baselines/her/experiment/config.py``; the dissertation's section 3.6.1) are gamma 0.98, polyak 0.95
(SB3 ``tau = 1 - polyak = 0.05``), Adam lr 1e-3 for actor and critic, ``random_eps`` 0.3, ``noise_eps`` 0.2, batch
256, a 1e6 replay buffer, HER ``future`` with k = 4, 3 hidden layers of 256, observations normalised (running mean
and std, clipped to +-5), an L2 penalty on the actions (``action_l2`` 1.0) and the TD target clipped to
``[-1/(1-gamma), 0]`` (``clip_return``). :data:`BASELINES_DDPG_HER` holds the constructor keywords,
:data:`BASELINES_NORMALIZE` the ``VecNormalize`` keywords.

:class:`BaselinesDDPG` is that DDPG+HER: AACHER with one actor and one critic, so it has baselines' action penalty,
clipped target, behaviour policy and separate actor and critic learning rates (the GA tunes both).

The authors' training schedule differs from SB3's (docs/aacher.md, "Two schedules"): baselines runs ``n_batches``
gradient steps per cycle and then updates the targets once with its polyak, takes the actor's and the critic's
gradients from the networks before either step, initialises Xavier-uniform with zero biases, and normalises with
eps 0.01 after clipping raw observations to 200. :func:`authors_schedule` gives the AACHER keywords,
:data:`AUTHORS_POLICY_KWARGS` the policy keywords and :data:`sb3_aacher.common.normalize.AUTHORS_NORMALIZER` the
normaliser keywords; the paper's zoo configs use all three.
"""

from __future__ import annotations

from typing import Any

from sb3_aacher.aacher import AACHER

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

#: policy keywords of the authors' initialisation: Xavier-uniform weights, zero biases
AUTHORS_POLICY_KWARGS: dict[str, Any] = {"weight_init": "xavier_uniform"}


def authors_schedule(n_batches: int) -> dict[str, Any]:
    """AACHER keywords of the authors' schedule with ``n_batches`` gradient steps per cycle: one Polyak update per
    cycle (``tau`` is then ``1 - polyak`` of baselines, applied once per cycle) and simultaneous gradients."""
    return {"target_update_interval": max(int(n_batches), 1), "simultaneous_gradients": True}


class BaselinesDDPG(AACHER):
    """
    Baselines' DDPG+HER, the DDPG+HER that GA+DDPG+HER tunes: :class:`~sb3_aacher.AACHER` with one actor and one
    critic, and baselines' ``action_l2=1.0`` and ``clip_return=True`` as defaults. SB3's own DDPG has neither term;
    with them left out, DDPG+HER never left the do-nothing floor on FetchPush-v4 in 800,000 env steps, and with them it
    learns (docs/results/table_3_2.md).

    :param policy: the policy model (``MlpPolicy`` or ``MultiInputPolicy``)
    :param env: the environment to learn from
    :param action_l2: weight of the penalty on the squared scaled action in the actor loss
    :param clip_return: clip the TD target to ``[-1/(1-gamma), 0]``
    :param kwargs: every other keyword of :class:`~sb3_aacher.AACHER` (``n_actors`` and ``n_critics`` are 1), the
        authors' schedule among them (``**authors_schedule(n_batches)``, as ``zoo_configs/ddpg_her.yml`` sets it)
    """

    def __init__(self, policy: Any, env: Any, *, action_l2: float = 1.0, clip_return: bool = True, **kwargs: Any) -> None:
        for key in ("n_actors", "n_critics"):
            if kwargs.setdefault(key, 1) != 1:
                raise ValueError(f"BaselinesDDPG has one actor and one critic, got {key}={kwargs[key]!r}; use AACHER")
        super().__init__(policy, env, action_l2=action_l2, clip_return=clip_return, **kwargs)
