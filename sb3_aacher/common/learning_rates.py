"""Separate actor and critic learning rates for SB3 actor-critic algorithms.

SB3 drives one learning rate: ``_update_learning_rate`` resets every optimizer to ``lr_schedule`` before each training
call. The mixin below keeps an actor rate and a critic rate instead.
"""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.utils import FloatSchedule, update_learning_rate


class SeparateLearningRatesMixin:
    """Give the actor and the critic optimizers their own (constant or scheduled) learning rates.

    Put it first in the bases of an SB3 actor-critic algorithm with ``self.actor`` and ``self.critic``
    (DDPG, TD3, SAC, TQC): ``class X(SeparateLearningRatesMixin, DDPG)``. The keywords ``actor_learning_rate`` and
    ``critic_learning_rate`` default to ``learning_rate``.
    """

    def __init__(
        self,
        *args: Any,
        actor_learning_rate: float | None = None,
        critic_learning_rate: float | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(*args, **kwargs)
        self.actor_learning_rate = self.learning_rate if actor_learning_rate is None else actor_learning_rate
        self.critic_learning_rate = self.learning_rate if critic_learning_rate is None else critic_learning_rate
        for name in ("actor_learning_rate", "critic_learning_rate"):
            value = getattr(self, name)
            if not callable(value) and value < 0:
                raise ValueError(f"{name}={value!r} must be >= 0")

    def _update_learning_rate(self, optimizers: Any) -> None:
        super()._update_learning_rate(optimizers)  # type: ignore[misc]  # logs train/learning_rate
        progress = self._current_progress_remaining  # type: ignore[attr-defined]
        for optimizer, rate, name in (
            (self.actor.optimizer, self.actor_learning_rate, "actor"),  # type: ignore[attr-defined]
            (self.critic.optimizer, self.critic_learning_rate, "critic"),  # type: ignore[attr-defined]
        ):
            lr = rate(progress) if callable(rate) else FloatSchedule(rate)(progress)
            update_learning_rate(optimizer, lr)
            self.logger.record(f"train/{name}_learning_rate", lr)  # type: ignore[attr-defined]
