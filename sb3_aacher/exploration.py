"""Baselines-style exploration for any SB3 off-policy algorithm.

The behaviour policy of OpenAI baselines' DDPG+HER (``her/ddpg.py``) is

    u = clip(mu(s) + N(0, noise_eps * max_u), -max_u, max_u)
    u = uniform random action          with probability random_eps

SB3 has the Gaussian part (``NormalActionNoise``) but not the random-action part. ``RandomActionMixin`` adds it to
any :class:`~stable_baselines3.common.off_policy_algorithm.OffPolicyAlgorithm` through its ``_sample_action`` hook, and
:func:`with_random_actions` builds such a subclass (cached, so the same class comes back for the same base).
"""

from __future__ import annotations

import functools
import numbers
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3 import DDPG
from stable_baselines3.common.noise import ActionNoise, NormalActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm


def check_probability(name: str, value: Any) -> float:
    """Return ``value`` as a float in [0, 1], or raise a ``ValueError`` that names it."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not 0.0 <= float(value) <= 1.0:
        raise ValueError(f"{name}={value!r} must be a number in [0, 1]")
    return float(value)


def gaussian_action_noise(noise_eps: float, action_space: spaces.Space) -> NormalActionNoise:
    """Gaussian noise of std ``noise_eps * max_u`` in SB3's scaled action space, where ``max_u`` is 1."""
    if not isinstance(action_space, spaces.Box):
        raise ValueError(f"noise_eps needs a Box action space, got {action_space!r}")
    dim = int(np.prod(action_space.shape))
    return NormalActionNoise(mean=np.zeros(dim), sigma=noise_eps * np.ones(dim))


def resolve_action_noise(
    noise_eps: float | None, action_noise: ActionNoise | None, action_space: spaces.Space
) -> ActionNoise | None:
    """Turn the baselines ``noise_eps`` into SB3's ``action_noise``; giving both is ambiguous."""
    if noise_eps is None:
        return action_noise
    noise_eps = check_probability("noise_eps", noise_eps)
    if action_noise is not None:
        raise ValueError(f"give noise_eps={noise_eps} or action_noise={action_noise!r}, not both")
    return gaussian_action_noise(noise_eps, action_space)


class RandomActionMixin:
    """Replace the behaviour action by a uniformly random one with probability ``random_eps``, per env.

    Put it before the algorithm in the bases (``class X(RandomActionMixin, DDPG)``) and set ``self.random_eps``
    before training. The random action is also what the replay buffer stores, as in baselines. Test-time
    ``predict`` is untouched.
    """

    random_eps: float = 0.0

    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        action, buffer_action = super()._sample_action(learning_starts, action_noise, n_envs)  # type: ignore[misc]
        if self.random_eps > 0.0 and self.num_timesteps >= learning_starts:  # type: ignore[attr-defined]
            explore = np.random.random(n_envs) < self.random_eps
            if explore.any():
                random_action = np.array([self.action_space.sample() for _ in range(int(explore.sum()))])  # type: ignore[attr-defined]
                action = action.copy()
                action[explore] = random_action
                buffer_action = buffer_action.copy()
                buffer_action[explore] = self.policy.scale_action(random_action)  # type: ignore[attr-defined]
        return action, buffer_action


@functools.cache
def with_random_actions(algorithm_class: type[OffPolicyAlgorithm]) -> type[OffPolicyAlgorithm]:
    """Return ``algorithm_class`` with the baselines exploration keywords ``random_eps`` and ``noise_eps``.

    ``noise_eps`` builds ``NormalActionNoise(0, noise_eps)`` in the scaled action space (do not also pass
    ``action_noise``). Example: ``with_random_actions(TQC)("MultiInputPolicy", env, random_eps=0.3, noise_eps=0.2)``.
    """
    if not (isinstance(algorithm_class, type) and issubclass(algorithm_class, OffPolicyAlgorithm)):
        raise ValueError(f"{algorithm_class=} must be an SB3 OffPolicyAlgorithm subclass")

    def __init__(self, policy, env, *args, random_eps: float = 0.0, noise_eps: float | None = None, **kwargs):
        self.random_eps = check_probability("random_eps", random_eps)
        self.noise_eps = noise_eps
        # The env may still be an id here: the noise is built once the action space is known.
        init_setup_model = kwargs.pop("_init_setup_model", True)
        algorithm_class.__init__(self, policy, env, *args, _init_setup_model=False, **kwargs)
        if env is not None:  # without an env (SB3's load) the saved noise is restored instead
            self.action_noise = resolve_action_noise(noise_eps, self.action_noise, self.action_space)
        if init_setup_model:
            self._setup_model()

    name = f"RandomEps{algorithm_class.__name__}"
    return type(name, (RandomActionMixin, algorithm_class), {"__init__": __init__, "__module__": __name__})


#: SB3's DDPG with the baselines behaviour policy: the GA+DDPG+HER algorithm of the dissertation.
RandomEpsDDPG = with_random_actions(DDPG)
