"""A robot's place-recognition loop from an exported model file, importing NumPy alone.

::

    from multipred.runtime import load
    loc = load("whiskeye.npz", threshold=0.036, max_iter=5)  # from `multipred export`
    for image, tactile in sensors:                     # one whisk at a time
        r = loc.step({"visual": image, "tactile": tactile}, raw=True)
        if r.is_relocalisation:
            print("back at the place of view cell", r.cell)

The file (format ``"multipred.Runtime"``, version 1, written by :func:`multipred.export.
export_model`) holds the weights (float16 or float32; computation is always float32), the
cause learning rates, the stopping criteria, the preprocessing (image scaling, the training
set's tactile min-max scaler) and, if fitted, the amortised first guess. :class:`Localiser` is
the same loop as :class:`multipred.online.OnlineLocaliser` (they share this module's
:class:`LocaliserBase`); only the inference steps differ: plain NumPy here, the package's
engine (Numba kernels) there.

Nothing here imports Numba, SciPy, tqdm or torch.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from multipred._io import FileFormatError, load_npz
from multipred._kinds import bounded_input, image_input, range_input
from multipred._validation import check_image_shape
from multipred.analysis.viewcells import ViewCellEvent, ViewCellMemory
from multipred.pcn import _numpy_ops as _np_ops
from multipred.pcn.amortiser import amortiser_from_arrays

FORMAT = "multipred.Runtime"
FORMAT_VERSION = 2  # 2: the preprocessing of every modality (files of version 1 load)
#: the inputs' storage dtypes an exported file may use
STORAGE_DTYPES = ("float16", "float32")


@dataclass
class StepResult:
    """What one :meth:`LocaliserBase.step` gives.

    Attributes
    ----------
    z : ndarray, shape (latent,)
        The representation (latent causes) of the sample.
    cell : int
        View cell of the sample (new or matched); -1 when the memory is off.
    is_relocalisation : bool
        The sample matched a stored view cell.
    n_iter : int
        Inference updates made.
    converged : bool
        The stopping criteria were met (rather than ``max_iter`` reached).
    start : str
        Where inference started: ``"cause_init"``, ``"warm"`` (previous sample's causes) or
        ``"amortised"`` (the amortised guess).
    latency : float
        Seconds spent in :meth:`~LocaliserBase.step` (checks, guess, inference, memory).
    distance : float
        Correlation distance to the nearest stored cell (inf for the first sample, NaN when the
        memory is off).
    event : ViewCellEvent or None
        The memory's full record of the sample.
    map_pose : ndarray, shape (3,) or None
        With a SLAM back-end: the robot's pose in the map (x, y in m, theta in rad).
    is_loop_closure : bool
        With a SLAM back-end: this step closed a loop.
    slam : multipred.slam.SLAMStep or None
        The back-end's full record of the step.
    """

    z: np.ndarray
    cell: int
    is_relocalisation: bool
    n_iter: int
    converged: bool
    start: str
    latency: float
    distance: float
    event: ViewCellEvent | None = None
    map_pose: np.ndarray | None = None
    is_loop_closure: bool = False
    slam: object = None


class LocaliserBase:
    """One sample at a time: a start (warm, amortised or constant), inference, a view cell.

    Subclasses give the weights and implement :meth:`_refine` (the inference steps).

    Parameters
    ----------
    spec : dict
        ``modalities`` (name -> layer sizes), ``latent``, ``input_dims``, ``cause_init``,
        ``cause_lr`` (name and ``"latent"`` -> rate), ``slope``, ``criteria`` (name -> array of
        per-layer criteria, module layers then latent -> top), ``weights``, ``latent_weights``,
        ``amortiser`` (or None), ``preprocessing`` (or None: a dict whose ``"modalities"``
        maps a modality name to its state, ``{"kind": "image", "shape": (H, W, C)}`` or
        ``{"kind": "bounded" | "range", "min": ..., "max": ...}``).
    threshold : float or None
        View-cell novelty threshold on the 1 - Pearson distance (None: no memory).
    warm_start : bool
        Start from the previous sample's causes.
    amortised : bool
        Start from the amortised guess. With ``warm_start`` too, both candidates are scored by
        the energy of the available modalities and the lower one is the start.
    max_iter : int
        Most inference updates per sample (0 allowed with ``amortised``: the start, the
        amortised guess or the lower-energy warm start, is the answer).
    slam : multipred.slam.RatSLAM, optional
        A SLAM back-end run on every representation after inference; ``step`` then needs
        ``odometry`` and gives ``map_pose`` and ``is_loop_closure``.
    """

    def __init__(self, spec, *, threshold=None, warm_start=True, amortised=True, max_iter=500,
                 slam=None):
        self.modalities = spec["modalities"]
        self.latent = spec["latent"]
        self.input_dims = spec["input_dims"]
        self._spec = spec
        self.amortiser = spec.get("amortiser")
        self.warm_start = bool(warm_start)
        self.amortised = bool(amortised)
        if self.amortised and self.amortiser is None:
            raise ValueError("amortised=True needs an amortised first guess, and this model "
                             "has none: 'multipred train' fits one (unless --no-amortise), "
                             "'multipred export --amortise DATA' or "
                             "net.fit_amortiser(training_data) adds one; or pass "
                             "amortised=False (--no-amortised)")
        if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) \
                or max_iter < 0:
            raise ValueError(f"max_iter must be an integer >= 0, got {max_iter!r}")
        if max_iter == 0 and not self.amortised:
            raise ValueError("max_iter=0 needs amortised=True (without the amortised guess "
                             "the first sample has no start, and a warm start alone would "
                             "keep the constant cause_init)")
        self.max_iter = int(max_iter)
        self.threshold = threshold
        self.memory = None if threshold is None else ViewCellMemory(threshold=threshold)
        if slam is not None and (isinstance(slam, type) or not hasattr(slam, "pose_cells")):
            raise ValueError(f"slam must be a multipred.slam.RatSLAM instance, got {slam!r}")
        self.slam = slam
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self):
        """Forget the previous sample's causes, every view cell and the SLAM map."""
        self._prev = None
        self.n_steps = 0
        if self.memory is not None:
            self.memory.reset()
        if self.slam is not None:
            self.slam.reset()
        return self

    # ------------------------------------------------------------------ inputs
    def preprocess(self, sample) -> dict:
        """Raw sensor values -> model input, with the stored preprocessing.

        Each modality by its kind (:mod:`multipred._kinds`): an ``image`` (``"visual"``) is a
        uint8 frame ``(H, W, 3)`` (or its flattening) -> float32 in [0, 1]; a ``bounded``
        vector (``"tactile"``, the raw 72 values) -> the training set's min-max scaling; a
        ``range`` vector (``"range"``, 9 distances in metres) -> clipped to the sensor's range
        and scaled to [0, 1]. Modalities without stored preprocessing pass unchanged.
        """
        pre = self._spec.get("preprocessing")
        if pre is None:
            raise ValueError("raw=True needs the preprocessing, which this model does not hold "
                             "(export a trained-model folder, or give preprocessed input)")
        self._check_names(sample)
        states = pre["modalities"]
        out = {}
        for m, v in sample.items():
            a = np.asarray(v)
            state = states.get(m)
            if state is None:
                out[m] = a
            elif state["kind"] == "image":
                out[m] = image_input(_raw_image(a, state["shape"], f"sample[{m!r}]")[None])[0]
            else:
                lo = state["min"]
                t = a.reshape(-1)
                width = self.input_dims[m]
                if t.size != width:
                    raise ValueError(f"sample[{m!r}] must hold {width} raw values, got shape "
                                     f"{a.shape}")
                if np.shape(lo) not in ((), (width,)):
                    raise ValueError(f"the stored preprocessing of {m!r} holds {np.size(lo)} "
                                     f"values, the model's input {width}")
                scale = bounded_input if state["kind"] == "bounded" else range_input
                out[m] = scale(t[None], lo, state["max"])[0]
        return out

    def _check_names(self, sample):
        """``sample`` is a non-empty mapping of the model's modality names."""

        if not isinstance(sample, Mapping) or not sample:
            raise ValueError("sample must be a non-empty dict modality -> 1-D array, got "
                             f"{type(sample).__name__ if not isinstance(sample, Mapping) else '{}'}")
        unknown = [m for m in sample if m not in self.modalities]
        if unknown:
            raise ValueError(f"sample has unknown modality name(s) {unknown}; the model has "
                             f"{list(self.modalities)}")

    def _check_sample(self, sample):
        self._check_names(sample)
        dt = self._spec["weights"][next(iter(self.modalities))][0].dtype
        x, present = {}, []
        for m in self.modalities:
            d = self.input_dims[m]
            if m not in sample:
                x[m] = np.zeros((1, d), dt)
                continue
            a = np.asarray(sample[m])
            if a.dtype.kind not in "fiub":
                raise ValueError(f"sample[{m!r}] must hold numbers, got dtype {a.dtype}")
            if a.size != d or a.ndim > 2 or (a.ndim == 2 and a.shape[0] != 1):
                raise ValueError(f"sample[{m!r}] must be ONE sample of {d} values (shape "
                                 f"({d},) or (1, {d})), got shape {a.shape}")
            a = np.ascontiguousarray(a.reshape(1, d), dtype=dt)
            if not np.all(np.isfinite(a)):
                raise ValueError(f"sample[{m!r}] holds NaN or infinite values")
            x[m] = a
            present.append(m)
        return x, present

    # ------------------------------------------------------------------ one sample
    def step(self, sample, pose=None, raw=False, odometry=None) -> StepResult:
        """Localise ONE sample.

        Parameters
        ----------
        sample : dict
            Modality -> one sample's values (any non-empty subset of the modalities: a
            missing one is a sensor drop-out).
        pose : array_like, shape (3,), optional
            The robot's pose estimate ``(x, y, theta)``, stored with a new view cell (zeros
            when not given).
        raw : bool
            ``sample`` holds raw sensor values (uint8 image, raw tactile vector); apply the
            stored preprocessing first (see :meth:`preprocess`).
        odometry : array_like, shape (3,)
            The robot's cumulative odometry pose (x, y, theta); required with a SLAM back-end.

        Returns
        -------
        StepResult
        """
        t0 = time.perf_counter()
        if self.slam is not None:
            if odometry is None:
                raise ValueError("odometry is required with a SLAM back-end: pass "
                                 "step(sample, odometry=(x, y, theta))")
            odometry = np.asarray(odometry, dtype=np.float64)
            if odometry.shape != (3,) or not np.all(np.isfinite(odometry)):
                raise ValueError(f"odometry must be 3 finite numbers (x, y, theta), got "
                                 f"shape {odometry.shape}")
        if raw:
            sample = self.preprocess(sample)
        x, present = self._check_sample(sample)
        start, kind = self._start(x, present)
        if self.max_iter == 0:
            causes, n_iter, conv = start, 0, False
        else:
            causes, n_iter, conv = self._refine(x, present, start)
        z = causes["latent"][0]
        if not np.all(np.isfinite(z)):
            raise ValueError("inference diverged (non-finite causes); lower the cause "
                             "learning rates of the model")
        if self.warm_start:
            self._prev = causes
        cell, reloc, dist, ev = -1, False, float("nan"), None
        if self.memory is not None:
            p = np.zeros(3) if pose is None else pose
            ev = self.memory.observe(z.astype(np.float64), p)
            cell, reloc, dist = ev.cell, ev.is_relocalisation, ev.distance
        s = None if self.slam is None else self.slam.step(z.astype(np.float64), odometry)
        self.n_steps += 1
        return StepResult(z=z.copy(), cell=int(cell), is_relocalisation=bool(reloc),
                          n_iter=int(n_iter), converged=bool(conv), start=kind,
                          latency=time.perf_counter() - t0, distance=float(dist), event=ev,
                          map_pose=None if s is None else s.pose,
                          is_loop_closure=bool(s is not None and s.is_loop_closure), slam=s)

    def result(self):
        """The view-cell memory's :class:`~multipred.analysis.ViewCellResult` so far."""
        if self.memory is None:
            raise ValueError("the view-cell memory is off (threshold=None)")
        return self.memory.result()

    def _start(self, x, present):
        """The starting causes (dict like ``infer``'s output, 1 row) and their origin."""
        cands = []
        if self.amortised:
            cands.append(("amortised", self.amortiser.predict(
                {m: x[m] for m in present}, dtype=x[present[0]].dtype)))
        if self.warm_start and self._prev is not None:
            cands.append(("warm", self._prev))
        if not cands:
            return None, "cause_init"
        if len(cands) == 1:
            return cands[0][1], cands[0][0]
        e = self.energies(x, present, [c for _k, c in cands])
        k = int(np.argmin(e))
        return cands[k][1], cands[k][0]

    def energies(self, x, present, candidates) -> np.ndarray:
        """Energy of each candidate start over the available modalities (NumPy, one batch).

        Counted: every layer of each present modality and its latent -> top error (the terms
        inference on this sample descends).
        """
        W, Wz = self._spec["weights"], self._spec["latent_weights"]
        slope = self._spec["slope"]
        k = len(candidates)
        total = np.zeros(k)
        for m in present:
            cs = [np.concatenate([c["causes"][m][i] for c in candidates])
                  for i in range(len(self.modalities[m]))]
            z = np.concatenate([c["latent"] for c in candidates])
            for i, Wi in enumerate(W[m]):
                target = np.repeat(x[m], k, axis=0) if i == 0 else cs[i - 1]
                total += _sse(target, cs[i] @ Wi, slope)
            total += _sse(cs[-1], z @ Wz[m], slope)
        return total

    def _refine(self, x, present, start):  # pragma: no cover - abstract
        raise NotImplementedError


def _raw_image(a, shape, name) -> np.ndarray:
    """One raw frame (or its flattening), checked against the stored ``(height, width,
    channels)``; ``name`` names it in the messages."""
    if a.ndim == 4 and a.shape[0] == 1:
        a = a[0]
    if a.ndim == 3:
        check_image_shape(a.shape, shape, name)
    elif a.ndim != 1:
        raise ValueError(f"{name} must be one raw image of shape {tuple(shape)} "
                         f"(height, width, channels) or its flattening, got shape {a.shape}")
    return a


def _sse(target, a, slope):
    e = target - np.where(a > 0, a, slope * a)
    return np.einsum("ij,ij->i", e, e, dtype=np.float64)


class Localiser(LocaliserBase):
    """:class:`LocaliserBase` with inference in plain NumPy (the runtime); see :func:`load`."""

    def __init__(self, spec, *, threshold=None, warm_start=True, amortised=True, max_iter=500,
                 tol="reference", slam=None):
        self._crit = _criteria(spec, tol)
        super().__init__(spec, threshold=threshold, warm_start=warm_start, amortised=amortised,
                         max_iter=max_iter, slam=slam)
        if self.slam is not None:  # the runtime's pose cells run in NumPy
            self.slam.pose_cells.set_backend("numpy")
        dt = np.float32
        self._lr = {k: dt(v) for k, v in spec["cause_lr"].items()}
        self._slope = dt(spec["slope"])
        self._buffers()

    def _buffers(self):
        dt = np.float32
        self._a, self._e, self._dd, self._sse, self._back = {}, {}, {}, {}, {}
        self._az, self._ez, self._ddz, self._ssez, self._backz = {}, {}, {}, {}, {}
        for m, sizes in self.modalities.items():
            widths = [self.input_dims[m]] + list(sizes[:-1])
            self._a[m] = [np.empty((1, w), dt) for w in widths]
            self._e[m] = [np.empty((1, w), dt) for w in widths]
            self._dd[m] = [np.empty((1, w), dt) for w in widths]
            self._sse[m] = [np.empty(1, np.float64) for _ in widths]
            self._back[m] = [np.empty((1, s), dt) for s in sizes]
            self._az[m] = np.empty((1, sizes[-1]), dt)
            self._ez[m] = np.empty((1, sizes[-1]), dt)
            self._ddz[m] = np.empty((1, sizes[-1]), dt)
            self._ssez[m] = np.empty(1, np.float64)
            self._backz[m] = np.empty((1, self.latent), dt)
        self._acc = np.empty((1, self.latent), dt)

    def _refine(self, x, present, start):
        dt = np.float32
        if start is None:
            v = dt(self._spec["cause_init"])
            c = {m: [np.full((1, s), v) for s in sizes] for m, sizes in self.modalities.items()}
            z = np.full((1, self.latent), v)  # float32, as v
        else:
            c = {m: [np.array(a, dt) for a in start["causes"][m]] for m in self.modalities}
            z = np.array(start["latent"], dt)
        check = any(np.any(v > 0) for v in self._crit.values())
        n_iter, met = 0, False
        with np.errstate(over="ignore", invalid="ignore"):
            for it in range(1, self.max_iter + 1):
                self._errors(c, z, x)
                met = check and self._met(present)
                self._update(c, z, present)
                n_iter = it
                if met:
                    break
        return {"latent": z, "causes": c}, n_iter, bool(met)

    def _errors(self, c, z, x):
        W, Wz, slope = self._spec["weights"], self._spec["latent_weights"], self._slope
        for m, sizes in self.modalities.items():
            cs = c[m]
            for i in range(len(sizes)):
                target = x[m] if i == 0 else cs[i - 1]
                np.matmul(cs[i], W[m][i], out=self._a[m][i])
                _np_ops.act_error(self._a[m][i], target, slope, self._e[m][i], self._dd[m][i],
                                  self._sse[m][i])
                np.matmul(self._dd[m][i], W[m][i].T, out=self._back[m][i])
            np.matmul(z, Wz[m], out=self._az[m])
            _np_ops.act_error(self._az[m], cs[-1], slope, self._ez[m], self._ddz[m],
                              self._ssez[m])
            np.matmul(self._ddz[m], Wz[m].T, out=self._backz[m])

    def _met(self, present):
        for m, sizes in self.modalities.items():
            cm = self._crit[m]
            if m in present:  # a missing modality's own layers are exempt
                widths = [self.input_dims[m]] + list(sizes[:-1])
                for i, w in enumerate(widths):
                    if not self._sse[m][i][0] / w < cm[i]:
                        return False
            if not self._ssez[m][0] / sizes[-1] < cm[-1]:
                return False
        return True

    def _update(self, c, z, present):
        for m, sizes in self.modalities.items():
            lr = self._lr[m]
            for i in range(len(sizes)):
                above = self._e[m][i + 1] if i + 1 < len(sizes) else self._ez[m]
                _np_ops.update_causes(c[m][i], lr, self._back[m][i], above)
        acc = self._acc
        for j, m in enumerate(present):
            if j == 0:
                acc[...] = self._backz[m]
            else:
                acc += self._backz[m]
        _np_ops.update_latent(z, self._lr["latent"], acc)


def _criteria(spec, tol):
    """``"reference"`` (the file's stored criteria), one number for every layer, or a dict."""
    mods = spec["modalities"]
    if isinstance(tol, str):
        if tol != "reference":
            raise ValueError(f"tol must be 'reference', a number >= 0 or a dict, got {tol!r}")
        return {m: np.asarray(spec["criteria"][m], np.float64) for m in mods}
    if isinstance(tol, Mapping):
        extra = [k for k in tol if k not in mods]
        missing = [k for k in mods if k not in tol]
        if extra or missing:
            raise ValueError(f"tol dict must give criteria for exactly the modalities "
                             f"{list(mods)}; unknown {extra}, missing {missing}")
        out = {}
        for m, sizes in mods.items():
            v = np.asarray(tol[m], np.float64).reshape(-1)
            if v.shape != (len(sizes) + 1,) or not np.all(np.isfinite(v)) or np.any(v < 0):
                raise ValueError(f"tol[{m!r}] must hold {len(sizes) + 1} finite numbers >= 0")
            out[m] = v
        return out
    if isinstance(tol, bool) or not isinstance(tol, (int, float, np.floating, np.integer)) \
            or not np.isfinite(tol) or tol < 0:
        raise ValueError(f"tol must be 'reference', a finite number >= 0 or a dict, got {tol!r}")
    return {m: np.full(len(s) + 1, float(tol)) for m, s in mods.items()}


# ---------------------------------------------------------------------- the file
def read_spec(path) -> dict:
    """Read an exported file into the ``spec`` dict of :class:`LocaliserBase` (float32 arrays).

    Returns
    -------
    dict
        The spec. Its ``preprocessing`` (None if the file holds none) maps ``"modalities"`` to
        each modality's state: an image's ``shape`` as a tuple, a bounded vector's ``min`` and
        ``max`` as float64 arrays, a range sensor's as floats; ``image_shape``,
        ``tactile_min`` and ``tactile_max`` repeat the visual and tactile entries.

    Raises
    ------
    FileNotFoundError
        No such file.
    multipred._io.FileFormatError
        Not an exported model, a newer version, or a missing / malformed entry (named).
    """
    header, arrays = load_npz(path, expected_format=FORMAT, max_version=FORMAT_VERSION)
    try:
        names = [str(m) for m in header["modality_order"]]
        sizes = {m: [int(s) for s in header["modalities"][m]] for m in names}
        latent = int(header["latent"])
        dims = {m: int(header["input_dims"][m]) for m in names}
        lr = {k: float(header["cause_lr"][k]) for k in names + ["latent"]}
        crit = {m: [float(v) for v in header["criteria"][m]] for m in names}
        spec = {"modalities": sizes, "latent": latent, "input_dims": dims,
                "cause_init": float(header["cause_init"]), "cause_lr": lr,
                "slope": float(header["slope"]), "criteria": crit,
                "dtype": str(header["dtype"])}
        pre, amort = header["preprocessing"], header["amortiser"]
    except (KeyError, TypeError, ValueError) as exc:
        raise FileFormatError(f"{path}: header is incomplete or malformed ({exc!r})") from exc
    if spec["dtype"] not in STORAGE_DTYPES:
        raise FileFormatError(f"{path}: storage dtype {spec['dtype']!r} is not one of "
                              f"{STORAGE_DTYPES}")
    for m in names:
        if len(crit[m]) != len(sizes[m]) + 1:
            raise FileFormatError(f"{path}: criteria[{m!r}] must hold {len(sizes[m]) + 1} values")

    def weight(key, shape):
        if key not in arrays:
            raise FileFormatError(f"{path}: array {key!r} is missing")
        a = arrays[key]
        if a.shape != shape:
            raise FileFormatError(f"{path}: array {key!r} has shape {a.shape}, expected {shape}")
        if a.dtype != np.dtype(spec["dtype"]):
            raise FileFormatError(f"{path}: array {key!r} has dtype {a.dtype}, expected "
                                  f"{spec['dtype']}")
        if not np.all(np.isfinite(a)):
            raise FileFormatError(f"{path}: array {key!r} holds NaN or infinite values")
        return np.ascontiguousarray(a, dtype=np.float32)

    W, Wz = {}, {}
    for i, m in enumerate(names):
        below = [dims[m]] + sizes[m][:-1]
        W[m] = [weight(f"W_{i}_{l}", (n, nb)) for l, (n, nb) in enumerate(zip(sizes[m], below))]
        Wz[m] = weight(f"Wz_{i}", (latent, sizes[m][-1]))
    spec["weights"], spec["latent_weights"] = W, Wz
    spec["amortiser"] = None if amort is None else amortiser_from_arrays(
        amort, {k: a for k, a in arrays.items() if k.startswith("A_")}, sizes, latent, dims,
        where=str(path))
    spec["preprocessing"] = None
    if pre is not None and "modalities" in pre:
        spec["preprocessing"] = _read_preprocessing(pre, dims, path)
    elif pre is not None:
        try:
            lo = np.asarray(pre["tactile_min"], np.float64)
            hi = np.asarray(pre["tactile_max"], np.float64)
            shape = tuple(int(s) for s in pre["image_shape"])
        except (KeyError, TypeError, ValueError) as exc:
            raise FileFormatError(f"{path}: preprocessing is malformed ({exc!r})") from exc
        if lo.shape != hi.shape or lo.ndim != 1 or np.any(hi < lo) or \
                ("tactile" in dims and lo.shape[0] != dims["tactile"]):
            raise FileFormatError(f"{path}: preprocessing tactile_min / tactile_max must be "
                                  "equal-length vectors with max >= min")
        if len(shape) != 3 or ("visual" in dims and int(np.prod(shape)) != dims["visual"]):
            raise FileFormatError(f"{path}: preprocessing image_shape {shape} is not a "
                                  "(height, width, channels) matching the visual input width")
        spec["preprocessing"] = {"tactile_min": lo, "tactile_max": hi, "image_shape": shape,
                                 "modalities": {
                                     "visual": {"kind": "image", "shape": shape},
                                     "tactile": {"kind": "bounded", "min": lo, "max": hi}}}
    return spec


def _read_preprocessing(pre, dims, path) -> dict:
    """The per-modality preprocessing of a version-2 file, checked against the input widths."""
    out = {"modalities": {}}
    try:
        items = dict(pre["modalities"]).items()
        for m, s in items:
            kind = str(s["kind"])
            if kind == "image":
                shape = tuple(int(v) for v in s["shape"])
                ok = len(shape) == 3 and (m not in dims or int(np.prod(shape)) == dims[m])
            elif kind in ("bounded", "range"):
                lo = np.asarray(s["min"], np.float64)
                hi = np.asarray(s["max"], np.float64)
                ok = lo.shape == hi.shape and lo.ndim == (1 if kind == "bounded" else 0) and \
                    bool(np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))) and \
                    bool(np.all(hi >= lo) if kind == "bounded" else hi > lo) and \
                    (kind == "range" or m not in dims or lo.shape[0] == dims[m])
            else:
                raise FileFormatError(f"{path}: the preprocessing of {m!r} ({kind}) is of no "
                                      "known kind (image, bounded, range)")
            if not ok:  # checked before any conversion, so the message names the modality
                raise FileFormatError(f"{path}: the preprocessing of {m!r} ({kind}) is "
                                      "malformed or does not match the model's input width")
            if kind == "image":
                state = {"kind": kind, "shape": shape}
            elif kind == "bounded":
                state = {"kind": kind, "min": lo, "max": hi}
            else:
                state = {"kind": kind, "min": float(lo), "max": float(hi)}
            out["modalities"][str(m)] = state
    except FileFormatError:  # already names the modality: not wrapped again
        raise
    except (KeyError, TypeError, ValueError) as exc:
        raise FileFormatError(f"{path}: preprocessing is malformed ({exc!r})") from exc
    states = out["modalities"]
    if "visual" in states:
        out["image_shape"] = states["visual"]["shape"]
    if "tactile" in states:
        out["tactile_min"], out["tactile_max"] = states["tactile"]["min"], states["tactile"]["max"]
    return out


def load(path, threshold=None, warm_start=True, amortised=True, max_iter=500,
         tol="reference", slam=None) -> Localiser:
    """Open an exported model (``multipred export``) as a :class:`Localiser`.

    Parameters
    ----------
    path : str or Path
    threshold, warm_start, amortised, max_iter
        See :class:`LocaliserBase`.
    tol : "reference", float or dict
        Stopping criteria on per-layer mean squared errors, as for ``MultiPredNet.transform``
        (``"reference"``: the criteria stored in the file).
    slam : multipred.slam.RatSLAM, optional
        A SLAM back-end after inference (its pose cells switched to the NumPy update, so the
        runtime needs NumPy alone); ``step`` then needs ``odometry``.

    Returns
    -------
    Localiser
        ``step(sample, pose=None, raw=False, odometry=None)`` / ``reset()``.
    """
    return Localiser(read_spec(path), threshold=threshold, warm_start=warm_start,
                     amortised=amortised, max_iter=max_iter, tol=tol, slam=slam)
