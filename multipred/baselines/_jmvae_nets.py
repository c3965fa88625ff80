"""Torch modules of the JMVAE baselines: encoders, decoders and the whole network.

Imported only by :mod:`multipred.baselines.jmvae` after torch has been found, so importing this
module requires torch.

Every affine layer is a :class:`Linear` that can write its weight gradient straight into a
persistent ``.grad`` buffer (``direct`` mode). Plain autograd allocates a fresh gradient tensor
for each weight at every step; at the paper's sizes that is three 43 MB buffers per step, and
on Linux each of them is a new ``mmap`` whose page faults cost more than the matrix product
that fills it. Direct mode computes exactly the same products (``grad_W = g.T @ x``,
``grad_b = sum(g)``) into buffers allocated once.
"""

from __future__ import annotations

from itertools import pairwise

import torch
import torch.nn.functional as F
from torch import nn

ACTIVATIONS = ("relu", "leaky_relu")
LEAK = 0.2  # slope of leaky ReLU, the value MultiPredNet uses


def activate(x, name: str):
    """Apply the hidden-layer activation ``name`` ("relu" or "leaky_relu", slope 0.2)."""
    if name == "relu":
        return F.relu(x)
    return F.leaky_relu(x, LEAK)


class _DirectLinearFn(torch.autograd.Function):
    """``x @ W.T + b`` whose backward accumulates ``dW`` and ``db`` into the layer's buffers."""

    @staticmethod
    def forward(ctx, x, weight, bias, layer):
        ctx.save_for_backward(x)
        ctx.layer = layer
        return F.linear(x, weight, bias)

    @staticmethod
    def backward(ctx, g):
        (x,) = ctx.saved_tensors
        layer = ctx.layer
        layer._accumulate(g, x)
        gx = g @ layer.weight if ctx.needs_input_grad[0] else None
        return gx, None, None, None


class Linear(nn.Linear):
    """``nn.Linear`` with an optional in-place gradient path (see the module docstring)."""

    def __init__(self, in_features: int, out_features: int, dtype=None):
        super().__init__(in_features, out_features, dtype=dtype)
        self.direct = False
        self._fresh = True

    def forward(self, x):
        if self.direct and torch.is_grad_enabled():
            return _DirectLinearFn.apply(x, self.weight, self.bias, self)
        return F.linear(x, self.weight, self.bias)

    def _accumulate(self, g, x):
        w, b = self.weight.grad, self.bias.grad
        if self._fresh:  # first use in this step: overwrite, no separate zeroing pass
            torch.mm(g.t(), x, out=w)
            torch.sum(g, 0, out=b)
            self._fresh = False
        else:
            w.addmm_(g.t(), x)
            b.add_(g.sum(0))


class MLP(nn.Module):
    """A stack of :class:`Linear` layers; ``act_last`` says whether the top layer is activated."""

    def __init__(self, sizes: list[int], activation: str, act_last: bool, dtype=None):
        super().__init__()
        self.layers = nn.ModuleList(Linear(a, b, dtype=dtype) for a, b in pairwise(sizes))
        self.activation = activation
        self.act_last = act_last

    def forward(self, x):
        last = len(self.layers) - 1
        for i, layer in enumerate(self.layers):
            x = layer(x)
            if i < last or self.act_last:
                x = activate(x, self.activation)
        return x


class Encoder(nn.Module):
    """One branch per modality (input -> hidden sizes), tops concatenated into a Gaussian head.

    ``forward(xs)`` takes a list of tensors in the order of ``names`` and returns the posterior
    mean and log-variance, each ``(batch, latent)``.
    """

    def __init__(self, names: list[str], input_dims: dict[str, int],
                 layers: dict[str, list[int]], latent: int, activation: str, dtype=None):
        super().__init__()
        self.names = list(names)
        self.branches = nn.ModuleDict(
            {m: MLP([input_dims[m], *layers[m]], activation, act_last=True, dtype=dtype)
             for m in self.names})
        top = sum(layers[m][-1] for m in self.names)
        self.head = Linear(top, 2 * latent, dtype=dtype)
        self.latent = latent

    def forward(self, xs):
        tops = [self.branches[m](x) for m, x in zip(self.names, xs)]
        h = tops[0] if len(tops) == 1 else torch.cat(tops, dim=1)
        out = self.head(h)
        return out[:, :self.latent], out[:, self.latent:]


class JMVAENet(nn.Module):
    """The whole JMVAE: joint encoder, unimodal encoders (``kind="kl"``), one decoder a modality.

    Decoders mirror the encoder branches: latent -> reversed hidden sizes -> input size, the last
    layer left linear (its output is the logit or the pre-activation mean, see the losses).
    """

    def __init__(self, kind: str, input_dims: dict[str, int], layers: dict[str, list[int]],
                 latent: int, activation: str, dtype=None):
        super().__init__()
        names = list(input_dims)
        self.names = names
        self.kind = kind
        self._linears = None
        self.joint = Encoder(names, input_dims, layers, latent, activation, dtype=dtype)
        self.unimodal = nn.ModuleDict()
        if kind == "kl":
            for m in names:
                self.unimodal[m] = Encoder([m], input_dims, layers, latent, activation,
                                           dtype=dtype)
        self.decoders = nn.ModuleDict(
            {m: MLP([latent, *reversed(layers[m]), input_dims[m]], activation, act_last=False,
                    dtype=dtype) for m in names})

    def linears(self):
        """Every :class:`Linear` of the network (the list is built once)."""
        if self._linears is None:
            self._linears = [mod for mod in self.modules() if isinstance(mod, Linear)]
        return self._linears

    def set_direct(self, on: bool) -> None:
        """Switch the in-place gradient path on (allocating the buffers) or off (freeing them)."""
        for layer in self.linears():
            layer.direct = on
            for p in (layer.weight, layer.bias):
                if on and p.grad is None:
                    p.grad = torch.zeros_like(p)
                elif not on:
                    p.grad = None

    def begin_step(self) -> None:
        """Mark every gradient buffer as stale; the next backward overwrites it."""
        for layer in self.linears():
            layer._fresh = True

    def check_step(self) -> None:
        """After a direct-mode backward: every layer must have written its gradient."""
        stale = [layer for layer in self.linears() if layer._fresh]
        if stale:
            raise RuntimeError(f"{len(stale)} layer(s) received no gradient in this step")

    def decode(self, z):
        """Decoder outputs (logits / pre-activation means) for every modality."""
        return {m: self.decoders[m](z) for m in self.names}
