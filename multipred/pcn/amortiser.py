"""An amortised first guess of MultiPredNet's causes: a linear bottom-up map fitted after training.

Idea from hybrid predictive coding (Tschantz, Millidge, Seth and Buckley 2023): a fast
feed-forward guess of the causes, which iterative inference then refines. Here the guess is
linear, fitted once after training, and there is one map per subset of available modalities
(drop-out changes the converged causes, so each condition gets its own):

* per modality ``m``: centre the input with its training mean and project it on its first
  ``n_components`` principal components (all of them when the input is narrower), each
  component scaled to unit variance on the training data: ``f_m = (x_m - mu_m) @ P_m``;
* per subset ``S``: concatenate the ``f_m`` of ``m in S`` and predict EVERY layer's causes and
  the latent causes at once, ``y = y_mean_S + f_S @ B_S``, with ridge regression on the
  network's own converged causes (from :meth:`MultiPredNet.infer` on the same condition). The
  ridge penalty is chosen by generalised cross-validation, separately for each block of
  outputs (every layer of every module, and the latent layer).

Storage: ``sum_m d_m r_m`` numbers for the projections plus ``sum_S (sum_{m in S} r_m) T`` for
the maps (``T`` = all causes of a sample). Paper configuration, 64 components: 0.70 M + 0.40 M.
This module needs NumPy only.
"""

from __future__ import annotations

import itertools

import numpy as np

#: ridge penalties tried by generalised cross-validation, relative to the mean squared singular
#: value of the feature matrix
ALPHA_GRID = tuple(10.0 ** np.arange(-6, 3.5, 0.5))


def subset_key(names) -> str:
    """The key of a modality subset: the names joined by ``+`` (in the model's order)."""
    return "+".join(names)


class Amortiser:
    """Fitted linear maps from (preprocessed) inputs to every layer's causes.

    Build one with :meth:`fit` (or :meth:`MultiPredNet.fit_amortiser`); :meth:`predict` gives
    a guess in the layout :meth:`MultiPredNet.infer` returns.

    Attributes
    ----------
    modalities : dict
        Modality -> layer sizes (input side first), in the model's order.
    latent : int
    means, bases : dict
        Modality -> ``(d_m,)`` training mean and ``(d_m, r_m)`` scaled principal directions.
    maps : dict
        Subset key (see :func:`subset_key`) -> ``(y_mean (T,), B (sum r_m, T))``.
    alphas : dict
        Subset key -> list of the ridge penalty chosen for each output block.
    """

    def __init__(self, modalities, latent, means, bases, maps, alphas=None):
        self.modalities = {m: [int(s) for s in sizes] for m, sizes in modalities.items()}
        self.latent = int(latent)
        self.means = dict(means)
        self.bases = dict(bases)
        self.maps = dict(maps)
        self.alphas = dict(alphas or {})

    # ------------------------------------------------------------------ layout
    @property
    def n_outputs(self) -> int:
        """Causes per sample: every module layer and the latent layer."""
        return sum(sum(s) for s in self.modalities.values()) + self.latent

    @property
    def subsets(self) -> list[str]:
        """Keys of the modality subsets this amortiser has a map for."""
        return list(self.maps)

    def _blocks(self):
        """``(modality or None, layer, start, stop)`` of each output block."""
        out, k = [], 0
        for m, sizes in self.modalities.items():
            for i, s in enumerate(sizes):
                out.append((m, i, k, k + s))
                k += s
        out.append((None, 0, k, k + self.latent))
        return out

    def _split(self, Y):
        causes = {m: [] for m in self.modalities}
        latent = None
        for m, _i, a, b in self._blocks():
            if m is None:
                latent = Y[:, a:b]
            else:
                causes[m].append(Y[:, a:b])
        return {"latent": latent, "causes": causes}

    def _features(self, X, names):
        dt = self.bases[names[0]].dtype
        return np.concatenate([(np.asarray(X[m], dt) - self.means[m]) @ self.bases[m]
                               for m in names], axis=1)

    def astype(self, dtype) -> Amortiser:
        """A copy with every array in ``dtype``."""
        dt = np.dtype(dtype)
        return Amortiser(self.modalities, self.latent,
                         {m: v.astype(dt) for m, v in self.means.items()},
                         {m: v.astype(dt) for m, v in self.bases.items()},
                         {k: (y.astype(dt), B.astype(dt)) for k, (y, B) in self.maps.items()},
                         self.alphas)

    # ------------------------------------------------------------------ use
    def predict(self, data, dtype=np.float32) -> dict:
        """Guess the causes of every sample of ``data`` (modality -> ``(n, d_m)``).

        The map of the subset of modalities present in ``data`` is used.

        Returns
        -------
        dict
            ``"latent"``: ``(n, latent)``; ``"causes"``: modality -> list of ``(n, n_l)``.
        """
        names = [m for m in self.modalities if m in data]
        unknown = [m for m in data if m not in self.modalities]
        if unknown or not names:
            raise ValueError(f"data must hold a non-empty subset of the modalities "
                             f"{list(self.modalities)}; got {list(data)}")
        key = subset_key(names)
        if key not in self.maps:
            raise ValueError(f"the amortiser has no map for the modality subset {key!r}; it was "
                             f"fitted for {self.subsets}")
        y_mean, B = self.maps[key]
        Y = y_mean + self._features(data, names) @ B
        out = self._split(Y.astype(dtype, copy=False))
        out["latent"] = np.ascontiguousarray(out["latent"])
        out["causes"] = {m: [np.ascontiguousarray(c) for c in cs]
                         for m, cs in out["causes"].items()}
        return out

    # ------------------------------------------------------------------ fitting
    @classmethod
    def fit(cls, net, data, *, subsets=None, n_components=64, max_iter=500, tol="reference",
            batch_size=256) -> Amortiser:
        """Fit the maps on ``data`` and ``net``'s converged causes; see the module docstring.

        Parameters
        ----------
        net : MultiPredNet
            A trained network (weights frozen here).
        data : dict
            Modality -> ``(n, d_m)`` preprocessed inputs with every modality (typically the
            training set, or a sample of it).
        subsets : list of list of str, optional
            The modality subsets to fit a map for (default: every non-empty subset).
        n_components : int
            Principal components kept per modality (at most ``min(n, d_m)``).
        max_iter, tol, batch_size
            Inference settings of the target causes, as for :meth:`MultiPredNet.infer`.
        """
        names = list(net.modalities)
        missing = [m for m in names if m not in data]
        if missing:
            raise ValueError(f"data must hold every modality {names} to fit the amortiser; "
                             f"missing {missing}")
        if subsets is None:
            subsets = [list(c) for r in range(len(names), 0, -1)
                       for c in itertools.combinations(names, r)]
        keys = []
        for s in subsets:
            if isinstance(s, str):
                s = [s]
            bad = [m for m in s if m not in names]
            if bad or not s:
                raise ValueError(f"subsets must be non-empty lists of modality names from "
                                 f"{names}; got {s!r}")
            keys.append([m for m in names if m in s])
        n = next(iter(data.values())).shape[0]
        if n < 2:
            raise ValueError(f"data must hold at least 2 samples to fit the amortiser, got {n}")
        means, bases = {}, {}
        for m in names:
            means[m], bases[m] = _pca_basis(np.asarray(data[m], np.float64), n_components)
        am = cls(net.modalities, net.latent, means, bases, {})
        for s in keys:
            res = net.infer({m: data[m] for m in s}, max_iter=max_iter, tol=tol,
                            batch_size=batch_size)
            Y = np.concatenate([c for m in names for c in res["causes"][m]] + [res["latent"]],
                               axis=1).astype(np.float64)
            F = am._features(data, s)
            key = subset_key(s)
            y_mean, B, alphas = _ridge_gcv(F, Y, [(a, b) for _m, _i, a, b in am._blocks()])
            am.maps[key] = (y_mean, B)
            am.alphas[key] = alphas
        return am.astype(np.float32)


def _pca_basis(X, n_components):
    """Training mean and the first principal directions scaled so that features have unit variance."""
    n, d = X.shape
    mu = X.mean(axis=0)
    Xc = X - mu
    r = int(min(n_components, d, n - 1))
    if n <= d:  # Gram matrix: n x n
        w, U = np.linalg.eigh(Xc @ Xc.T)
        idx = np.argsort(w)[::-1][:r]
        w, U = np.maximum(w[idx], 0.0), U[:, idx]
        keep = w > 1e-12 * max(w[0], 1e-300)
        s = np.sqrt(w[keep])
        V = (Xc.T @ U[:, keep]) / s  # (d, r) orthonormal directions
    else:
        w, V = np.linalg.eigh(Xc.T @ Xc)
        idx = np.argsort(w)[::-1][:r]
        w, V = np.maximum(w[idx], 0.0), V[:, idx]
        keep = w > 1e-12 * max(w[0], 1e-300)
        s, V = np.sqrt(w[keep]), V[:, keep]
    sd = s / np.sqrt(n - 1)  # standard deviation of each component's scores
    return mu, V / sd


def _ridge_gcv(F, Y, blocks):
    """Ridge regression with intercept, penalty chosen by GCV per output block."""
    n = F.shape[0]
    y_mean = Y.mean(axis=0)
    Fc = F - F.mean(axis=0)
    Yc = Y - y_mean
    U, s, Vt = np.linalg.svd(Fc, full_matrices=False)
    UtY = U.T @ Yc
    scale = float(np.mean(s ** 2)) if s.size else 1.0
    resid0 = np.einsum("ij,ij->j", Yc, Yc) - np.einsum("ij,ij->j", UtY, UtY)  # outside span(U)
    B = np.empty((F.shape[1], Y.shape[1]))
    alphas = []
    for a, b in blocks:
        best = None
        for g in ALPHA_GRID:
            alpha = g * scale
            h = s ** 2 / (s ** 2 + alpha)
            r = resid0[a:b].sum() + (((1 - h)[:, None] * UtY[:, a:b]) ** 2).sum()
            gcv = n * r / max(n - h.sum() - 1, 1e-9) ** 2
            if best is None or gcv < best[0]:
                best = (gcv, alpha)
        alpha = best[1]
        B[:, a:b] = Vt.T @ ((s / (s ** 2 + alpha))[:, None] * UtY[:, a:b])
        alphas.append(float(alpha))
    # the features are centred on the training data; fold their mean into the intercept
    y_mean = y_mean - F.mean(axis=0) @ B
    return y_mean, B, alphas


# ---------------------------------------------------------------------- files
def amortiser_arrays(am: Amortiser) -> tuple[dict, dict]:
    """``(header, arrays)`` describing ``am`` for an ``.npz`` file (modality ``i`` in order).

    Arrays: ``A_mu_<i>``, ``A_P_<i>`` per modality, ``A_y_<j>``, ``A_B_<j>`` per subset ``j``
    of ``header["subsets"]``.
    """
    names = list(am.modalities)
    arrays = {}
    for i, m in enumerate(names):
        arrays[f"A_mu_{i}"] = am.means[m]
        arrays[f"A_P_{i}"] = am.bases[m]
    subsets = list(am.maps)
    for j, key in enumerate(subsets):
        arrays[f"A_y_{j}"], arrays[f"A_B_{j}"] = am.maps[key]
    header = {"subsets": subsets, "alphas": {k: list(v) for k, v in am.alphas.items()},
              "n_components": {m: int(am.bases[m].shape[1]) for m in names}}
    return header, arrays


def amortiser_from_arrays(header, arrays, modalities, latent, input_dims, *, where="file",
                          dtype=np.float32) -> Amortiser:
    """Rebuild an :class:`Amortiser` from :func:`amortiser_arrays` output, checking every shape.

    Raises
    ------
    multipred._io.FileFormatError
        Naming the missing or malformed entry.
    """
    from multipred._io import FileFormatError

    names = list(modalities)
    try:
        subsets = [str(k) for k in header["subsets"]]
        alphas = {str(k): [float(a) for a in v] for k, v in dict(header.get("alphas", {})).items()}
    except (KeyError, TypeError, ValueError) as exc:
        raise FileFormatError(f"{where}: amortiser header is malformed ({exc!r})") from exc

    def get(key, shape):
        if key not in arrays:
            raise FileFormatError(f"{where}: amortiser array {key!r} is missing")
        a = arrays[key]
        if a.dtype.kind != "f":
            raise FileFormatError(f"{where}: amortiser array {key!r} has dtype {a.dtype}, "
                                  f"expected floating point")
        if a.ndim != len(shape) or any(s is not None and s != t for s, t in zip(shape, a.shape)):
            raise FileFormatError(f"{where}: amortiser array {key!r} has shape {a.shape}, "
                                  f"expected {tuple('r' if s is None else s for s in shape)}")
        if not np.all(np.isfinite(a)):
            raise FileFormatError(f"{where}: amortiser array {key!r} holds NaN or infinite values")
        return np.array(a, dtype=dtype)

    means, bases = {}, {}
    for i, m in enumerate(names):
        means[m] = get(f"A_mu_{i}", (input_dims[m],))
        bases[m] = get(f"A_P_{i}", (input_dims[m], None))
    am = Amortiser(modalities, latent, means, bases, {}, alphas)
    for j, key in enumerate(subsets):
        parts = key.split("+")
        if any(p not in names for p in parts) or parts != [m for m in names if m in parts]:
            raise FileFormatError(f"{where}: amortiser subset {key!r} does not name modalities "
                                  f"of {names} in order")
        width = sum(bases[m].shape[1] for m in parts)
        am.maps[key] = (get(f"A_y_{j}", (am.n_outputs,)), get(f"A_B_{j}", (width, am.n_outputs)))
    return am
