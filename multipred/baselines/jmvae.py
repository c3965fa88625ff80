"""JMVAE-zero and JMVAE-kl (Suzuki, Nakayama and Matsuo 2017), the paper's baselines.

A NumPy-in / NumPy-out estimator with the same interface as MultiPredNet. Torch is imported
lazily (``multipred._optional.require``): this module imports without torch, and creating a
:class:`JMVAE` without it raises an ImportError naming the ``multipred[jmvae]`` extra.

See ``docs/jmvae.md`` for the architecture, the objectives, the defaults and their sources.
"""

from __future__ import annotations

import json
import logging
import math
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from multipred._optional import require
from multipred._progress import progress
from multipred._validation import (
    check_data,
    check_positive_float,
    check_positive_int,
    n_samples,
)

log = logging.getLogger(__name__)

FORMAT = "multipred.jmvae"
#: version 2 adds the ``subsets`` parameter; files of models without it are still written as 1
FORMAT_VERSION = 2
KINDS = ("zero", "kl")
MISSING = ("joint-zeros", "unimodal", "subset")
DTYPES = ("float32", "float64")
DEFAULT_MODALITIES = {"visual": [1000, 300], "tactile": [50, 20]}
DEFAULT_LIKELIHOODS = {"visual": "bernoulli", "tactile": "gaussian"}


_DENORMALS_FLUSHED = False


def _torch():
    """torch, imported on first use; the first call also switches on flush-to-zero.

    Adam's moment estimates of a weight whose gradient stays zero (a first-layer weight of an
    often-black pixel) decay into the subnormal range and then stay there, since ``0.9`` times
    the smallest subnormal rounds back to it. Arithmetic on subnormals is about a hundred times
    slower on x86, and at the paper's sizes on simulated images it made JMVAE training 2-9x
    slower than on random data. ``torch.set_flush_denormal(True)`` (FTZ/DAZ) is per thread and
    inherited by threads created later, so it is set once, before this module runs any torch
    operation, for the whole process; values below 1.2e-38 then count as zero.
    """
    global _DENORMALS_FLUSHED
    torch = require("torch", "JMVAE")
    if not _DENORMALS_FLUSHED:
        torch.set_flush_denormal(True)
        _DENORMALS_FLUSHED = True
    return torch


def flush_subnormals():
    """Switch on flush-to-zero (FTZ/DAZ) now, for this thread and every thread created later.

    Call it before any thread pool starts when a process will train a JMVAE after other work:
    the mode is per thread and copied to a thread when it is created. Observed in a
    paper-profile run (physical suite, MultiPredNet trained in the same process first): while
    JMVAE-zero trained, the OpenMP worker thread that Numba had started for MultiPredNet had
    neither FTZ nor DAZ set and had met subnormal operands (gdb: MXCSR 0x1fb2, the main thread
    0x9ff2), and the epochs took 9 s on 1270 samples, about twice the time per sample of a run
    whose JMVAE trained in a fresh process. Results could then also depend on which thread
    computed what. ``multipred reproduce`` calls this before its first stage whenever a JMVAE is
    in the run, and the Dask engine calls it in the worker thread before every JMVAE stage (a
    worker's executor thread may be newer than the first JMVAE stage it ran). Needs torch (the
    ``jmvae`` extra).
    """
    _torch().set_flush_denormal(True)  # this thread (the first _torch() call did it once)


@contextmanager
def _num_threads(torch, n):
    """Run the block with ``n`` torch intra-op threads, then restore the previous count."""
    if n is None:
        yield
        return
    old = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)


def _check_choice(value, name, choices):
    if value not in choices:
        raise ValueError(f"{name} must be one of {list(choices)}, got {value!r}")
    return value


class _Snapshot:
    """Parameters and Adam state at the start of an epoch, kept in buffers reused every epoch.

    Copying into persistent buffers costs one memory pass (tens of ms at the paper's sizes);
    a ``deepcopy`` of the state dicts would allocate ~400 MB afresh every epoch.
    """

    def __init__(self):
        self.params = None
        self.state = None

    def take(self, net, opt):
        params = list(net.parameters())
        if self.params is None:
            self.params = [p.detach().clone() for p in params]
        else:
            for buf, p in zip(self.params, params):
                buf.copy_(p.detach())
        old = self.state or {}
        self.state = {}
        for i, p in enumerate(params):
            st = opt.state.get(p)
            if not st:
                continue
            prev = old.get(i, {})
            self.state[i] = {k: (prev[k].copy_(v) if k in prev and prev[k].shape == v.shape
                                 else v.detach().clone()) for k, v in st.items()}

    def restore(self, net, opt):
        params = list(net.parameters())
        for buf, p in zip(self.params, params):
            p.detach().copy_(buf)
        for i, p in enumerate(params):
            if i in self.state:
                st = opt.state[p]
                for k, v in self.state[i].items():
                    st[k].copy_(v)
            else:
                opt.state.pop(p, None)


class JMVAE:
    """Joint Multimodal VAE: ``kind="zero"`` (Eq. 6) or ``kind="kl"`` (Eq. 7).

    Parameters
    ----------
    kind : {"zero", "kl"}
        JMVAE-zero: the joint encoder only; a missing modality is fed as zeros. JMVAE-kl: plus one
        unimodal encoder per modality, pulled towards the joint posterior with weight ``alpha``.
    modalities : dict, optional
        Modality name -> hidden layer sizes, input side first (MultiPredNet's convention).
        Default ``{"visual": [1000, 300], "tactile": [50, 20]}``, the paper's sizes. Any number
        of modalities; names must not contain ".".
    latent : int
        Size of the Gaussian latent (paper: 100).
    alpha : float
        Weight of the unimodal KL terms of Eq. 7 (JMVAE-kl only). Default 0.1 (MultiVae's
        default).
    subsets : None, "unimodal", "all" or list of lists of str, optional
        JMVAE-kl only: which modality subsets get an encoder of their own besides the joint
        one, each trained by a KL term ``alpha KL(q(z|x) || q(z|x_S))``. None or
        ``"unimodal"``: one encoder per modality (Eq. 7; the default). ``"all"``: one per
        non-empty proper subset, so with the joint one ``2^M - 1`` encoders and any subset can
        be inferred from its own encoder (``missing="subset"``). A list names the subsets by
        their members (the full set is the joint encoder and may be listed). For two
        modalities ``"all"`` is the default network. Each encoder has its own branches.
    likelihoods : dict, optional
        Modality name -> ``"bernoulli"`` (sigmoid outputs, cross-entropy; for data in [0, 1]
        such as images) or ``"gaussian"`` (fixed variance ``gaussian_var``). Default: bernoulli
        for ``"visual"``, gaussian for every other modality.
    gaussian_var : float
        Fixed variance of the Gaussian likelihoods. Default 0.5, which makes ``-log p`` the
        summed squared error (the authors' lab's later JMVAE code).
    gaussian_output : {"sigmoid", "linear"}
        Output of Gaussian decoders: sigmoid (default, as in that code) or linear.
    activation : {"relu", "leaky_relu"}
        Hidden-layer activation (leaky slope 0.2). The paper does not say; default ReLU.
    lr : float
        Adam learning rate. Default 5e-5 (the authors' lab's later JMVAE code).
    warmup_epochs : int
        KL warm-up: in epoch ``e`` (counted from 0 over the model's whole training) every KL term
        is weighted by ``min(1, e / warmup_epochs)``; 0 switches warm-up off. Default 10
        (MultiVae's JMVAE).
    dtype : {"float32", "float64"}
        Precision of the parameters and the arithmetic.
    n_threads : int, optional
        Torch intra-op threads used inside ``fit`` / ``transform`` / ``reconstruct``; the
        previous setting is restored afterwards. None leaves torch's setting alone.
    seed : int
        Seeds the initial weights, the minibatch order and the reparameterisation noise. On CPU
        the same seed (and thread count) gives the same model.

    Attributes
    ----------
    input_dims_ : dict
        Modality name -> number of input features, set by the first ``fit``.
    history_ : dict
        Per-epoch minibatch-mean terms: ``"loss"``, ``"kl_prior"``, ``"nll_<m>"``, ``"kl_<m>"``
        (kl only; ``"kl_<a>+<b>"`` for a larger subset's encoder) and ``"beta"`` (the warm-up
        weight), each a list with one value per epoch.
    n_epochs_ : int
        Epochs trained so far (over every call of ``fit``).

    Notes
    -----
    In ``fit`` with minibatches of at most ``fused_max_batch`` samples (a class attribute,
    default 12), every weight with at least ``fused_update_min`` entries (default ``2**20``: at
    the paper's sizes the three 10800 x 1000 matrices) is updated inside the backward pass by a
    Numba kernel that fuses its gradient with its Adam update (see
    ``multipred.baselines._jmvae_nets``); set ``fused_update_min`` to None on the class or an
    instance to use torch's Adam for every parameter. Both paths run the same Adam on the same
    state: in float64 they agree to about 1e-16 after a few steps; in float32 they differ by
    rounding, and a seed's model is reproducible on one path, not across the two.
    """

    #: weights with at least this many entries get the fused gradient + Adam kernel; None: none
    fused_update_min: int | None = 1 << 20
    #: ... but only for minibatches of at most this many samples: the kernel's arithmetic grows
    #: with the batch while BLAS gets more efficient (JMVAE-kl at the paper's sizes, paired:
    #: 1.27x at batch 10, 0.97x at 16, 0.75x at 32, 0.64x at 100)
    fused_max_batch: int = 12

    def __init__(self, kind: str = "kl", modalities: dict | None = None, latent: int = 100,
                 alpha: float = 0.1, likelihoods: dict | None = None, gaussian_var: float = 0.5,
                 gaussian_output: str = "sigmoid", activation: str = "relu", lr: float = 5e-5,
                 warmup_epochs: int = 10, dtype: str = "float32", n_threads: int | None = None,
                 seed: int = 0, subsets=None):
        from multipred.baselines._jmvae_config import (
            check_layers,
            check_likelihoods,
            check_subsets,
        )

        self.kind = _check_choice(kind, "kind", KINDS)
        self.modalities = check_layers(DEFAULT_MODALITIES if modalities is None else modalities)
        self.latent = check_positive_int(latent, "latent")
        self.alpha = check_positive_float(alpha, "alpha", allow_zero=True)
        self.subsets, self._subsets = check_subsets(subsets, self.kind, list(self.modalities))
        self.likelihoods = check_likelihoods(likelihoods, self.modalities, DEFAULT_LIKELIHOODS)
        self.gaussian_var = check_positive_float(gaussian_var, "gaussian_var")
        self.gaussian_output = _check_choice(gaussian_output, "gaussian_output",
                                             ("sigmoid", "linear"))
        self.activation = _check_choice(activation, "activation", ("relu", "leaky_relu"))
        self.lr = check_positive_float(lr, "lr")
        self.warmup_epochs = check_positive_int(warmup_epochs, "warmup_epochs", minimum=0)
        self.dtype = _check_choice(str(np.dtype(dtype)) if dtype in (np.float32, np.float64)
                                   else dtype, "dtype", DTYPES)
        self.n_threads = (None if n_threads is None
                          else check_positive_int(n_threads, "n_threads"))
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        self.seed = int(seed)
        self._torch = _torch()  # fail early, naming the extra, if torch is missing
        self.input_dims_: dict[str, int] | None = None
        self.history_: dict[str, list[float]] = {}
        self.n_epochs_ = 0
        self._net = None
        self._opt = None
        self._noise = None
        self._order_rng = None

    # ------------------------------------------------------------------ configuration
    def get_params(self) -> dict:
        """The constructor arguments, JSON-serialisable (``JMVAE(**m.get_params())`` rebuilds)."""
        params = {"kind": self.kind,
                  "modalities": {m: list(v) for m, v in self.modalities.items()},
                "latent": self.latent, "alpha": self.alpha,
                "likelihoods": dict(self.likelihoods), "gaussian_var": self.gaussian_var,
                "gaussian_output": self.gaussian_output, "activation": self.activation,
                "lr": self.lr, "warmup_epochs": self.warmup_epochs, "dtype": self.dtype,
                "n_threads": self.n_threads, "seed": self.seed}
        if self.subsets is not None:  # left out by default: the header of such files is v1's
            params["subsets"] = (self.subsets if isinstance(self.subsets, str)
                                 else [list(s) for s in self.subsets])
        return params

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"JMVAE({args})"

    @property
    def encoder_subsets(self) -> list[tuple[str, ...]]:
        """Every modality subset with an encoder of its own, the joint (full) set first."""
        full = tuple(self.modalities)
        return [full, *(s for s in self._subsets if s != full)]

    @property
    def _tdtype(self):
        return getattr(self._torch, self.dtype)

    def _check_fitted(self):
        if self._net is None:
            raise ValueError("this JMVAE is not fitted yet: call fit(data) first")

    def _build(self, input_dims: dict[str, int]) -> None:
        from multipred.baselines._jmvae_nets import JMVAENet

        torch = self._torch
        self.input_dims_ = {m: int(input_dims[m]) for m in self.modalities}
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.seed)
            self._net = JMVAENet(self.kind, self.input_dims_, self.modalities, self.latent,
                                 self.activation, dtype=self._tdtype, subsets=self._subsets)
        self._opt = None
        self._noise = None
        self._order_rng = None

    def _beta(self, epoch: int) -> float:
        if self.warmup_epochs == 0:
            return 1.0
        return min(1.0, epoch / self.warmup_epochs)

    # ------------------------------------------------------------------ training
    def fit(self, data, epochs: int = 200, batch_size: int = 10, *, shuffle: bool = True,
            progress: bool = True) -> JMVAE:
        """Train on ``data`` (every modality present) with Adam; continue if already fitted.

        Parameters
        ----------
        data : dict
            Modality name -> ``(n, d_m)`` array. Bernoulli modalities must lie in [0, 1].
        epochs : int
            Passes over the data (paper: 200).
        batch_size : int
            Minibatch size (paper: 10). The last minibatch of an epoch may be smaller.
        shuffle : bool
            Draw a new minibatch order every epoch (seeded).
        progress : bool
            Show a progress bar over epochs.

        Returns
        -------
        self

        Raises
        ------
        FloatingPointError
            The loss became NaN or infinite; the model is restored to the start of that epoch.
        """
        torch = self._torch
        epochs = check_positive_int(epochs, "epochs")
        batch_size = check_positive_int(batch_size, "batch_size")
        known = (self.input_dims_ if self.input_dims_ is not None
                 else {m: None for m in self.modalities})
        X = check_data(data, known=known, required=True, dtype=self.dtype)
        for m, x in X.items():
            if self.likelihoods[m] == "bernoulli" and (x.min() < 0.0 or x.max() > 1.0):
                raise ValueError(
                    f"data[{m!r}] must lie in [0, 1] for a Bernoulli likelihood, got values in "
                    f"[{x.min():.4g}, {x.max():.4g}]; scale it or use likelihoods={{{m!r}: "
                    f"'gaussian'}}")
        fresh = self._net is None
        if fresh:
            self._build({m: x.shape[1] for m, x in X.items()})
        with _num_threads(torch, self.n_threads):
            try:
                self._train(X, epochs, batch_size, shuffle, progress)
            except FloatingPointError:
                if fresh and self.n_epochs_ == 0:  # back to "not fitted", as before the call
                    self._net = self._opt = self.input_dims_ = None
                raise
        return self

    def _train(self, X, epochs, batch_size, shuffle, show):
        from multipred.baselines import _jmvae_losses as L

        torch = self._torch
        net = self._net
        n = n_samples(X)
        T = {m: torch.from_numpy(np.ascontiguousarray(x)) for m, x in X.items()}
        names = list(self.modalities)
        if self._opt is None:
            self._opt = torch.optim.Adam(net.parameters(), lr=self.lr, fused=True)
        for group in self._opt.param_groups:  # a changed ``self.lr`` takes effect
            group["lr"] = self.lr
        if self._noise is None:
            self._noise = torch.Generator().manual_seed(self.seed + 1)
            self._order_rng = np.random.default_rng(self.seed + 2)
        net.train()
        net.set_direct(True)
        small = batch_size <= self.fused_max_batch  # where the kernel beats BLAS + torch's Adam
        net.set_fused_adam(self._opt, self.fused_update_min if small else None)
        snapshot = _Snapshot()
        bar = progress(range(epochs), enable=show, desc=f"JMVAE-{self.kind}", unit="epoch")
        try:
            for _ in bar:
                epoch = self.n_epochs_
                beta = self._beta(epoch)
                snapshot.take(net, self._opt)
                order = self._order_rng.permutation(n) if shuffle else np.arange(n)
                sums: dict[str, float] = {}
                batches = [torch.from_numpy(order[s:s + batch_size])
                           for s in range(0, n, batch_size)]
                nxt = [T[m].index_select(0, batches[0]) for m in names]
                for b, idx in enumerate(batches):
                    xs = nxt  # the very tensors announced to the fused layers last step
                    nxt = ([T[m].index_select(0, batches[b + 1]) for m in names]
                           if b + 1 < len(batches) else None)
                    terms = self._step(L, net, names, xs, beta, nxt)
                    loss = float(terms["loss"])
                    if not math.isfinite(loss):
                        snapshot.restore(net, self._opt)
                        raise FloatingPointError(
                            f"JMVAE loss became {loss} in epoch {epoch}; the model was restored "
                            f"to the start of that epoch: lower lr (now {self.lr:g})")
                    k = len(idx)
                    for key, v in terms.items():
                        sums[key] = sums.get(key, 0.0) + float(v) * k
                for key, v in sums.items():
                    self.history_.setdefault(key, []).append(v / n)
                self.history_.setdefault("beta", []).append(beta)
                self.n_epochs_ += 1
                bar.set_postfix(loss=f"{sums['loss'] / n:.4g}")
                log.debug("JMVAE-%s epoch %d: loss %.6g", self.kind, epoch, sums["loss"] / n)
        finally:
            net.set_direct(False)
            net.eval()

    def _step(self, L, net, names, xs, beta, nxt=None):
        """One Adam step on the minibatch ``xs`` (tensors in the order of ``names``); ``nxt``,
        if given, is the next step's minibatch (the fused first layers precompute its product).
        """
        net.begin_step()
        terms = self._terms(L, net, names, xs, beta)
        if nxt is not None:
            net.expect_inputs(dict(zip(names, nxt)))
        terms["loss"].backward()
        net.check_step()
        self._opt.step()
        return {k: v.detach() for k, v in terms.items()}

    def _terms(self, L, net, names, xs, beta, eps=None):
        """Loss terms for one minibatch; ``eps`` overrides the reparameterisation noise."""
        torch = self._torch
        mu, logvar = net.joint(xs)
        if eps is None:
            eps = torch.randn(mu.shape, generator=self._noise, dtype=mu.dtype)
        z = mu + torch.exp(0.5 * logvar) * eps
        pre = net.decode(z)
        nlls = {m: L.nll(pre[m], x, self.likelihoods[m], gaussian_var=self.gaussian_var,
                         gaussian_output=self.gaussian_output) for m, x in zip(names, xs)}
        kl_uni = None
        if self.kind == "kl":
            kl_uni = {}
            given = dict(zip(names, xs))
            for subset in net.subsets:
                mu_s, logvar_s = net.encoder(subset)([given[m] for m in subset])
                kl_uni["+".join(subset)] = L.kl_diag_gaussians(mu, logvar, mu_s, logvar_s)
        return L.negative_objective(L.kl_standard_normal(mu, logvar), nlls, kl_uni,
                                    alpha=self.alpha, beta=beta)

    # ------------------------------------------------------------------ inference
    def _posterior(self, X: dict, missing: str):
        """Posterior mean and log-variance (tensors) for validated inputs ``X``."""
        torch = self._torch
        net = self._net
        names = list(self.modalities)
        given = [m for m in names if m in X]
        n = n_samples(X)
        if missing == "subset" and len(given) < len(names):
            enc = net.encoder(tuple(given))
            if enc is None:
                have = [list(s) for s in self.encoder_subsets]
                raise ValueError(f"missing='subset': this JMVAE-{self.kind} has no encoder for "
                                 f"the subset {given}; it has encoders for {have} (train with "
                                 f"kind='kl', subsets='all', or use missing='joint-zeros')")
            return enc([torch.from_numpy(X[m]) for m in given])
        if missing == "unimodal" and len(given) < len(names):
            if self.kind != "kl":
                raise ValueError("missing='unimodal' needs a JMVAE-kl model (kind='kl'); "
                                 "JMVAE-zero has only the joint encoder: use 'joint-zeros'")
            if len(given) != 1:
                raise ValueError(f"missing='unimodal' needs exactly one modality (or all of "
                                 f"{names}), got {given}; use missing='joint-zeros'")
            m = given[0]
            return net.unimodal[m]([torch.from_numpy(X[m])])
        xs = [torch.from_numpy(X[m]) if m in X
              else torch.zeros((n, self.input_dims_[m]), dtype=self._tdtype) for m in names]
        return net.joint(xs)

    def _batched(self, data, missing, batch_size, fn):
        torch = self._torch
        self._check_fitted()
        _check_choice(missing, "missing", MISSING)
        batch_size = check_positive_int(batch_size, "batch_size")
        X = check_data(data, known=self.input_dims_, dtype=self.dtype)
        n = n_samples(X)
        outs = []
        with _num_threads(torch, self.n_threads), torch.inference_mode():
            self._net.eval()
            for start in range(0, n, batch_size):
                chunk = {m: np.ascontiguousarray(x[start:start + batch_size])
                         for m, x in X.items()}
                outs.append(fn(*self._posterior(chunk, missing)))
        return outs

    def transform(self, data, missing: str = "joint-zeros", *, batch_size: int = 1024):
        """Mean of the posterior: the ``(n, latent)`` representation.

        Parameters
        ----------
        data : dict
            Any non-empty subset of the modalities (drop-out = leaving one out).
        missing : {"joint-zeros", "unimodal", "subset"}
            How a missing modality is handled. ``"joint-zeros"`` (the paper's protocol, both
            kinds): the joint encoder with zeros in its place. ``"unimodal"`` (kl only, exactly
            one modality given): that modality's unimodal encoder. ``"subset"``: the encoder
            of exactly the given modalities (one of :attr:`encoder_subsets`; every subset with
            ``subsets="all"``); a subset without one is refused. With every modality present
            all three use the joint encoder.
        batch_size : int
            Samples encoded at once (memory only; results do not depend on it).

        Returns
        -------
        ndarray (n, latent), the model's dtype.
        """
        outs = self._batched(data, missing, batch_size, lambda mu, logvar: mu.numpy().copy())
        return np.concatenate(outs, axis=0)

    def reconstruct(self, data, missing: str = "joint-zeros", *, batch_size: int = 1024) -> dict:
        """Every modality decoded from the posterior mean of ``data``.

        Parameters are those of :meth:`transform`. Returns a dict modality name -> ``(n, d_m)``
        array holding the mean of ``p(x_m | z)`` (probabilities for Bernoulli modalities).
        """
        from multipred.baselines._jmvae_losses import output_mean

        def decode(mu, logvar):
            pre = self._net.decode(mu)
            return {m: output_mean(v, self.likelihoods[m], self.gaussian_output).numpy().copy()
                    for m, v in pre.items()}

        outs = self._batched(data, missing, batch_size, decode)
        return {m: np.concatenate([o[m] for o in outs], axis=0) for m in self.modalities}

    # ------------------------------------------------------------------ files
    def save(self, path, *, training_state: bool = False) -> Path:
        """Write the model to ``path`` atomically (torch state dict + JSON header).

        The file is a ``torch.save`` archive of plain containers (no pickled classes) that
        :meth:`load` reads with ``weights_only=True``.

        Parameters
        ----------
        path : path
        training_state : bool
            Also keep what continuing the training needs to end exactly where an uninterrupted
            run would: Adam's state (step counts and moment estimates), the noise generator's
            state and the minibatch-order generator's state (a training checkpoint). Without it
            (an exported model) ``fit`` after ``load`` restarts Adam and the generators.
        """
        from multipred import __version__
        from multipred._io import atomic_write

        torch = self._torch
        self._check_fitted()
        params = self.get_params()
        version = FORMAT_VERSION if "subsets" in params else 1
        header = {"format": FORMAT, "format_version": version,
                  "multipred_version": __version__, "params": params,
                  "modality_order": list(self.modalities),
                  "input_dims": self.input_dims_, "n_epochs": self.n_epochs_,
                  "history": self.history_}
        payload = {"format": FORMAT, "format_version": version,
                   "header": json.dumps(header),  # key order matters (modality order)
                   "state_dict": {k: v.detach().clone() for k, v in
                                  self._net.state_dict().items()}}
        if training_state and self._opt is not None:
            payload["training"] = {
                "optimizer": self._opt.state_dict(),
                "noise": self._noise.get_state(),
                "order_rng": json.dumps(self._order_rng.bit_generator.state)}
        return atomic_write(path, lambda tmp: torch.save(payload, tmp))

    @classmethod
    def load(cls, path) -> JMVAE:
        """Read a model written by :meth:`save`, checking kind, version and every shape.

        Raises
        ------
        FileNotFoundError
            No such file.
        multipred._io.FileFormatError
            Not a JMVAE file, a newer format version, a truncated file, or tensors whose names,
            shapes or dtypes do not match the configuration in the header.
        """
        from multipred.baselines._jmvae_config import read_model_file

        return read_model_file(cls, path, _torch())
