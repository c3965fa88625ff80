"""The inference engine of MultiPredNet: causes, workspace, one step, the stopping rule.

``fit``, ``infer`` / ``transform`` and the online localiser all drive this one engine, so the
equations live in one place (``docs/pcn.md`` has them as implemented). The model owns the weights
and the configuration; an :class:`Engine` is a light view of a model's (checked) weights with the
backend's kernels, built for one call (``fit``, ``infer``) and thrown away after it.

Surface used outside this module (kept stable):

- :class:`State` -- the causes of a batch: ``c[m][l]`` ``(B, n_l)`` per modality and layer
  (input side first) and ``z`` ``(B, K)``; ``take(keep)``, ``copy()``, ``put(rows, other)``.
  It also caches the next prediction of the layers on the fused kernels (``pred``): change
  causes through ``put`` or a new state, never by writing into ``c`` / ``z`` in place (a warm
  start with new input is fine: the cached prediction depends on the causes alone).
- :class:`Workspace` -- buffers of one step for a batch of ``B`` rows: predictions ``a``,
  errors ``e``, derivative-weighted errors ``dd``, per-row squared-error sums ``sse`` and
  back-projections ``back`` per module layer, and the same for latent -> top (``az``, ``ez``,
  ``ddz``, ``ssez``, ``backz``).
- :func:`criteria` -- ``tol`` (``"reference"``, a number or a dict) as per-modality arrays.
- ``Engine(net)`` with ``new_state(B)``, ``state_from(init, n)`` (validated starting causes),
  ``workspace(B)``, ``errors(st, x, ws, with_back)``, ``update(st, ws, present)``,
  ``step(st, x, ws, present)``, ``met(ws, crit, present)``, ``weight_update(st, ws)``,
  ``train_minibatch(st, x, ws, steps)`` and
  ``infer(X, present, max_iter, crit, batch_size, start=None)``.

``present`` says which modalities have input: a sequence of names (the same for every row) or a
dict ``name -> (B,) bool`` (one drop-out condition per row, so several conditions run as one
batch). A missing modality gets zero input; its own layers still update, its latent -> top error
is left out of the latent gradient, its own layers are exempt from the stopping criteria and its
latent -> top criterion still counts (the authors' procedure).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from multipred._validation import check_positive_float
from multipred.pcn import _fused_kernels, _kernels, _memory
from multipred.pcn._ops import FUSED_BATCH, SMALL_BATCH, get_ops

#: the authors' test-time criteria on per-sample MEAN squared errors: module layers input side
#: first, then the latent -> top error of that modality
REFERENCE_TOL = {"visual": (1e-3, 1e-3, 1e-3), "tactile": (1e-4, 2e-3, 3e-3)}
#: criterion for layers the paper gives none for (other modality names or depths)
DEFAULT_TOL = 1e-3


class State:
    """Causes of a batch: ``c[m][l]`` ``(B, n_l)`` per modality and layer, and ``z`` ``(B, K)``.

    ``pred`` caches, for the layers that the fused kernels handle, the product
    ``c[m][l] @ W[m][l]`` of the current causes (computed by the previous step while it had the
    weights in cache). Change causes only through :meth:`put` (which drops the cache) or build
    a new state; writing into ``c`` or ``z`` directly leaves a stale cache behind.
    """

    __slots__ = ("c", "pred", "z")

    def __init__(self, c, z, pred=None):
        self.c = c
        self.z = z
        self.pred = {} if pred is None else pred

    def take(self, keep):
        """A new state with the rows ``keep`` (boolean mask or indices)."""
        take = _memory.take_rows
        return State({m: [take(x, keep) for x in cs] for m, cs in self.c.items()},
                     take(self.z, keep), {k: take(a, keep) for k, a in self.pred.items()})

    def copy(self):
        copy = _memory.copy
        return State({m: [copy(x) for x in cs] for m, cs in self.c.items()}, copy(self.z),
                     {k: copy(a) for k, a in self.pred.items()})

    def put(self, rows, other, src=slice(None)):
        """Write ``other``'s rows ``src`` into this state's rows ``rows``."""
        self.z[rows] = other.z[src]
        for m, cs in self.c.items():
            for o, c in zip(cs, other.c[m]):
                o[rows] = c[src]
        self.pred = {}


class Workspace:
    """Pre-allocated buffers of one inference step for a batch of ``B`` rows (64-byte aligned,
    see ``_memory``)."""

    def __init__(self, net, B):
        dt = net._dtype
        empty = _memory.empty
        self.B = B
        self.dtype = dt
        self.a, self.e, self.dd, self.sse, self.back = {}, {}, {}, {}, {}
        for m, sizes in net.modalities.items():
            widths = [net.input_dims_[m]] + list(sizes[:-1])
            self.a[m] = [empty((B, w), dt) for w in widths]
            # the input layer's error is never read (only its dd and sse): no buffer
            self.e[m] = [None] + [empty((B, w), dt) for w in widths[1:]]
            self.dd[m] = [empty((B, w), dt) for w in widths]
            self.sse[m] = [empty(B, np.float64) for _ in widths]
            self.back[m] = [empty((B, s), dt) for s in sizes]
        K = net.latent
        self.az = {m: empty((B, s[-1]), dt) for m, s in net.modalities.items()}
        self.ez = {m: empty((B, s[-1]), dt) for m, s in net.modalities.items()}
        self.ddz = {m: empty((B, s[-1]), dt) for m, s in net.modalities.items()}
        self.ssez = {m: empty(B, np.float64) for m in net.modalities}
        self.backz = {m: empty((B, K), dt) for m in net.modalities}
        self.backz_sum = empty((B, K), dt)
        self.parts = {}  # width -> (CHUNKS, B, width) scratch of the fused kernels

    def scratch(self, width):
        p = self.parts.get(width)
        if p is None:
            p = self.parts[width] = _memory.empty((_fused_kernels.CHUNKS, self.B, width),
                                                  self.dtype)
        return p


def criteria(net, tol):
    """Per modality: the criteria of each module layer (input side first) then latent -> top."""
    if isinstance(tol, str):
        if tol != "reference":
            raise ValueError(f"tol must be 'reference', a number >= 0 or a dict, got {tol!r}")
        out = {}
        for m, sizes in net.modalities.items():
            ref = REFERENCE_TOL.get(m)
            if ref is not None and len(ref) == len(sizes) + 1:
                out[m] = np.array(ref, dtype=np.float64)
            else:
                out[m] = np.full(len(sizes) + 1, DEFAULT_TOL)
        return out
    if isinstance(tol, Mapping):
        out = {}
        for m, sizes in net.modalities.items():
            if m not in tol:
                raise ValueError(f"tol dict must give criteria for every modality "
                                 f"{list(net.modalities)}; missing {m!r}")
            v = np.asarray(tol[m], dtype=np.float64).reshape(-1)
            if v.shape != (len(sizes) + 1,) or not np.all(np.isfinite(v)) or np.any(v < 0):
                raise ValueError(f"tol[{m!r}] must hold {len(sizes) + 1} finite numbers "
                                 f">= 0 (module layers, then latent -> top), got {tol[m]!r}")
            out[m] = v
        extra = [k for k in tol if k not in net.modalities]
        if extra:
            raise ValueError(f"tol has unknown modality name(s) {extra}")
        return out
    t = check_positive_float(tol, "tol", allow_zero=True)
    return {m: np.full(len(s) + 1, t) for m, s in net.modalities.items()}


def _rows(present, keep):
    """``present`` restricted to the rows ``keep`` (names stay names)."""
    if isinstance(present, Mapping):
        return {m: v[keep] for m, v in present.items()}
    return present


class Engine:
    """One model's weights with a backend's kernels: the steps of training and inference.

    Parameters
    ----------
    net : MultiPredNet
        An initialised model whose weights were checked (``net._checked_weights()``); the
        engine reads (and ``weight_update`` writes) ``net.weights`` / ``net.latent_weights`` in
        place.
    backend : str, optional
        Overrides ``net.backend`` (``"numba"`` or ``"numpy"``).
    """

    def __init__(self, net, backend=None):
        self.net = net
        self.ops = get_ops(net.backend if backend is None else backend)
        self.modalities = net.modalities
        self.dtype = net._dtype
        self.slope = self.dtype.type(net._slope)
        self.weights = net.weights
        self.latent_weights = net.latent_weights
        self.cause_lr = {k: self.dtype.type(v) for k, v in net._cause_lr.items()}
        self.weight_lr = {k: self.dtype.type(v) for k, v in net._weight_lr.items()}
        self._transposed = {}
        self._spaces = {}

    # ------------------------------------------------------------------ buffers and causes
    def transposes(self, batch):
        """Transposed weight copies the Numba small-batch forward product reads (else None).

        Module layers never get one with the Numba backend: at most ``FUSED_BATCH`` rows they
        run on the fused kernels, above that their prediction goes through BLAS."""
        small = batch <= SMALL_BATCH
        if small not in self._transposed:
            ops = self.ops
            WT, WzT = {}, {}
            for m in self.modalities:
                WT[m] = [np.ascontiguousarray(W.T) if ops.needs_transpose
                         and ops.use_kernel(batch, W) and not ops.fused else None
                         for W in self.weights[m]]
                Wz = self.latent_weights[m]
                WzT[m] = (np.ascontiguousarray(Wz.T) if ops.needs_transpose
                          and ops.use_kernel(batch, Wz) else None)
            self._transposed[small] = (WT, WzT)
        return self._transposed[small]

    def fused(self, B, m, i):
        """Whether layer ``i`` of ``m`` runs on the fused kernels at batch ``B``."""
        return self.ops.fused and B <= FUSED_BATCH and self.ops.use_kernel(B, self.weights[m][i])

    def prediction(self, st, m, i, ws):
        """``c[m][i] @ W[m][i]`` for a fused layer: the state's cache, computed if missing."""
        a = st.pred.get((m, i))
        if a is None:
            c, W = st.c[m][i], self.weights[m][i]
            a = st.pred[(m, i)] = _memory.empty((c.shape[0], W.shape[1]), self.dtype)
            _fused_kernels.forward_rows(c, W, a, ws.scratch(W.shape[1]))
        return a

    def workspace(self, B):
        """The (cached) workspace for a batch of ``B`` rows."""
        ws = self._spaces.get(B)
        if ws is None:
            ws = self._spaces[B] = Workspace(self.net, B)
        return ws

    def new_state(self, B):
        """Causes of ``B`` rows, every one at ``cause_init``."""
        net = self.net
        v = self.dtype.type(net.cause_init)
        full = _memory.full
        c = {m: [full((B, s), v, self.dtype) for s in sizes]
             for m, sizes in self.modalities.items()}
        return State(c, full((B, net.latent), v, self.dtype))

    def state_from(self, init, n, name="init"):
        """Validated starting causes of ``n`` rows from a dict shaped like ``infer``'s output.

        ``init["latent"]`` ``(n, latent)`` is required; ``init["causes"]`` (modality -> list of
        ``(n, n_l)``, input side first) is optional: without it the module causes start at
        ``cause_init``. Values are copied (the caller's arrays are never changed).
        """
        if not isinstance(init, Mapping):
            raise ValueError(f"{name} must be a dict with 'latent' (and optionally 'causes'), "
                             f"got {type(init).__name__}")
        unknown = [k for k in init if k not in ("latent", "causes", "n_iter", "converged")]
        if unknown:
            raise ValueError(f"{name} has unknown key(s) {unknown}; expected 'latent' and "
                             "optionally 'causes'")
        if "latent" not in init:
            raise ValueError(f"{name} must hold 'latent', an (n, {self.net.latent}) array")
        st = self.new_state(n)
        st.z[...] = self._init_array(init["latent"], (n, self.net.latent), f"{name}['latent']")
        causes = init.get("causes")
        if causes is not None:
            if not isinstance(causes, Mapping):
                raise ValueError(f"{name}['causes'] must be a dict modality -> list of arrays, "
                                 f"got {type(causes).__name__}")
            extra = [k for k in causes if k not in self.modalities]
            missing = [k for k in self.modalities if k not in causes]
            if extra or missing:
                raise ValueError(f"{name}['causes'] must name exactly the modalities "
                                 f"{list(self.modalities)}; unknown {extra}, missing {missing}")
            for m, sizes in self.modalities.items():
                cs = causes[m]
                if isinstance(cs, np.ndarray) or not hasattr(cs, "__len__") \
                        or len(cs) != len(sizes):
                    raise ValueError(f"{name}['causes'][{m!r}] must be a list of {len(sizes)} "
                                     "arrays (input side first)")
                for i, s in enumerate(sizes):
                    st.c[m][i][...] = self._init_array(cs[i], (n, s),
                                                       f"{name}['causes'][{m!r}][{i}]")
        return st

    def _init_array(self, a, shape, name):
        try:
            a = np.asarray(a)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name} must be a numeric array of shape {shape}") from exc
        if a.dtype.kind not in "fiu":
            raise ValueError(f"{name} must be a numeric array of shape {shape}, got dtype "
                             f"{a.dtype}")
        if a.shape != shape:
            raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} holds NaN or infinite values")
        return a

    # ------------------------------------------------------------------ one step
    def errors(self, st, x, ws, with_back=True):
        """All prediction errors (and back-projections) of the current state; nothing moves."""
        ops, slope = self.ops, self.slope
        B = st.z.shape[0]
        WT, WzT = self.transposes(B)
        for m, sizes in self.modalities.items():
            Ws = self.weights[m]
            cs = st.c[m]
            for i in range(len(sizes)):
                target = x[m] if i == 0 else cs[i - 1]
                if self.fused(B, m, i):  # back-projection done by the fused update
                    a = self.prediction(st, m, i, ws)
                    ops.act_error(a, target, slope, ws.e[m][i], ws.dd[m][i], ws.sse[m][i])
                    continue
                ops.forward(cs[i], Ws[i], WT[m][i], ws.a[m][i])
                ops.act_error(ws.a[m][i], target, slope, ws.e[m][i], ws.dd[m][i], ws.sse[m][i])
                if with_back:
                    ops.back(ws.dd[m][i], Ws[i], ws.back[m][i])
            Wz = self.latent_weights[m]
            ops.forward(st.z, Wz, WzT[m], ws.az[m])
            ops.act_error(ws.az[m], cs[-1], slope, ws.ez[m], ws.ddz[m], ws.ssez[m])
            if with_back:
                ops.back(ws.ddz[m], Wz, ws.backz[m])

    def update(self, st, ws, present):
        """Move every layer at once from the gradients held in ``ws`` (synchronous update)."""
        ops = self.ops
        B = st.z.shape[0]
        for m, sizes in self.modalities.items():
            lr = self.cause_lr[m]
            cs = st.c[m]
            for i in range(len(sizes)):
                above = ws.e[m][i + 1] if i + 1 < len(sizes) else ws.ez[m]
                if self.fused(B, m, i):  # back-projection, move, next prediction: one pass
                    W = self.weights[m][i]
                    _fused_kernels.cause_pass(W, ws.dd[m][i], cs[i], lr, above, ws.back[m][i],
                                              st.pred[(m, i)], ws.scratch(W.shape[1]))
                else:
                    ops.update_causes(cs[i], lr, ws.back[m][i], above)
        acc = ws.backz_sum
        first = True
        for m in self.modalities:
            if isinstance(present, Mapping):
                mask = present[m]
                if not mask.any():
                    continue
                term = ws.backz[m] if mask.all() else np.where(mask[:, None], ws.backz[m], 0)
            elif m in present:
                term = ws.backz[m]
            else:
                continue
            if first:
                acc[...] = term
                first = False
            else:
                acc += term
        if not first:
            ops.update_latent(st.z, self.cause_lr["latent"], acc)

    def step(self, st, x, ws, present):
        """One synchronous inference step: every gradient from the current state, then move."""
        self.errors(st, x, ws, True)
        self.update(st, ws, present)

    def met(self, ws, crit, present):
        """Rows whose errors (before this step's update) all meet their criteria."""
        net = self.net
        ok = None
        for m, sizes in self.modalities.items():
            cm = crit[m]
            if isinstance(present, Mapping):
                exempt = ~present[m]
            else:
                exempt = None if m in present else True
            if exempt is not True:  # a missing modality's own layers are exempt
                widths = [net.input_dims_[m]] + list(sizes[:-1])
                for i, w in enumerate(widths):
                    r = ws.sse[m][i] / w < cm[i]
                    if exempt is not None:
                        r |= exempt
                    ok = r if ok is None else ok & r
            r = ws.ssez[m] / sizes[-1] < cm[-1]  # latent -> top always counts
            ok = r if ok is None else ok & r
        return ok

    # ------------------------------------------------------------------ training
    def weight_update(self, st, ws, st_next=None):
        """One step on every weight matrix from each layer's own bottom-up error in ``ws``.

        With ``st_next`` (the next minibatch's causes), a fused layer also computes that
        state's first prediction from the updated weights while they are in cache.
        """
        ops = self.ops
        B = st.z.shape[0]
        WT, WzT = self.transposes(B)
        for m, Ws in self.weights.items():
            lr = self.weight_lr[m]
            for i, W in enumerate(Ws):
                if not self.fused(B, m, i):
                    ops.weight_step(W, lr, st.c[m][i], ws.dd[m][i], WT[m][i])
                    continue
                alpha = self.dtype.type(2.0 * lr)
                nb = None if st_next is None else st_next.z.shape[0]
                if nb is not None and self.fused(nb, m, i):
                    c_next = st_next.c[m][i]
                    a = st_next.pred[(m, i)] = _memory.empty((nb, W.shape[1]), self.dtype)
                    _fused_kernels.rank_forward(W, alpha, st.c[m][i], ws.dd[m][i], c_next, a,
                                                self.workspace(nb).scratch(W.shape[1]))
                else:
                    _kernels.rank_update(W, alpha, st.c[m][i], ws.dd[m][i])
            ops.weight_step(self.latent_weights[m], self.weight_lr["latent"], st.z,
                            ws.ddz[m], WzT[m])

    def train_minibatch(self, st, x, ws, steps):
        """``steps`` inference steps with every modality present, then the errors of the final
        state in ``ws`` (``sse``, ``dd``), ready for :meth:`weight_update`."""
        present = list(self.modalities)
        for _ in range(steps):
            self.step(st, x, ws, present)
        self.errors(st, x, ws, False)

    # ------------------------------------------------------------------ inference
    def infer(self, X, present, max_iter, crit, batch_size, start=None):
        """Test-time inference of every row of ``X`` with early stopping per row.

        At most ``batch_size`` rows are in flight (``ceil(n / ceil(n / batch_size))``, so that
        the chunks are of even size); when a row stops, the next waiting row takes its place, so the batch stays full until the queue is empty (then it shrinks). Every
        row follows exactly its own trajectory (rows never interact).

        Parameters
        ----------
        X : dict
            Modality -> ``(n, d_m)`` C-contiguous inputs of every modality (zeros for a missing
            one).
        present : sequence of str or dict
            See the module docstring; a dict holds ``(n,)`` masks.
        max_iter : int
        crit : dict
            From :func:`criteria`.
        batch_size : int
        start : State, optional
            Starting causes of the ``n`` rows (default: ``cause_init``).

        Returns
        -------
        out : State
            The causes of every row when it stopped.
        n_iter : ndarray, ``(n,)`` int64
            Updates each row made.
        converged : ndarray, ``(n,)`` bool
            Whether each row met its criteria (rather than hitting ``max_iter``).
        """
        n = next(iter(X.values())).shape[0]
        out = self.new_state(n) if start is None else start.copy()
        n_iter = np.zeros(n, np.int64)
        conv = np.zeros(n, bool)
        if n == 0:
            return out, n_iter, conv
        check = any(np.any(v > 0) for v in crit.values())
        # rows in flight: ``batch_size`` at most, spread evenly over the chunks the queue needs,
        # so that the last chunk is not a small remainder (BLAS at 17-63 rows runs at a fraction
        # of its large-batch rate; measured: 32 rows 42 GFLOP/s, 249 rows 220 GFLOP/s)
        n_chunks = -(-n // batch_size)
        B = -(-n // n_chunks)
        rows = np.arange(B)  # the sample each slot holds
        nxt = B
        st = out.take(rows)
        x = {m: _memory.copy(a[:B]) for m, a in X.items()}
        pres = _rows(present, rows)
        its = np.zeros(B, np.int64)
        while rows.shape[0]:
            b = rows.shape[0]
            ws = self.workspace(b)
            with np.errstate(over="ignore", invalid="ignore"):
                self.step(st, x, ws, pres)
            its += 1
            met = self.met(ws, crit, pres) if check else None
            done = its >= max_iter
            if met is not None:
                done |= met
            if not done.any():
                continue
            slots = np.flatnonzero(done)
            fin = rows[slots]
            out.put(fin, st, slots)
            n_iter[fin] = its[slots]
            if met is not None:
                conv[fin] = met[slots]
            k = min(slots.shape[0], n - nxt)
            if k:  # refill the first finished slots with waiting rows
                s, new = slots[:k], np.arange(nxt, nxt + k)
                nxt += k
                rows[s] = new
                its[s] = 0
                st.put(s, out, new)
                for m, a in X.items():
                    x[m][s] = a[new]
                if isinstance(pres, Mapping):
                    for m, v in pres.items():
                        v[s] = present[m][new]
            if k < slots.shape[0]:  # nothing left to refill: drop the other finished slots
                keep = np.ones(b, bool)
                keep[slots[k:]] = False
                rows, its = rows[keep], its[keep]
                st = st.take(keep)
                x = {m: _memory.take_rows(a, keep) for m, a in x.items()}
                pres = _rows(pres, keep)
        return out, n_iter, conv
