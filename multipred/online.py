"""Online place recognition: one sample at a time through a MultiPredNet and a view-cell memory.

::

    from multipred.online import OnlineLocaliser
    loc = OnlineLocaliser(net, threshold=0.036, max_iter=5)
    r = loc.step({"visual": v, "tactile": t})      # any subset of the modalities
    r.z, r.cell, r.is_relocalisation, r.n_iter, r.latency

The options that make a sample cheap (each can be switched off; ``docs/online.md`` has their
measured effect):

* ``warm_start``: start from the previous sample's causes (consecutive whisks see nearly the
  same scene) instead of ``cause_init``;
* ``amortised``: start from a linear bottom-up guess of every layer's causes
  (:meth:`MultiPredNet.fit_amortiser`); with ``warm_start`` as well, the candidate of lower
  energy on the available modalities is the start;
* ``max_iter`` / ``tol``: at most ``max_iter`` updates, stopping early on the authors'
  per-layer criteria (``"reference"``), exactly as :meth:`MultiPredNet.transform`.

The steps are the package's inference engine (:mod:`multipred.pcn.engine`), the same that
``fit`` and ``transform`` drive; with ``warm_start=False`` and ``amortised=False`` a stream
gives exactly what ``net.transform`` gives the batch. :mod:`multipred.runtime` runs the same
loop from an exported file with NumPy alone.
"""

from __future__ import annotations

from multipred.pcn._ops import numba_threads
from multipred.pcn.engine import Engine, criteria
from multipred.pcn.model import MultiPredNet
from multipred.runtime import LocaliserBase, StepResult

__all__ = ["OnlineLocaliser", "StepResult"]


class OnlineLocaliser(LocaliserBase):
    """A robot's loop over a trained :class:`~multipred.pcn.MultiPredNet`.

    Parameters
    ----------
    net : MultiPredNet
        A trained model. Its weights are read as they are now: train it further and make a new
        localiser.
    threshold : float or None
        View-cell novelty threshold on the 1 - Pearson distance of the representations (the
        semantics of :class:`multipred.analysis.ViewCellMemory`, which holds the cells); None
        switches the memory off.
    warm_start : bool
        Start each sample from the previous sample's causes.
    amortised : bool
        Start from ``net.amortiser_`` (see :meth:`MultiPredNet.fit_amortiser`).
    max_iter : int
        Most inference updates per sample (0: the start is the answer; needs a start).
    tol : "reference", float or dict
        Early stopping, as for :meth:`MultiPredNet.transform`.
    preprocessor : multipred.data.Preprocessor, optional
        Enables ``step(..., raw=True)`` (raw uint8 image, raw tactile vector, raw ranges).
    slam : multipred.slam.RatSLAM, optional
        A SLAM back-end after inference: ``step(sample, odometry=...)`` then gives
        ``r.map_pose`` and ``r.is_loop_closure``.
    """

    def __init__(self, net, threshold=None, warm_start=True, amortised=True, max_iter=500,
                 tol="reference", preprocessor=None, slam=None):
        if not isinstance(net, MultiPredNet):
            raise ValueError(f"net must be a MultiPredNet, got {type(net).__name__}")
        net._checked_weights()
        self.net = net
        self._engine = Engine(net)
        self._crit = criteria(net, tol)
        pre = None
        if preprocessor is not None:
            preprocessor._check_fitted()
            pre = {"modalities": dict(preprocessor.states_)}  # every sense's, by kind
        spec = {"modalities": net.modalities, "latent": net.latent,
                "input_dims": dict(net.input_dims_), "cause_init": net.cause_init,
                "cause_lr": dict(net._cause_lr), "slope": net._slope, "criteria": self._crit,
                "weights": net.weights, "latent_weights": net.latent_weights,
                "amortiser": net.amortiser_, "preprocessing": pre}
        super().__init__(spec, threshold=threshold, warm_start=warm_start, amortised=amortised,
                         max_iter=max_iter, slam=slam)

    def _refine(self, x, present, start):
        eng = self._engine
        st = None if start is None else eng.state_from(start, 1)
        with numba_threads(self.net.n_threads):
            out, n_iter, conv = eng.infer(x, present, self.max_iter, self._crit, 1, st)
        return {"latent": out.z, "causes": out.c}, int(n_iter[0]), bool(conv[0])


def replay(localiser, samples, poses=None, progress=False, desc="localise", odometry=None):
    """Feed a sequence to ``localiser`` one sample at a time; return every :class:`StepResult`.

    Parameters
    ----------
    localiser : LocaliserBase
        An :class:`OnlineLocaliser` or a :class:`multipred.runtime.Localiser`.
    samples : dict
        Modality -> ``(n, d_m)`` (preprocessed) inputs, in presentation order.
    poses : array_like, shape (n, 3), optional
    progress : bool
        Show a progress bar.
    odometry : array_like, shape (n, 3), optional
        Cumulative odometry per sample (needed when the localiser has a SLAM back-end).
    """
    from multipred._progress import progress as bar

    n = next(iter(samples.values())).shape[0]
    out = []
    for i in bar(range(n), enable=progress, desc=desc, unit="sample"):
        out.append(localiser.step({m: a[i] for m, a in samples.items()},
                                  None if poses is None else poses[i],
                                  odometry=None if odometry is None else odometry[i]))
    return out
