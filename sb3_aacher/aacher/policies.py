"""Policies for AACHER: an ensemble of D actors and an ensemble of P critics whose outputs are averaged."""

from __future__ import annotations

from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BaseModel, BasePolicy
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, CombinedExtractor, FlattenExtractor
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_aacher.common.ensemble import EnsembleMLP, check_weight_init


def _check_arch(net_arch: Any) -> list[int]:
    if isinstance(net_arch, dict):
        raise ValueError(f"{net_arch=}: AACHER takes one list of layer widths for actors and critics, e.g. [256, 256, 256]")
    if not isinstance(net_arch, list | tuple) or not all(
        isinstance(w, int) and not isinstance(w, bool) and w > 0 for w in net_arch
    ):
        raise ValueError(f"{net_arch=} must be a list of positive layer widths")
    return list(net_arch)


class EnsembleActor(BasePolicy):
    """D deterministic actors; ``forward`` returns their average action ``mu_avg(s) = (1/D) sum_i mu_i(s)``.

    :param observation_space: observation space
    :param action_space: action space
    :param n_actors: number of actors D
    :param net_arch: hidden layer widths of each actor
    :param features_extractor: extractor shared by the members (parameter-free for ``MlpPolicy``/``MultiInputPolicy``)
    :param features_dim: width of the extracted features
    :param activation_fn: activation class
    :param layer_norm: layer normalisation in the hidden layers
    :param normalize_images: divide image observations by 255
    :param weight_init: initialisation of the linear layers (``"default"`` or baselines' ``"xavier_uniform"``)
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        n_actors: int,
        net_arch: list[int],
        features_extractor: nn.Module,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        layer_norm: bool = False,
        normalize_images: bool = True,
        weight_init: str = "default",
    ):
        super().__init__(
            observation_space,
            action_space,
            features_extractor=features_extractor,
            normalize_images=normalize_images,
            squash_output=True,
        )
        self.n_actors = n_actors
        self.net_arch = net_arch
        self.features_dim = features_dim
        self.activation_fn = activation_fn
        self.layer_norm = layer_norm
        self.weight_init = weight_init
        action_dim = get_action_dim(self.action_space)
        self.mu = EnsembleMLP(
            n_actors,
            features_dim,
            action_dim,
            net_arch,
            activation_fn,
            layer_norm,
            squash_output=True,
            weight_init=weight_init,
        )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                n_actors=self.n_actors,
                net_arch=self.net_arch,
                features_dim=self.features_dim,
                activation_fn=self.activation_fn,
                layer_norm=self.layer_norm,
                weight_init=self.weight_init,
                features_extractor=self.features_extractor,
            )
        )
        return data

    def all_actions(self, obs: PyTorchObs) -> th.Tensor:
        """:return: every member's action, ``(D, B, action_dim)``, in [-1, 1]"""
        return self.mu(self.extract_features(obs, self.features_extractor))

    def forward(self, obs: PyTorchObs) -> th.Tensor:
        return self.all_actions(obs).mean(dim=0)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        # The averaged actor is deterministic; exploration noise is added by the algorithm.
        return self(observation)


class EnsembleCritic(BaseModel):
    """P critics; ``forward`` returns their average ``Q_avg(s, a) = (1/P) sum_j Q_j(s, a)``.

    :param observation_space: observation space
    :param action_space: action space
    :param n_critics: number of critics P
    :param net_arch: hidden layer widths of each critic
    :param features_extractor: extractor shared by the members
    :param features_dim: width of the extracted features
    :param activation_fn: activation class
    :param layer_norm: layer normalisation in the hidden layers
    :param normalize_images: divide image observations by 255
    :param share_features_extractor: whether the extractor is the actor's (its gradient then stays with the actor)
    :param weight_init: initialisation of the linear layers (``"default"`` or baselines' ``"xavier_uniform"``)
    """

    features_extractor: BaseFeaturesExtractor

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        n_critics: int,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        layer_norm: bool = False,
        normalize_images: bool = True,
        share_features_extractor: bool = False,
        weight_init: str = "default",
    ):
        super().__init__(
            observation_space, action_space, features_extractor=features_extractor, normalize_images=normalize_images
        )
        self.n_critics = n_critics
        self.share_features_extractor = share_features_extractor
        action_dim = get_action_dim(self.action_space)
        self.q_net = EnsembleMLP(
            n_critics, features_dim + action_dim, 1, net_arch, activation_fn, layer_norm, weight_init=weight_init
        )

    def all_q_values(self, obs: PyTorchObs, actions: th.Tensor, members: th.Tensor | None = None) -> th.Tensor:
        """:param members: indices of the critics to evaluate (``None``: all P)
        :return: the Q-value of every critic evaluated, ``(P, B, 1)`` or ``(len(members), B, 1)``"""
        with th.set_grad_enabled(not self.share_features_extractor):
            features = self.extract_features(obs, self.features_extractor)
        return self.q_net(th.cat([features, actions], dim=1), members)

    def forward(self, obs: PyTorchObs, actions: th.Tensor) -> th.Tensor:
        return self.all_q_values(obs, actions).mean(dim=0)


class AACHERPolicy(BasePolicy):
    """Actor and critic ensembles of AACHER, each with its own target ensemble.

    :param observation_space: observation space
    :param action_space: action space
    :param lr_schedule: learning rate schedule (the algorithm sets separate actor and critic rates at each update)
    :param n_actors: number of actors D
    :param n_critics: number of critics P
    :param net_arch: hidden layer widths, the same for every actor and critic (paper: ``[256, 256, 256]``)
    :param activation_fn: activation class
    :param layer_norm: layer normalisation in the hidden layers (the dissertation uses it, the authors' code does not)
    :param features_extractor_class: features extractor class
    :param features_extractor_kwargs: its keyword arguments
    :param normalize_images: divide image observations by 255
    :param optimizer_class: optimizer class, one instance over all actors and one over all critics
    :param optimizer_kwargs: its keyword arguments, excluding the learning rate (Adam defaults to ``fused=True``)
    :param share_features_extractor: share the actor's features extractor with the critics
    :param weight_init: initialisation of every linear layer: ``"default"`` (``nn.Linear``'s) or ``"xavier_uniform"``
        (the authors' baselines code: Xavier-uniform weights, zero biases)
    """

    actor: EnsembleActor
    actor_target: EnsembleActor
    critic: EnsembleCritic
    critic_target: EnsembleCritic

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        n_actors: int = 10,
        n_critics: int = 10,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        layer_norm: bool = False,
        features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        share_features_extractor: bool = False,
        weight_init: str = "default",
    ):
        super().__init__(
            observation_space,
            action_space,
            features_extractor_class,
            features_extractor_kwargs,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            squash_output=True,
            normalize_images=normalize_images,
        )
        # Fused Adam updates the large stacked ensemble tensors in one kernel, several times faster than foreach.
        if optimizer_class in (th.optim.Adam, th.optim.AdamW) and not {"fused", "foreach"} & self.optimizer_kwargs.keys():
            self.optimizer_kwargs["fused"] = True
        self.n_actors = n_actors
        self.n_critics = n_critics
        self.net_arch = _check_arch([256, 256, 256] if net_arch is None else net_arch)
        self.activation_fn = activation_fn
        self.layer_norm = layer_norm
        self.share_features_extractor = share_features_extractor
        self.weight_init = check_weight_init(weight_init)
        self._build(lr_schedule)

    def _net_kwargs(self, features_extractor: BaseFeaturesExtractor | None) -> dict[str, Any]:
        kwargs = dict(
            observation_space=self.observation_space,
            action_space=self.action_space,
            net_arch=self.net_arch,
            activation_fn=self.activation_fn,
            layer_norm=self.layer_norm,
            normalize_images=self.normalize_images,
            weight_init=self.weight_init,
        )
        return self._update_features_extractor(kwargs, features_extractor)

    def make_actor(self, features_extractor: BaseFeaturesExtractor | None = None) -> EnsembleActor:
        return EnsembleActor(n_actors=self.n_actors, **self._net_kwargs(features_extractor)).to(self.device)

    def make_critic(self, features_extractor: BaseFeaturesExtractor | None = None) -> EnsembleCritic:
        kwargs = self._net_kwargs(features_extractor)
        return EnsembleCritic(n_critics=self.n_critics, share_features_extractor=self.share_features_extractor, **kwargs).to(
            self.device
        )

    def _build(self, lr_schedule: Schedule) -> None:
        self.actor = self.make_actor()
        self.actor_target = self.make_actor()
        self.actor_target.load_state_dict(self.actor.state_dict())
        self.actor.optimizer = self.optimizer_class(self.actor.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[call-arg]

        if self.share_features_extractor:
            self.critic = self.make_critic(self.actor.features_extractor)
            self.critic_target = self.make_critic(self.actor_target.features_extractor)
            critic_parameters = [p for name, p in self.critic.named_parameters() if "features_extractor" not in name]
        else:
            self.critic = self.make_critic()
            self.critic_target = self.make_critic()
            critic_parameters = list(self.critic.parameters())
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic.optimizer = self.optimizer_class(critic_parameters, lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[call-arg]

        self.actor_target.set_training_mode(False)
        self.critic_target.set_training_mode(False)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                n_actors=self.n_actors,
                n_critics=self.n_critics,
                net_arch=self.net_arch,
                activation_fn=self.activation_fn,
                layer_norm=self.layer_norm,
                lr_schedule=self._dummy_schedule,
                optimizer_class=self.optimizer_class,
                optimizer_kwargs=self.optimizer_kwargs,
                features_extractor_class=self.features_extractor_class,
                features_extractor_kwargs=self.features_extractor_kwargs,
                share_features_extractor=self.share_features_extractor,
                weight_init=self.weight_init,
            )
        )
        return data

    def forward(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self._predict(observation, deterministic=deterministic)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self.actor(observation)

    def set_training_mode(self, mode: bool) -> None:
        self.actor.set_training_mode(mode)
        self.critic.set_training_mode(mode)
        self.training = mode


MlpPolicy = AACHERPolicy


class MultiInputPolicy(AACHERPolicy):
    """AACHER policy for ``Dict`` observations (goal-conditioned envs with HER): the keys are flattened and concatenated.

    Takes the parameters of :class:`AACHERPolicy`, with ``CombinedExtractor`` as the default extractor.
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        features_extractor_class: type[BaseFeaturesExtractor] = CombinedExtractor,
        **kwargs: Any,
    ):
        super().__init__(
            observation_space, action_space, lr_schedule, features_extractor_class=features_extractor_class, **kwargs
        )
