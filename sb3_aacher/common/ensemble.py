"""Vectorised ensembles of MLPs: E independent networks evaluated as batched matrix products.

The member dimension leads every weight, ``(E, in, out)``, so one ``baddbmm`` evaluates a layer of all members.
When all members read the same input (the critics of AACHER read one ``(s, a)`` batch, the actors one ``s``
batch), that input is broadcast over the member dimension. Members never share weights. A subset of the members can
be evaluated on its own (``members=``), as REDQ's target evaluates only the critics it drew.
"""

from __future__ import annotations

import math

import torch as th
from torch import nn

#: weight initialisations of :class:`EnsembleLinear`: ``"default"`` is ``nn.Linear``'s, ``"xavier_uniform"`` baselines'
WEIGHT_INITS = ("default", "xavier_uniform")


def check_weight_init(weight_init: str) -> str:
    """Return ``weight_init`` if it is one of :data:`WEIGHT_INITS`, else raise a ``ValueError`` that names it."""
    if weight_init not in WEIGHT_INITS:
        raise ValueError(f"{weight_init=} must be one of {', '.join(map(repr, WEIGHT_INITS))}")
    return weight_init


class EnsembleLinear(nn.Module):
    """``E`` independent affine layers, ``y_e = x_e W_e + b_e``.

    With ``weight_init="default"`` each member is initialised exactly as ``nn.Linear`` would initialise it (weights
    and biases uniform in ``+-1/sqrt(in)``); with ``"xavier_uniform"`` as OpenAI baselines' HER initialises its dense
    layers (``tf.contrib.layers.xavier_initializer``: weights uniform in ``+-sqrt(6/(in+out))``, biases zero).

    :param n_members: number of independent layers E
    :param in_features: input width
    :param out_features: output width
    :param weight_init: one of :data:`WEIGHT_INITS`
    """

    def __init__(self, n_members: int, in_features: int, out_features: int, weight_init: str = "default"):
        super().__init__()
        self.n_members = n_members
        self.in_features = in_features
        self.out_features = out_features
        self.weight_init = check_weight_init(weight_init)
        self.weight = nn.Parameter(th.empty(n_members, in_features, out_features))
        self.bias = nn.Parameter(th.empty(n_members, 1, out_features))
        self.reset_parameters()

    def reset_parameters(self) -> None:
        if self.weight_init == "xavier_uniform":
            bound = math.sqrt(6.0 / (self.in_features + self.out_features))
            nn.init.uniform_(self.weight, -bound, bound)
            nn.init.zeros_(self.bias)
            return
        bound = 1.0 / math.sqrt(self.in_features)
        nn.init.uniform_(self.weight, -bound, bound)
        nn.init.uniform_(self.bias, -bound, bound)

    def forward(self, x: th.Tensor, members: th.Tensor | None = None) -> th.Tensor:
        """:param x: ``(B, in)`` read by every member, or ``(E, B, in)`` one batch per member
        :param members: indices of the members to evaluate (``None``: all); ``E`` is then their number
        :return: ``(E, B, out)``"""
        weight, bias = (self.weight, self.bias) if members is None else (self.weight[members], self.bias[members])
        if x.dim() == 2:
            # A shared input is broadcast, not copied per member; the output stays contiguous (E, B, out).
            x = x.expand(weight.shape[0], *x.shape)
        return th.baddbmm(bias, x, weight)

    def extra_repr(self) -> str:
        return f"n_members={self.n_members}, in_features={self.in_features}, out_features={self.out_features}"


class EnsembleLayerNorm(nn.Module):
    """Layer normalisation over the feature dimension with a separate gain and bias per member.

    :param n_members: number of members E
    :param features: feature width
    """

    def __init__(self, n_members: int, features: int, eps: float = 1e-5):
        super().__init__()
        self.eps = eps
        self.weight = nn.Parameter(th.ones(n_members, 1, features))
        self.bias = nn.Parameter(th.zeros(n_members, 1, features))

    def forward(self, x: th.Tensor, members: th.Tensor | None = None) -> th.Tensor:
        """:param x: ``(E, B, features)``
        :param members: indices of the ``E`` members that ``x`` belongs to (``None``: all)"""
        weight, bias = (self.weight, self.bias) if members is None else (self.weight[members], self.bias[members])
        return nn.functional.layer_norm(x, x.shape[-1:], eps=self.eps) * weight + bias


class EnsembleMLP(nn.Module):
    """``E`` independent MLPs with the same architecture, in one module.

    Hidden layers are ``linear -> (layer norm) -> activation``; the output layer is linear, then ``tanh`` when
    ``squash_output`` (as SB3's ``create_mlp``).

    :param n_members: number of networks E
    :param input_dim: input width
    :param output_dim: output width
    :param net_arch: hidden layer widths
    :param activation_fn: activation class, as in SB3
    :param layer_norm: normalise each hidden layer before its activation
    :param squash_output: apply ``tanh`` to the output
    :param weight_init: initialisation of the linear layers, one of :data:`WEIGHT_INITS`
    """

    def __init__(
        self,
        n_members: int,
        input_dim: int,
        output_dim: int,
        net_arch: list[int],
        activation_fn: type[nn.Module] = nn.ReLU,
        layer_norm: bool = False,
        squash_output: bool = False,
        weight_init: str = "default",
    ):
        super().__init__()
        self.n_members = n_members
        layers: list[nn.Module] = []
        widths = [input_dim, *net_arch]
        for width_in, width_out in zip(widths[:-1], widths[1:]):
            layers.append(EnsembleLinear(n_members, width_in, width_out, weight_init))
            if layer_norm:
                layers.append(EnsembleLayerNorm(n_members, width_out))
            # In place: the affine output is not needed by its own backward, so ReLU may overwrite it.
            layers.append(nn.ReLU(inplace=True) if activation_fn is nn.ReLU else activation_fn())
        layers.append(EnsembleLinear(n_members, widths[-1], output_dim, weight_init))
        if squash_output:
            layers.append(nn.Tanh())
        self.net = nn.Sequential(*layers)

    def forward(self, x: th.Tensor, members: th.Tensor | None = None) -> th.Tensor:
        """:param x: ``(B, input_dim)``, shared by all members
        :param members: indices of the members to evaluate (``None``: all)
        :return: ``(E, B, output_dim)``, one output per member evaluated"""
        for layer in self.net:
            x = layer(x, members) if isinstance(layer, EnsembleLinear | EnsembleLayerNorm) else layer(x)
        return x

    @property
    def linear_layers(self) -> list[EnsembleLinear]:
        return [m for m in self.net if isinstance(m, EnsembleLinear)]

    @th.no_grad()
    def load_member(self, index: int, mlp: nn.Sequential) -> None:
        """Copy the weights of a plain MLP (``nn.Linear`` layers, as SB3's ``create_mlp`` builds) into member ``index``.

        :param index: member to overwrite
        :param mlp: an MLP of the same architecture
        """
        linears = [m for m in mlp if isinstance(m, nn.Linear)]
        if len(linears) != len(self.linear_layers):
            raise ValueError(f"the MLP has {len(linears)} linear layers, the ensemble {len(self.linear_layers)}")
        for ens, lin in zip(self.linear_layers, linears):
            if lin.weight.shape != (ens.out_features, ens.in_features):
                raise ValueError(f"layer shape {tuple(lin.weight.shape)} != {(ens.out_features, ens.in_features)}")
            ens.weight[index].copy_(lin.weight.T)
            ens.bias[index, 0].copy_(lin.bias)
