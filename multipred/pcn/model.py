"""MultiPredNet: the multimodal predictive-coding network of Pearson et al. (2021).

One module per sensory modality (a stack of layers, input side first) and one shared latent
layer that predicts the top layer of every module. Row-vector convention: a layer's causes ``c``
are ``(batch, n_l)``, its weights ``W`` are ``(n_l, n_below)`` and it predicts the layer below as
``f(c @ W)``. Energies are plain sums of squared errors; every gradient carries the factor 2.
See ``docs/pcn.md`` for the equations as implemented.
"""

from __future__ import annotations

import copy
import logging
import numbers
from collections.abc import Mapping

import numpy as np

from multipred._progress import progress as _progress_bar
from multipred._validation import (
    check_array,
    check_data,
    check_positive_float,
    check_positive_int,
    n_samples,
)
from multipred.pcn import _memory
from multipred.pcn._ops import BACKENDS, get_ops, numba_threads
from multipred.pcn.engine import DEFAULT_TOL, REFERENCE_TOL, Engine, State, criteria  # noqa: F401

log = logging.getLogger(__name__)

#: the authors' learning rates (docs/protocol.md, "The network as the authors ran it"); other modality names get the visual ones
PAPER_CAUSE_LR = {"visual": 4e-4, "tactile": 4e-3, "latent": 4e-4}
PAPER_WEIGHT_LR = {"visual": 1e-4, "tactile": 1e-3, "latent": 1e-4}
DEFAULT_CAUSE_LR = 4e-4
DEFAULT_WEIGHT_LR = 1e-4

ACTIVATIONS = ("leaky_relu", "relu")


class TrainingDivergedError(ValueError):
    """The energy became non-finite during :meth:`MultiPredNet.fit`; lower a learning rate."""


class MultiPredNet:
    """Multimodal predictive-coding network (MultiPredNet) with Hebbian-like local learning.

    Parameters
    ----------
    modalities : dict
        Modality name -> list of layer sizes, input side first, e.g.
        ``{"visual": [1000, 300], "tactile": [50, 20]}``. Any number of modalities; the name
        ``"latent"`` is reserved.
    latent : int
        Size of the shared latent ("multisensory") layer.
    cause_lr, weight_lr : float or dict, optional
        Learning rates of the causes and of the weights: one float for everything, or a dict
        with a key for every modality and ``"latent"``. Default: the authors' values (visual
        4e-4 / 1e-4, tactile 4e-3 / 1e-3, latent 4e-4 / 1e-4; any other modality name gets the
        visual values).
    cause_init : float
        Constant every cause starts from (training and inference).
    activation : {"leaky_relu", "relu"}
        ``f`` of every prediction. The authors' code uses leaky ReLU, the paper's text ReLU.
    leak : float
        Negative slope of the leaky ReLU, in [0, 1) (ignored for ``"relu"``).
    dtype : {"float32", "float64"}
        Floating-point type of weights, causes and computations.
    seed : int, numpy.random.Generator or None
        Seeds the weight initialisation and the per-epoch shuffles; the same seed gives the
        same model. ``random_state`` is accepted as an alias.
    backend : {"auto", "numba", "numpy"}
        ``"numba"`` runs the Numba kernels (BLAS for large batches), ``"numpy"`` the plain NumPy
        twin; ``"auto"`` picks Numba unless its JIT is disabled (``NUMBA_DISABLE_JIT=1``).
    n_threads : int, optional
        Numba threads for the large kernels (default: Numba's setting, all cores). Use 1 on a
        machine whose cores are busy with other work: a parallel kernel waits for its slowest
        thread.

    Attributes
    ----------
    weights : dict
        Modality -> list of ``(n_l, n_{l-1})`` arrays; ``l = 0`` predicts the input.
    latent_weights : dict
        Modality -> ``(latent, n_top)`` array.
    input_dims_ : dict
        Modality -> input width, set by :meth:`initialize` / :meth:`fit`.
    history_ : list of dict
        One entry per training epoch: ``{"epoch", "energy", "mse"}`` (see :meth:`fit`).
    n_iter_ : ndarray
        Inference iterations each sample used in the last :meth:`transform`.
    """

    def __init__(self, modalities, latent=100, cause_lr=None, weight_lr=None, cause_init=0.1,
                 activation="leaky_relu", leak=0.2, dtype="float32", seed=0, backend="auto",
                 n_threads=None, random_state=None):
        if random_state is not None:
            seed = random_state
        self.modalities = _check_modalities(modalities)
        self.latent = check_positive_int(latent, "latent")
        self.cause_lr = cause_lr
        self.weight_lr = weight_lr
        self._cause_lr = _resolve_rates(cause_lr, self.modalities, PAPER_CAUSE_LR,
                                        DEFAULT_CAUSE_LR, "cause_lr")
        self._weight_lr = _resolve_rates(weight_lr, self.modalities, PAPER_WEIGHT_LR,
                                         DEFAULT_WEIGHT_LR, "weight_lr")
        if isinstance(cause_init, bool) or not isinstance(cause_init, numbers.Real) \
                or not np.isfinite(cause_init):
            raise ValueError(f"cause_init must be a finite number, got {cause_init!r}")
        self.cause_init = float(cause_init)
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {ACTIVATIONS}, got {activation!r}")
        self.activation = activation
        leak = check_positive_float(leak, "leak", allow_zero=True)
        if leak >= 1:
            raise ValueError(f"leak must be in [0, 1), got {leak!r}")
        self.leak = leak
        try:
            dt = np.dtype(dtype)
        except TypeError as exc:
            raise ValueError(f"dtype must be 'float32' or 'float64', got {dtype!r}") from exc
        if dt not in (np.float32, np.float64):
            raise ValueError(f"dtype must be 'float32' or 'float64', got {dtype!r}")
        self.dtype = dt.name
        self._dtype = dt
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        self.backend = backend
        self.n_threads = None if n_threads is None else check_positive_int(n_threads,
                                                                            "n_threads")
        if seed is not None and not isinstance(seed, np.random.Generator):
            seed = check_positive_int(seed, "seed", minimum=0)
        self.seed = seed
        self._rng = np.random.default_rng(seed)
        self.weights = None
        self.latent_weights = None
        self.input_dims_ = None
        self.history_ = []
        self.n_iter_ = None
        self._train = None  # per-sample training causes (a State over the training set)
        self.amortiser_ = None  # set by fit_amortiser

    # ------------------------------------------------------------------ configuration
    @property
    def _slope(self):
        return 0.0 if self.activation == "relu" else self.leak

    def get_params(self) -> dict:
        """The constructor keywords as a JSON-serialisable dict (``seed`` only if an int)."""
        return {"modalities": {m: list(s) for m, s in self.modalities.items()},
                "latent": self.latent, "cause_lr": dict(self._cause_lr),
                "weight_lr": dict(self._weight_lr), "cause_init": self.cause_init,
                "activation": self.activation, "leak": self.leak, "dtype": self.dtype,
                "seed": self.seed if isinstance(self.seed, int) else None,
                "backend": self.backend, "n_threads": self.n_threads}

    def __repr__(self):
        mods = ", ".join(f"{m}: {s}" for m, s in self.modalities.items())
        return f"MultiPredNet({{{mods}}}, latent={self.latent}, dtype={self.dtype})"

    @property
    def is_initialized(self) -> bool:
        """True once weights exist (after :meth:`initialize`, :meth:`fit` or :meth:`load`)."""
        return self.weights is not None

    # ------------------------------------------------------------------ weights
    def initialize(self, input_dims):
        """Draw Glorot-uniform weights for the given input widths and forget any training.

        ``W ~ U(-r, r)``, ``r = sqrt(6 / (n_l + n_{l-1}))``; drawn in float64 from the model's
        generator (modalities in order, layers input side first, then the latent matrices) and
        cast to ``dtype``. An integer seed restarts the generator, so every ``initialize``
        of a model gives the same weights.

        Parameters
        ----------
        input_dims : dict
            Modality name -> number of input features; every modality must be given.

        Returns
        -------
        self
        """
        if not isinstance(input_dims, Mapping):
            raise TypeError(f"input_dims must be a dict modality -> int, got "
                             f"{type(input_dims).__name__}")
        unknown = [k for k in input_dims if k not in self.modalities]
        missing = [k for k in self.modalities if k not in input_dims]
        if unknown or missing:
            raise ValueError(f"input_dims must name exactly the modalities "
                             f"{list(self.modalities)}; unknown {unknown}, missing {missing}")
        dims = {m: check_positive_int(input_dims[m], f"input_dims[{m!r}]")
                for m in self.modalities}
        if not isinstance(self.seed, np.random.Generator):  # same seed, same start
            self._rng = np.random.default_rng(self.seed)
        rng = self._rng
        weights = {}
        for m, sizes in self.modalities.items():
            below = [dims[m]] + list(sizes[:-1])
            weights[m] = [_memory.copy(_glorot(rng, n, nb), self._dtype)
                          for n, nb in zip(sizes, below)]
        latent_w = {m: _memory.copy(_glorot(rng, self.latent, s[-1]), self._dtype)
                    for m, s in self.modalities.items()}
        self.weights = weights
        self.latent_weights = latent_w
        self.input_dims_ = dims
        self.history_ = []
        self._train = None
        self.amortiser_ = None
        return self

    def _checked_weights(self):
        """Validate (possibly user-replaced) weights; return contiguous arrays of our dtype."""
        if not self.is_initialized:
            raise ValueError("this MultiPredNet is not fitted yet: call fit() (or initialize())"
                             " before transform() or reconstruct()")
        for m, sizes in self.modalities.items():
            ws = self.weights.get(m) if isinstance(self.weights, Mapping) else None
            if ws is None or len(ws) != len(sizes):
                raise ValueError(f"weights[{m!r}] must be a list of {len(sizes)} arrays")
            below = [self.input_dims_[m]] + list(sizes[:-1])
            for i, (n, nb) in enumerate(zip(sizes, below)):
                ws[i] = self._fix_weight(ws[i], (n, nb), f"weights[{m!r}][{i}]")
            self.latent_weights[m] = self._fix_weight(
                self.latent_weights.get(m), (self.latent, sizes[-1]), f"latent_weights[{m!r}]")

    def _fix_weight(self, W, shape, name):
        if W is None:
            raise ValueError(f"{name} is missing")
        W = check_array(W, name, ndim=2)
        if W.shape != shape:
            raise ValueError(f"{name} must have shape {shape}, got {W.shape}")
        if W.dtype != self._dtype or not W.flags.c_contiguous or not W.flags.writeable:
            W = _memory.copy(W, self._dtype)
        return W

    # ------------------------------------------------------------------ training
    def fit(self, data, epochs=200, batch_size=10, inference_steps=20, shuffle=True,
            progress=True, reset_causes=False):
        """Train on ``data`` following the authors' procedure; continue if already trained.

        For each minibatch: ``inference_steps`` synchronous cause updates (all gradients first,
        then every layer moves), then one weight update from each layer's own bottom-up error.
        Every training sample keeps its own causes for the whole training set, warm-started
        from epoch to epoch (and from one ``fit`` call to the next when the number of samples is
        unchanged and ``reset_causes`` is false). With ``shuffle`` the minibatches are drawn from
        a fresh permutation every epoch; each sample still keeps its own causes.

        Parameters
        ----------
        data : dict
            Modality -> ``(n, d_m)`` array; every modality is required.
        epochs : int
            Passes over the data.
        batch_size : int
            Samples per minibatch (the last one may be smaller).
        inference_steps : int
            Cause updates per minibatch.
        shuffle : bool
            Reshuffle the minibatch composition every epoch.
        progress : bool
            Show a progress bar (also off when ``MULTIPRED_NO_PROGRESS`` is set).
        reset_causes : bool
            Restart the training causes at ``cause_init`` even if they could be continued.

        Returns
        -------
        self

        Notes
        -----
        ``history_`` gets one dict per epoch: ``"epoch"`` (counting over all ``fit`` calls),
        ``"energy"`` (mean over samples of the total sum of squared errors, measured just before
        each weight update) and ``"mse"`` (modality -> per-layer mean squared errors, module
        layers input side first then latent -> top).

        Raises
        ------
        TrainingDivergedError
            The energy became non-finite; the model is restored to its state before that epoch
            and the message names the modality and the learning rate to lower.
        """
        epochs = check_positive_int(epochs, "epochs")
        batch_size = check_positive_int(batch_size, "batch_size")
        inference_steps = check_positive_int(inference_steps, "inference_steps")
        if self.is_initialized:
            X = check_data(data, known=self.input_dims_, required=True, dtype=self._dtype)
        else:
            X = check_data(data, known={m: None for m in self.modalities}, required=True,
                           dtype=self._dtype)
            self.initialize({m: a.shape[1] for m, a in X.items()})
        X = {m: np.ascontiguousarray(a) for m, a in X.items()}
        self._checked_weights()
        n = n_samples(X)
        engine = Engine(self)
        if self._train is None or reset_causes or self._train.z.shape[0] != n:
            if self._train is not None and not reset_causes:
                log.info("fit: %d samples instead of %d; training causes restart at %g",
                         n, self._train.z.shape[0], self.cause_init)
            self._train = engine.new_state(n)
        B = min(batch_size, n)
        bar = _progress_bar(range(epochs), enable=progress, desc="MultiPredNet fit",
                            unit="epoch")
        with numba_threads(self.n_threads):
            self._fit_epochs(bar, engine, X, n, B, inference_steps, shuffle)
        return self

    def _fit_epochs(self, bar, engine, X, n, B, inference_steps, shuffle):
        for _ in bar:
            snapshot = self._snapshot()
            order = self._rng.permutation(n) if shuffle else np.arange(n)
            sums = {m: np.zeros(len(s) + 1) for m, s in self.modalities.items()}
            st_next = None
            with np.errstate(over="ignore", invalid="ignore"):
                for b0 in range(0, n, B):
                    idx = order[b0:b0 + B]
                    ws = engine.workspace(idx.shape[0])
                    st = self._train.take(idx) if st_next is None else st_next
                    x = {m: _memory.take_rows(X[m], idx) for m in self.modalities}
                    engine.train_minibatch(st, x, ws, inference_steps)
                    self._check_finite(ws, snapshot)
                    for m in self.modalities:
                        for i, sse in enumerate(ws.sse[m]):
                            sums[m][i] += sse.sum()
                        sums[m][-1] += ws.ssez[m].sum()
                    self._train.put(idx, st)
                    # the next minibatch's causes, so that the weight update can also compute
                    # their first predictions while the weights are in cache
                    nxt = order[b0 + B:b0 + 2 * B]
                    st_next = self._train.take(nxt) if nxt.shape[0] else None
                    engine.weight_update(st, ws, st_next)
            self._check_weights_finite(snapshot)
            self._record_epoch(sums, n)
            if hasattr(bar, "set_postfix"):
                bar.set_postfix(energy=f"{self.history_[-1]['energy']:.4g}")

    def _record_epoch(self, sums, n):
        mse = {}
        total = 0.0
        for m, sizes in self.modalities.items():
            widths = [self.input_dims_[m]] + list(sizes)
            mse[m] = [float(s / (n * w)) for s, w in zip(sums[m], widths)]
            total += float(sums[m].sum())
        self.history_.append({"epoch": len(self.history_) + 1, "energy": total / n, "mse": mse})
        log.debug("epoch %d: energy %.6g", len(self.history_), total / n)

    def _snapshot(self):
        return ({m: [W.copy() for W in Ws] for m, Ws in self.weights.items()},
                {m: W.copy() for m, W in self.latent_weights.items()},
                self._train.copy(),
                copy.deepcopy(self._rng.bit_generator.state), len(self.history_))

    def _restore(self, snapshot):
        weights, latent_w, train, rng_state, n_hist = snapshot
        for m in self.modalities:  # write back in place: keeps the transposed copies' owners
            for W, W0 in zip(self.weights[m], weights[m]):
                W[...] = W0
            self.latent_weights[m][...] = latent_w[m]
        self._train = train
        self._rng.bit_generator.state = rng_state
        del self.history_[n_hist:]

    def _diverged(self, snapshot, m, where):
        self._restore(snapshot)
        epoch = len(self.history_) + 1
        if where == "latent":
            rates = (f"cause_lr['latent'] (now {self._cause_lr['latent']:g}), "
                     f"weight_lr['latent'] (now {self._weight_lr['latent']:g}) or "
                     f"cause_lr[{m!r}] (now {self._cause_lr[m]:g})")
            what = f"the latent -> {m!r} prediction error"
        else:
            rates = (f"cause_lr[{m!r}] (now {self._cause_lr[m]:g}) or "
                     f"weight_lr[{m!r}] (now {self._weight_lr[m]:g})")
            what = f"the energy of modality {m!r} ({where})"
        raise TrainingDivergedError(
            f"training diverged in epoch {epoch}: {what} became non-finite; lower {rates}. "
            f"The model was restored to its state before epoch {epoch}.")

    def _check_finite(self, ws, snapshot):
        for m in self.modalities:
            for i, sse in enumerate(ws.sse[m]):
                if not np.all(np.isfinite(sse)):
                    self._diverged(snapshot, m, f"layer {i}")
        for m in self.modalities:
            if not np.all(np.isfinite(ws.ssez[m])):
                self._diverged(snapshot, m, "latent")

    def _check_weights_finite(self, snapshot):
        for m in self.modalities:
            for i, W in enumerate(self.weights[m]):
                if not np.isfinite(W).all():
                    self._diverged(snapshot, m, f"weights of layer {i}")
            if not np.isfinite(self.latent_weights[m]).all():
                self._diverged(snapshot, m, "latent")

    # ------------------------------------------------------------------ inference
    def _prepare(self, data, name="data"):
        self._checked_weights()
        X = check_data(data, known=self.input_dims_, dtype=self._dtype, name=name)
        n = n_samples(X)
        present = list(X)
        full = {}
        for m in self.modalities:
            if m in X:
                full[m] = np.ascontiguousarray(X[m])
            else:  # drop-out: zero input, no say in the latent gradient
                full[m] = np.zeros((n, self.input_dims_[m]), self._dtype)
        return full, present, n

    def infer(self, data, max_iter=500, tol="reference", batch_size=256, init=None):
        """Run test-time inference and return every layer's causes.

        Weights are frozen; every sample's causes start at ``cause_init`` (or at ``init``) and
        follow the same synchronous updates as in training, up to ``batch_size`` samples at
        once, each stopping once it meets the criteria. A missing modality gets zero input; its
        own layers still update but its latent -> top error is left out of the latent
        gradient. See :meth:`transform`.

        Parameters
        ----------
        data, max_iter, tol, batch_size
            As for :meth:`transform`.
        init : dict, optional
            Starting causes instead of ``cause_init``, shaped like this method's output:
            ``"latent"`` ``(n, latent)`` (required) and ``"causes"`` (optional; modality ->
            list of ``(n, n_l)``, input side first; without it the module causes start at
            ``cause_init``). Finite values only; the arrays are not modified.

        Returns
        -------
        dict
            ``"latent"``: ``(n, latent)``; ``"causes"``: modality -> list of ``(n, n_l)``;
            ``"n_iter"``: ``(n,)`` updates each sample made; ``"converged"``: ``(n,)`` bool.
        """
        max_iter = check_positive_int(max_iter, "max_iter")
        batch_size = check_positive_int(batch_size, "batch_size")
        X, present, n = self._prepare(data)
        engine = Engine(self)
        crit = criteria(self, tol)
        start = None if init is None else engine.state_from(init, n)
        with numba_threads(self.n_threads):
            out, n_iter, conv = engine.infer(X, present, max_iter, crit, batch_size, start)
        if not np.all(np.isfinite(out.z)):
            raise ValueError("inference diverged (non-finite causes); lower cause_lr "
                             f"(now {self._cause_lr})")
        self.n_iter_ = n_iter
        return {"latent": out.z, "causes": out.c, "n_iter": n_iter, "converged": conv}

    def infer_many(self, datasets, max_iter=500, tol="reference", batch_size=256):
        """:meth:`infer` of several data dicts (e.g. every test set under every drop-out
        condition) in one run of the engine.

        The rows of all dicts form one queue; up to ``batch_size`` of them are in flight, each
        with its own drop-out mask, and a row that stops hands its place to the next one, so
        large matrix products stay efficient until the queue runs dry. Every row follows the
        same trajectory as in a separate :meth:`infer` call (rows never interact); only the
        floating-point rounding of the batched matrix products can differ.

        Parameters
        ----------
        datasets : list of dict
            Each a modality dict as for :meth:`transform` (any non-empty subset of the
            modalities; sample counts may differ between dicts).
        max_iter, tol, batch_size
            As for :meth:`transform`.

        Returns
        -------
        list of dict
            One :meth:`infer` result per entry of ``datasets``, in order.
        """
        max_iter = check_positive_int(max_iter, "max_iter")
        batch_size = check_positive_int(batch_size, "batch_size")
        if isinstance(datasets, Mapping) or not hasattr(datasets, "__len__") or not datasets:
            raise ValueError("datasets must be a non-empty list of modality dicts")
        crit = criteria(self, tol)
        prepared = [self._prepare(d, name=f"datasets[{i}]") for i, d in enumerate(datasets)]
        X = {m: np.concatenate([p[0][m] for p in prepared]) for m in self.modalities}
        present = {m: np.concatenate([np.full(p[2], m in p[1]) for p in prepared])
                   for m in self.modalities}
        engine = Engine(self)
        with numba_threads(self.n_threads):
            out, n_iter, conv = engine.infer(X, present, max_iter, crit, batch_size)
        if not np.all(np.isfinite(out.z)):
            raise ValueError("inference diverged (non-finite causes); lower cause_lr "
                             f"(now {self._cause_lr})")
        results, r0 = [], 0
        for p in prepared:
            sl = slice(r0, r0 + p[2])
            r0 += p[2]
            results.append({"latent": out.z[sl], "causes": {m: [c[sl] for c in cs]
                                                            for m, cs in out.c.items()},
                            "n_iter": n_iter[sl], "converged": conv[sl]})
        self.n_iter_ = n_iter
        return results

    def transform(self, data, max_iter=500, tol="reference", batch_size=256,
                  return_info=False, init=None):
        """Infer the joint latent representation of each sample.

        Parameters
        ----------
        data : dict
            Modality -> ``(n, d_m)``; any non-empty subset of the modalities (drop-out).
        max_iter : int
            Maximum number of cause updates per sample.
        tol : "reference", float or dict
            Early stopping on per-sample MEAN squared errors, checked on the errors computed at
            each iteration (before that iteration's update, as the authors did). ``"reference"``:
            the authors' per-layer criteria (visual 1e-3, 1e-3; tactile 1e-4, 2e-3; latent ->
            visual 1e-3, latent -> tactile 3e-3; 1e-3 for layers they give none for). A float:
            one criterion for every layer. ``0``: no early stopping (``max_iter`` updates).
            A dict: modality -> criteria for its layers (input side first) then latent -> top.
            A missing modality's own layers are exempt; its latent -> top error still counts.
        batch_size : int
            Samples inferred together (memory stays bounded for large ``n``).
        return_info : bool
            Also return ``{"n_iter", "converged"}`` per sample.
        init : dict, optional
            Starting causes instead of ``cause_init`` (see :meth:`infer`).

        Returns
        -------
        Z : ndarray, ``(n, latent)``
        info : dict, only with ``return_info``
        """
        res = self.infer(data, max_iter=max_iter, tol=tol, batch_size=batch_size, init=init)
        if return_info:
            return res["latent"], {"n_iter": res["n_iter"], "converged": res["converged"]}
        return res["latent"]

    def decode(self, Z, linear=False):
        """Predict every modality's input from latent causes ``Z`` ``(n, latent)``.

        ``linear=False``: the network's generative path ``f(...f(f(Z Wz) W_{L-1})... W_0)``;
        ``linear=True``: the authors' linear chain ``Z Wz W_{L-1} ... W_0`` (no activation).
        """
        self._checked_weights()
        Z = check_array(Z, "Z", ndim=2, n_features=self.latent, dtype=self._dtype)
        slope = self._slope
        ops = get_ops(self.backend)  # Numba: the same bits with any number of threads
        out = {}
        with numba_threads(self.n_threads):
            for m in self.modalities:
                h = ops.product(Z, self.latent_weights[m])
                if not linear:
                    h = np.where(h > 0, h, slope * h)
                for W in reversed(self.weights[m]):
                    h = ops.product(h, W)
                    if not linear:
                        h = np.where(h > 0, h, slope * h)
                out[m] = h.astype(self._dtype, copy=False)
        return out

    def reconstruct(self, data, linear=False, max_iter=500, tol="reference", batch_size=256):
        """Rebuild EVERY modality from the latent inferred from ``data`` (any subset).

        Parameters
        ----------
        data : dict
            The available modalities (drop-out: leave the others out).
        linear : bool
            ``False`` (default): the network's own generative path through the activations;
            ``True``: the authors' linear chain ``z Wz_m W_{m,L-1} ... W_{m,0}``.
        max_iter, tol, batch_size
            As for :meth:`transform`.

        Returns
        -------
        dict
            Modality -> ``(n, d_m)`` reconstruction, for every modality of the model.
        """
        Z = self.transform(data, max_iter=max_iter, tol=tol, batch_size=batch_size)
        return self.decode(Z, linear=linear)

    def energy(self, data, causes=None):
        """Total energy (sum of squared errors) of ``data`` under given or cause_init causes.

        ``causes`` is a dict like :meth:`infer` returns (``"causes"``, ``"latent"``). Mainly
        for checks: the cause gradients of :meth:`fit` are the derivatives of this energy.
        """
        X, _present, n = self._prepare(data)
        engine = Engine(self, backend="numpy")
        if causes is None:
            st = engine.new_state(n)
        else:
            st = State({m: [np.asarray(c, self._dtype) for c in causes["causes"][m]]
                         for m in self.modalities}, np.asarray(causes["latent"], self._dtype))
        ws = engine.workspace(n)
        engine.errors(st, X, ws, False)
        total = 0.0
        for m in self.modalities:
            total += sum(float(s.sum()) for s in ws.sse[m]) + float(ws.ssez[m].sum())
        return total

    # ------------------------------------------------------------------ amortised guess
    def fit_amortiser(self, data, subsets=None, n_components=64, max_iter=500, tol="reference",
                      batch_size=256):
        """Fit a linear bottom-up first guess of every layer's causes (``amortiser_``).

        After training: for each subset of modalities (default: every non-empty subset) the
        causes :meth:`infer` converges to on ``data`` under that drop-out condition are
        regressed (ridge, penalty by generalised cross-validation) on the inputs' first
        ``n_components`` principal components. :class:`multipred.online.OnlineLocaliser` starts
        inference from this guess; it is saved with the model. Training the model further
        makes it stale: fit it again. See :mod:`multipred.pcn.amortiser`.

        Parameters
        ----------
        data : dict
            Modality -> ``(n, d_m)`` preprocessed inputs with every modality (e.g. the
            training set).
        subsets : list of list of str, optional
        n_components : int
        max_iter, tol, batch_size
            Inference settings of the target causes, as for :meth:`infer`.

        Returns
        -------
        self
        """
        from multipred.pcn.amortiser import Amortiser

        n_components = check_positive_int(n_components, "n_components")
        self._checked_weights()
        X = check_data(data, known=self.input_dims_, required=True, dtype=self._dtype)
        self.amortiser_ = Amortiser.fit(self, X, subsets=subsets, n_components=n_components,
                                        max_iter=max_iter, tol=tol, batch_size=batch_size)
        return self

    # ------------------------------------------------------------------ files
    def save(self, path, include_training_state=True):
        """Write the model to an ``.npz`` file (atomic, no pickle); see ``docs/pcn.md``."""
        from multipred.pcn.io import save_model
        return save_model(self, path, include_training_state=include_training_state)

    @classmethod
    def load(cls, path):
        """Read a model written by :meth:`save`; every field is checked."""
        from multipred.pcn.io import load_model
        return load_model(path)


def _glorot(rng, fan_in, fan_out):
    r = np.sqrt(6.0 / (fan_in + fan_out))
    return rng.uniform(-r, r, size=(fan_in, fan_out))


def _check_modalities(modalities) -> dict:
    if not isinstance(modalities, Mapping) or not modalities:
        raise ValueError("modalities must be a non-empty dict: modality name -> list of layer "
                         f"sizes (input side first), got {modalities!r}")
    out = {}
    for m, sizes in modalities.items():
        if not isinstance(m, str) or not m:
            raise ValueError(f"modality names must be non-empty strings, got {m!r}")
        if m == "latent":
            raise ValueError("'latent' is reserved (it names the shared layer's rates); "
                             "choose another modality name")
        if isinstance(sizes, (str, bytes)) or not hasattr(sizes, "__len__") or len(sizes) == 0:
            raise ValueError(f"modalities[{m!r}] must be a non-empty list of layer sizes, "
                             f"got {sizes!r}")
        out[m] = [check_positive_int(s, f"modalities[{m!r}][{i}]") for i, s in enumerate(sizes)]
    return out


def _resolve_rates(value, modalities, paper, default, name) -> dict:
    keys = list(modalities) + ["latent"]
    if value is None:
        return {k: float(paper.get(k, default)) for k in keys}
    if isinstance(value, Mapping):
        unknown = [k for k in value if k not in keys]
        missing = [k for k in keys if k not in value]
        if unknown or missing:
            raise ValueError(f"{name} must give a rate for each of {keys}; "
                             f"unknown {unknown}, missing {missing}")
        return {k: check_positive_float(value[k], f"{name}[{k!r}]") for k in keys}
    v = check_positive_float(value, name)
    return {k: v for k in keys}
