"""Torch modules of the JMVAE baselines: encoders, decoders and the whole network.

Imported only by :mod:`multipred.baselines.jmvae` after torch has been found, so importing this
module requires torch.

Every affine layer is a :class:`Linear` that can write its weight gradient straight into a
persistent ``.grad`` buffer (``direct`` mode). Plain autograd allocates a fresh gradient tensor
for each weight at every step; at the paper's sizes that is three 43 MB buffers per step, and
on Linux each of them is a new ``mmap`` whose page faults cost more than the matrix product
that fills it. Direct mode computes exactly the same products (``grad_W = g.T @ x``,
``grad_b = sum(g)``) into buffers allocated once.

A large weight goes one step further (``fused`` mode, :meth:`JMVAENet.set_fused_adam`): its
Adam update is done inside the backward pass by the Numba kernel
:func:`multipred.baselines._adam_kernels.adam_rows`, which computes each row of the weight
gradient, the input gradient's share of the old weights, Adam's update of the row and its moment
estimates, and (for a first layer, whose next input is known) the next step's product, while the
row is in cache. The full-size gradient is never stored and the weights and moments are read and
written once a step: six passes over the three matrices instead of about ten. The update uses
the optimiser's own state tensors (``optimizer.state[weight]``, initialised as
``torch.optim.Adam(fused=True)`` does), so checkpoints, epoch snapshots and ``state_dict`` work
unchanged; the arithmetic is Adam's, and in float64 the parameters after a few steps equal the
unfused path's to about 1e-16. In float32 they differ by rounding, which Adam's normalised step
magnifies for gradients that are zero up to rounding (see docs/jmvae.md).
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from itertools import pairwise

import numba
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from multipred.baselines._adam_kernels import adam_rows
from multipred.pcn._kernels import rowdot

#: a fused layer's forward product uses rowdot up to this batch size, BLAS above it
ROWDOT_MAX_BATCH = 32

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
        if layer.fused is not None:
            return layer.fused.forward(x, weight, bias)
        return F.linear(x, weight, bias)

    @staticmethod
    def backward(ctx, g):
        (x,) = ctx.saved_tensors
        layer = ctx.layer
        if layer.fused is not None:
            gx = layer._fused_update(g, x, ctx.needs_input_grad[0])
        else:
            layer._accumulate(g, x)
            gx = g @ layer.weight if ctx.needs_input_grad[0] else None
        return gx, None, None, None


class Linear(nn.Linear):
    """``nn.Linear`` with an optional in-place gradient path (see the module docstring)."""

    def __init__(self, in_features: int, out_features: int, dtype=None):
        super().__init__(in_features, out_features, dtype=dtype)
        self.direct = False
        self.fused = None  # an _AdamInBackward while the weight is updated in the backward pass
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

    def _fused_update(self, g, x, need_gx):
        """Bias gradient as usual; weight gradient and Adam update block by block (see above)."""
        if not self._fresh:
            raise RuntimeError("a layer whose weight is updated in the backward pass was used "
                               "twice in one step; switch fused mode off for this network")
        torch.sum(g, 0, out=self.bias.grad)
        self._fresh = False
        return self.fused.update(self.weight, g, x, need_gx)


@contextmanager
def _numba_threads():
    """Run the block with as many Numba threads as torch may use (``JMVAE.n_threads``, which
    ``fit`` applies to torch), at most Numba's pool; yields that count, then restores Numba's."""
    n = max(1, min(torch.get_num_threads(), numba.config.NUMBA_NUM_THREADS))
    old = numba.get_num_threads()
    numba.set_num_threads(n)
    try:
        yield n
    finally:
        numba.set_num_threads(old)


class _AdamInBackward:
    """Adam's update of one weight matrix inside the backward pass (module docstring).

    ``opt`` is the ``torch.optim.Adam`` that holds the weight (its state is used and kept up to
    date, its hyperparameters are read at every step); the weight's ``.grad`` stays None, so
    ``opt.step()`` skips it.
    """

    def __init__(self, opt, group):
        self.opt = opt
        self.group = group
        self.next_x = None  # the input this layer will see in the next step, if known
        self._pre = None  # (weight version, next_x, next_x @ W_new.T) from the last update

    def expect(self, x) -> None:
        """Announce the next step's input: the update then also computes ``x @ W_new.T``."""
        self.next_x = x

    def forward(self, x, weight, bias):
        """``x @ W.T + b``: from the product made in the last update if it still holds, else
        with the small-batch kernel :func:`multipred.pcn._kernels.rowdot` (reads ``W`` once)."""
        pre, self._pre = self._pre, None
        if pre is not None and pre[1] is x and pre[0] == weight._version:
            return torch.add(pre[2], bias)
        if x.shape[0] > ROWDOT_MAX_BATCH:
            return F.linear(x, weight, bias)
        xa = np.ascontiguousarray(x.detach().numpy())
        out = np.empty((x.shape[0], weight.shape[0]), dtype=xa.dtype)
        with _numba_threads():
            rowdot(xa, weight.detach().numpy(), out)
        return torch.add(torch.from_numpy(out), bias)

    def state(self, weight):
        st = self.opt.state[weight]
        if not st:  # the lazy initialisation torch.optim.Adam(fused=True) does
            st["step"] = torch.zeros((), dtype=torch.float32, device=weight.device)
            st["exp_avg"] = torch.zeros_like(weight, memory_format=torch.preserve_format)
            st["exp_avg_sq"] = torch.zeros_like(weight, memory_format=torch.preserve_format)
        return st

    def update(self, weight, g, x, need_gx):
        """Adam step of ``weight`` from the output gradient ``g`` and the input ``x``.

        Returns the input gradient ``g @ W_old`` if ``need_gx``, else None.
        """
        group = self.group
        st = self.state(weight)
        step = st["step"]
        step += 1
        t = float(step)
        beta1, beta2 = group["betas"]
        W = weight.detach().numpy()
        dt = W.dtype.type
        n_out, n_in = W.shape
        nx, self.next_x, self._pre = self.next_x, None, None
        nxa = (np.empty((0, n_in), W.dtype) if nx is None
               else np.ascontiguousarray(nx.detach().numpy()))
        preT = np.empty((n_out, nxa.shape[0]), W.dtype)
        with _numba_threads() as parts:
            gx_parts = np.empty((parts if need_gx else 0, g.shape[0], n_in), W.dtype)
            adam_rows(W, st["exp_avg"].numpy(), st["exp_avg_sq"].numpy(),
                      np.ascontiguousarray(g.detach().numpy()),
                      np.ascontiguousarray(x.detach().numpy()),
                      dt(group["lr"] / (1.0 - beta1 ** t)), dt(beta1), dt(1.0 - beta1),
                      dt(beta2), dt(1.0 - beta2), dt(group["eps"]),
                      dt(1.0 / math.sqrt(1.0 - beta2 ** t)), gx_parts, nxa, preT, parts)
        if nx is not None:
            self._pre = (weight._version, nx, torch.from_numpy(np.ascontiguousarray(preT.T)))
        return torch.from_numpy(gx_parts.sum(0)) if need_gx else None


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
    """The whole JMVAE: joint encoder, subset encoders (``kind="kl"``), one decoder a modality.

    ``subsets`` lists the modality tuples that get an encoder of their own besides the joint
    one (default: one per modality for ``kind="kl"``, none for ``"zero"``). A one-modality
    encoder is ``unimodal[m]``; a larger subset's is ``subset_encoders["a+b"]``, with its own
    branches (no weights shared with any other encoder). They are built in the order given,
    after the joint encoder and before the decoders, so the default network's parameters, their
    names and their seeded initial values do not depend on this option.

    Decoders mirror the encoder branches: latent -> reversed hidden sizes -> input size, the last
    layer left linear (its output is the logit or the pre-activation mean, see the losses).
    """

    def __init__(self, kind: str, input_dims: dict[str, int], layers: dict[str, list[int]],
                 latent: int, activation: str, dtype=None, subsets=None):
        super().__init__()
        names = list(input_dims)
        self.names = names
        self.kind = kind
        self._linears = None
        if subsets is None:
            subsets = [(m,) for m in names] if kind == "kl" else []
        self.subsets = [tuple(s) for s in subsets]
        self.joint = Encoder(names, input_dims, layers, latent, activation, dtype=dtype)
        self.unimodal = nn.ModuleDict()
        self.subset_encoders = nn.ModuleDict()
        for s in self.subsets:
            enc = Encoder(list(s), input_dims, layers, latent, activation, dtype=dtype)
            if len(s) == 1:
                self.unimodal[s[0]] = enc
            else:
                self.subset_encoders["+".join(s)] = enc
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
            if not on:
                layer.fused = None
            for p in (layer.weight, layer.bias):
                if on and p.grad is None:
                    p.grad = torch.zeros_like(p)
                elif not on:
                    p.grad = None

    def set_fused_adam(self, opt, min_size: int | None) -> list:
        """Update every weight with at least ``min_size`` entries inside the backward pass.

        ``opt`` must be the ``torch.optim.Adam`` over this network's parameters, in direct
        mode, with plain Adam settings (no weight decay, AMSGrad, maximize or differentiable
        mode) and a float learning rate; otherwise, or with ``min_size=None``, every layer goes
        back to the ordinary path. Returns the layers that were switched to fused mode.
        """
        fused = []
        group = None if opt is None else _plain_adam_group(opt)
        for layer in self.linears():
            on = (group is not None and min_size is not None and layer.direct
                  and layer.weight.numel() >= min_size and layer.weight.is_contiguous())
            layer.fused = _AdamInBackward(opt, group) if on else None
            if on:
                layer.weight.grad = None
                fused.append(layer)
            elif layer.direct and layer.weight.grad is None:
                layer.weight.grad = torch.zeros_like(layer.weight)
        return fused

    def expect_inputs(self, xs: dict) -> None:
        """Announce the next step's inputs (tensors by modality) to the fused first layers.

        Their update in this step's backward pass then also computes the next step's product
        with the new weights while each block is in cache; the next forward uses it if it is
        given the very same tensor and the weights have not been changed since.
        """
        for enc in self.encoders():
            for m, branch in enc.branches.items():
                first = branch.layers[0]
                if first.fused is not None and m in xs:
                    first.fused.expect(xs[m])

    def encoders(self) -> list:
        """The joint encoder, then every subset encoder in the order of ``subsets``."""
        return [self.joint, *(self.encoder(s) for s in self.subsets)]

    def encoder(self, subset):
        """The encoder of exactly the modalities ``subset`` (a tuple in model order), or None.

        A subset listed in ``subsets`` gets its own encoder (with one modality in all, the
        default JMVAE-kl has a unimodal encoder besides the joint one); the full set otherwise
        gets the joint encoder.
        """
        subset = tuple(subset)
        if subset in self.subsets:
            return (self.unimodal[subset[0]] if len(subset) == 1
                    else self.subset_encoders["+".join(subset)])
        return self.joint if subset == tuple(self.names) else None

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


def _plain_adam_group(opt):
    """The single parameter group of ``opt`` if it is plain Adam; None otherwise."""
    if not isinstance(opt, torch.optim.Adam) or len(opt.param_groups) != 1:
        return None
    group = opt.param_groups[0]
    plain = (not group["amsgrad"] and group["weight_decay"] == 0 and not group["maximize"]
             and not group["differentiable"] and not group.get("decoupled_weight_decay", False)
             and not torch.is_tensor(group["lr"]))
    return group if plain else None
