"""Local-view template matching, the classic robotics baseline (RatSLAM, ViTa-SLAM).

Images are turned into small grey-scale templates (luminance, area-averaged down-sampling) and
compared by the mean absolute difference of intensities over small horizontal shifts (+-5 px
by default), keeping the best shift. Optionally a tactile distance (mean absolute difference of
the tactile vectors) is added, ViTa-SLAM style::

    d = visual_error / visual_scale + tactile_weight * tactile_error

(ViTa-SLAM divides the visual error by 0.25: ``visual_scale=0.25``). The distance matrices go
straight into the analysis code, e.g.::

    D = TemplateMatcher().distances({"visual": images})          # (n, n) within one set
    rsa(D, pose_rdm(poses))
    ViewCellMemory(threshold=0.06, metric="precomputed").run(D, poses)   # new template > 0.06
    place_recognition_roc(matcher.distances(q, r), poses_q, None, poses_r, metric="precomputed")
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from scipy.spatial.distance import cdist

from multipred._validation import check_array, check_positive_float, check_positive_int
from multipred.baselines._templates_kernels import shifted_mad_kernel, shifted_mad_numpy

#: the paper's camera frames: 45 rows, 80 columns, RGB
IMAGE_SHAPE = (45, 80, 3)
_LUMA = np.array([0.299, 0.587, 0.114])


def _area_weights(n_in: int, n_out: int) -> np.ndarray:
    """``(n_out, n_in)`` matrix averaging input pixels over each output pixel's footprint."""
    edges = np.linspace(0.0, n_in, n_out + 1)
    lo, hi = edges[:-1, None], edges[1:, None]
    px = np.arange(n_in)[None, :]
    overlap = np.clip(np.minimum(hi, px + 1) - np.maximum(lo, px), 0.0, None)
    return overlap / (hi - lo)


def _as_images(images, image_shape, name: str) -> np.ndarray:
    """Validate images and return them as (n, H, W) float64 grey in [0, 1]."""
    arr = check_array(images, name)
    if arr.ndim == 2:  # flattened (n, H*W*C) rows, the project's "visual" modality layout
        size = int(np.prod(image_shape))
        if arr.shape[1] != size:
            raise ValueError(f"{name} is 2-D, so it must hold flattened images of shape "
                             f"{tuple(image_shape)} ({size} values a row), got {arr.shape}")
        arr = arr.reshape((arr.shape[0], *image_shape))
    if arr.ndim not in (3, 4) or (arr.ndim == 4 and arr.shape[3] not in (1, 3)):
        raise ValueError(f"{name} must be (n, H, W, 3) colour, (n, H, W) grey or (n, H*W*C) "
                         f"flattened images, got shape {arr.shape}")
    if arr.dtype == np.uint8:
        x = arr.astype(np.float64) / 255.0
    else:
        x = arr.astype(np.float64)
        lo, hi = float(x.min()), float(x.max())
        if lo < -1e-6 or hi > 1.0 + 1e-6:
            raise ValueError(f"{name} must be uint8 or float in [0, 1], got values in "
                             f"[{lo:.4g}, {hi:.4g}]")
    if x.ndim == 4:
        x = x @ _LUMA if x.shape[3] == 3 else x[..., 0]
    return x


def grey_templates(images, size=(22, 40), *, image_shape=IMAGE_SHAPE) -> np.ndarray:
    """Grey-scale, down-sampled templates of a stack of images.

    Parameters
    ----------
    images : array_like
        ``(n, H, W, 3)`` RGB (uint8, or float in [0, 1]), ``(n, H, W)`` grey, or
        ``(n, H*W*C)`` flattened rows in H, W, C order (with ``image_shape``).
    size : (int, int)
        Template ``(height, width)`` in pixels, at most the image size. Each template pixel is
        the area average of the luminance (0.299 R + 0.587 G + 0.114 B) under it.
    image_shape : tuple
        Shape of one image when ``images`` is flattened.

    Returns
    -------
    ndarray, shape (n, height, width), float32 in [0, 1]
    """
    x = _as_images(images, image_shape, "images")
    h_out, w_out = _check_size(size)
    _, H, W = x.shape
    if h_out > H or w_out > W:
        raise ValueError(f"size {(h_out, w_out)} must not exceed the image size {(H, W)}")
    Rh, Rw = _area_weights(H, h_out), _area_weights(W, w_out)
    return (Rh @ (x @ Rw.T)).astype(np.float32)


def _check_size(size) -> tuple[int, int]:
    try:
        h, w = size
    except (TypeError, ValueError):
        raise ValueError(f"size must be (height, width), got {size!r}") from None
    return check_positive_int(h, "size[0] (height)"), check_positive_int(w, "size[1] (width)")


def template_distance_matrix(Q, R=None, *, shift: int = 5, use_numba: bool = True) -> np.ndarray:
    """Shifted mean absolute difference between two stacks of templates.

    Parameters
    ----------
    Q : ndarray, shape (n_q, h, w)
    R : ndarray, shape (n_r, h, w), optional
        None: within ``Q`` (symmetric, zero diagonal).
    shift : int
        Largest horizontal shift in template pixels (below the width).
    use_numba : bool
        Use the compiled kernel (default) or its plain-NumPy twin.

    Returns
    -------
    ndarray, shape (n_q, n_r), float32
    """
    Q = check_array(Q, "Q", ndim=3, dtype=np.float32)
    Rm = Q if R is None else check_array(R, "R", ndim=3, dtype=np.float32)
    if Rm.shape[1:] != Q.shape[1:]:
        raise ValueError(f"templates must have the same size, got {Q.shape[1:]} and "
                         f"{Rm.shape[1:]}")
    shift = check_positive_int(shift, "shift", minimum=0)
    if shift >= Q.shape[2]:
        raise ValueError(f"shift must be smaller than the template width {Q.shape[2]}, "
                         f"got {shift}")
    if use_numba:
        out = np.empty((Q.shape[0], Rm.shape[0]))
        shifted_mad_kernel(np.ascontiguousarray(Q), np.ascontiguousarray(Rm), shift,
                           R is None, out)
    else:
        out = shifted_mad_numpy(Q, Rm, shift)
    if R is None:
        np.fill_diagonal(out, 0.0)
    return out.astype(np.float32)


def template_distances(images_query, images_ref=None, *, tactile_query=None, tactile_ref=None,
                       shift: int = 5, size=(22, 40), visual_scale: float = 1.0,
                       tactile_weight: float = 0.0, image_shape=IMAGE_SHAPE,
                       use_numba: bool = True) -> np.ndarray:
    """Template-matching distances between query and reference views (function form).

    Parameters
    ----------
    images_query : array_like or None
        Query images (see :func:`grey_templates`); None for tactile-only matching.
    images_ref : array_like, optional
        Reference images; None (with ``tactile_ref`` None too) gives the within-set matrix
        of the query views.
    tactile_query, tactile_ref : array_like, shape (n, d), optional
        Tactile vectors (e.g. the 72-value whisker vector), needed when ``tactile_weight > 0``.
    shift : int
        Largest horizontal shift in template pixels (RatSLAM / ViTa-SLAM: 5).
    size : (int, int)
        Template ``(height, width)``.
    visual_scale : float
        The visual error is divided by this (ViTa-SLAM: 0.25).
    tactile_weight : float
        Weight of the tactile mean absolute difference (0: vision only).
    image_shape : tuple
        Shape of one image when images are flattened rows.
    use_numba : bool
        Compiled kernel (default) or the plain-NumPy twin.

    Returns
    -------
    ndarray, shape (n_query, n_ref), float32
        ``visual / visual_scale + tactile_weight * tactile``; within one set: symmetric with a
        zero diagonal.

    Notes
    -----
    Memory ``O(n_query n_ref)`` float32 plus the templates; time
    ``O(n_query n_ref (2 shift + 1) h w)``.
    """
    visual_scale = check_positive_float(visual_scale, "visual_scale")
    tactile_weight = check_positive_float(tactile_weight, "tactile_weight", allow_zero=True)
    within = images_ref is None and tactile_ref is None
    use_visual = images_query is not None
    use_tactile = tactile_weight > 0
    if not use_visual and not use_tactile:
        raise ValueError("nothing to match: give images, or tactile vectors with "
                         "tactile_weight > 0")
    total = None
    n_q = n_r = None
    if use_visual:
        Q = grey_templates(images_query, size, image_shape=image_shape)
        if within:
            R = None
        elif images_ref is None:
            raise ValueError("images_ref is required when the query has images and a reference "
                             "set is given")
        else:
            R = grey_templates(images_ref, size, image_shape=image_shape)
        total = template_distance_matrix(Q, R, shift=shift, use_numba=use_numba).astype(
            np.float64) / visual_scale
        n_q, n_r = total.shape
    if use_tactile:
        if tactile_query is None or (not within and tactile_ref is None):
            raise ValueError("tactile_weight > 0 needs tactile_query (and tactile_ref for a "
                             "reference set)")
        tq = check_array(tactile_query, "tactile_query", ndim=2, dtype=np.float64)
        tr = tq if within else check_array(tactile_ref, "tactile_ref", ndim=2, dtype=np.float64)
        if tr.shape[1] != tq.shape[1]:
            raise ValueError(f"tactile_query and tactile_ref must have the same width, got "
                             f"{tq.shape[1]} and {tr.shape[1]}")
        if n_q is not None and (tq.shape[0], tr.shape[0]) != (n_q, n_r):
            raise ValueError(f"tactile vectors ({tq.shape[0]} query, {tr.shape[0]} reference) "
                             f"must match the images ({n_q} query, {n_r} reference)")
        tact = cdist(tq, tr, "cityblock") / tq.shape[1]
        total = tactile_weight * tact if total is None else total + tactile_weight * tact
    if within:
        np.fill_diagonal(total, 0.0)
    return total.astype(np.float32)


class TemplateMatcher:
    """RatSLAM / ViTa-SLAM style local-view template matcher (estimator-like).

    Parameters
    ----------
    shift : int
        Largest horizontal shift in template pixels (default 5, as in RatSLAM and ViTa-SLAM).
    size : (int, int)
        Template ``(height, width)`` (default 22 x 40, half the 45 x 80 camera frames).
    visual_scale : float
        Divides the visual error (ViTa-SLAM: 0.25; default 1, the raw mean absolute difference,
        so that RatSLAM / ViTa-SLAM match thresholds of 0.03 to 0.085 keep their meaning).
    tactile_weight : float
        Weight of the tactile mean absolute difference; 0 (default) matches vision only.
    image_shape : tuple
        Shape of one image when the visual modality comes as flattened rows.
    use_numba : bool
        Compiled kernel (default) or its plain-NumPy twin.

    Examples
    --------
    >>> m = TemplateMatcher(shift=5, tactile_weight=1.0, visual_scale=0.25)
    >>> D = m.distances({"visual": imgs_q, "tactile": tact_q},
    ...                 {"visual": imgs_r, "tactile": tact_r})  # doctest: +SKIP
    """

    def __init__(self, shift: int = 5, size=(22, 40), *, visual_scale: float = 1.0,
                 tactile_weight: float = 0.0, image_shape=IMAGE_SHAPE, use_numba: bool = True):
        self.shift = check_positive_int(shift, "shift", minimum=0)
        self.size = _check_size(size)
        self.visual_scale = check_positive_float(visual_scale, "visual_scale")
        self.tactile_weight = check_positive_float(tactile_weight, "tactile_weight",
                                                   allow_zero=True)
        self.image_shape = tuple(image_shape)
        self.use_numba = bool(use_numba)

    def templates(self, images) -> np.ndarray:
        """The ``(n, height, width)`` grey templates of ``images``."""
        return grey_templates(images, self.size, image_shape=self.image_shape)

    @staticmethod
    def _split(views, name: str):
        if isinstance(views, Mapping):
            unknown = [k for k in views if k not in ("visual", "tactile")]
            if unknown:
                raise ValueError(f"{name} may hold 'visual' and 'tactile', got {unknown}")
            return views.get("visual"), views.get("tactile")
        return views, None

    def distances(self, query, reference=None) -> np.ndarray:
        """Distances between query views and reference views (or within the query set).

        Parameters
        ----------
        query : dict or array_like
            ``{"visual": images, "tactile": (n, d)}`` (either may be absent), or bare images.
        reference : dict or array_like, optional
            Same form; None gives the within-set ``(n, n)`` matrix of ``query``.

        Returns
        -------
        ndarray, shape (n_query, n_ref), float32
        """
        vq, tq = self._split(query, "query")
        if reference is None:
            vr = tr = None
        else:
            vr, tr = self._split(reference, "reference")
            if (vq is None) != (vr is None):
                raise ValueError("query and reference must both have images, or both lack them")
        if self.tactile_weight == 0 and vq is None:
            raise ValueError("this matcher has tactile_weight=0, so it needs images")
        return template_distances(vq, vr, tactile_query=tq if self.tactile_weight else None,
                                  tactile_ref=tr if self.tactile_weight else None,
                                  shift=self.shift, size=self.size,
                                  visual_scale=self.visual_scale,
                                  tactile_weight=self.tactile_weight,
                                  image_shape=self.image_shape, use_numba=self.use_numba)

    def __repr__(self) -> str:
        return (f"TemplateMatcher(shift={self.shift}, size={self.size}, "
                f"visual_scale={self.visual_scale}, tactile_weight={self.tactile_weight})")
