"""The registry of modalities: one place that says, for each sense, where it lives and how it is
prepared for the models.

Each :class:`Modality` names the :class:`~multipred.data.Dataset` field holding its raw values,
the kind of transform that turns them into model input (:mod:`multipred._kinds`: ``image``,
``bounded`` or ``range``), the hidden-layer sizes of its module (input side first) and whether
commands use it by default when the data hold it.

=================  ================  =========  ==============  ========
name               Dataset field     kind       hidden sizes    default
=================  ================  =========  ==============  ========
``visual``         ``visual``        image      1000, 300       yes
``tactile``        ``tactile``       bounded    50, 20          yes
``range``          ``range``         range      20, 10          yes
``visual_right``   ``visual_right``  image      1000, 300       no
=================  ================  =========  ==============  ========

The right eye is used only when asked for (``--modalities ... visual_right``): every simulated
data set holds it, and it is a second view of the same sense.

``range`` readings are clipped to the sensor's measuring range and scaled to [0, 1]; the range
is read from the data set's simulator settings (``meta["settings"]["infrared"]``, ``min_range``
and ``max_range``) and is otherwise the Sharp GP2Y0A41SK0F's 0.04 m to 0.30 m.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

#: the infrared sensors' measuring range (m) when a data set does not say
RANGE_LIMITS = (0.04, 0.30)


@dataclass(frozen=True)
class Modality:
    """One registered sense.

    Attributes
    ----------
    name : str
    field : str
        The Dataset attribute holding the raw values.
    kind : {"image", "bounded", "range"}
    layers : tuple of int
        Hidden-layer sizes of the modality's module, input side first.
    default : bool
        Used by default when the data hold it.
    """

    name: str
    field: str
    kind: str
    layers: tuple
    default: bool = True


MODALITIES = {
    "visual": Modality("visual", "visual", "image", (1000, 300)),
    "tactile": Modality("tactile", "tactile", "bounded", (50, 20)),
    "range": Modality("range", "range", "range", (20, 10)),
    "visual_right": Modality("visual_right", "visual_right", "image", (1000, 300), default=False),
}


def get_modality(name: str) -> Modality:
    """The registered modality ``name``; an unknown name is refused, listing the known ones."""
    try:
        return MODALITIES[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown modality {name!r}; the known modalities are "
                         f"{', '.join(MODALITIES)}") from None


def present(dataset, *, defaults_only: bool = False) -> list[str]:
    """Names of the registered modalities ``dataset`` holds, in the registry's order."""
    return [m.name for m in MODALITIES.values()
            if getattr(dataset, m.field, None) is not None and (m.default or not defaults_only)]


def check_modalities(names: Iterable[str], *, available: Iterable[str] | None = None,
                     where: str = "the data", option: str = "--modalities") -> list[str]:
    """``names`` as a list, refused by name if unknown, given twice or not in ``available``."""
    names = list(names)
    if not names:
        raise ValueError(f"{option} needs at least one modality name")
    for n in names:
        get_modality(n)
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"{option} names {', '.join(twice)} more than once")
    if available is not None:
        available = list(available)
        missing = [n for n in names if n not in available]
        if missing:
            raise ValueError(f"{option}: {where} has no {', '.join(missing)} (it has "
                             f"{', '.join(available) or 'none'})")
    return names


def layer_sizes(names: Iterable[str], given: dict | None = None) -> dict:
    """The profile's ``modalities`` dict (name -> hidden sizes) for ``names``, in their order:
    the sizes in ``given`` (a profile's own) where it has them, else the registry's."""
    given = given or {}
    return {n: list(given[n]) if n in given else list(get_modality(n).layers) for n in names}


def range_limits(dataset) -> tuple[float, float]:
    """The infrared sensor's ``(min, max)`` distance in metres for ``dataset``."""
    ir = (dataset.meta.get("settings") or {}).get("infrared") or {}
    try:
        lo, hi = float(ir.get("min_range", RANGE_LIMITS[0])), float(ir.get("max_range",
                                                                          RANGE_LIMITS[1]))
    except (TypeError, ValueError):
        raise ValueError(f"the data set's infrared settings hold no numeric range: {ir!r}"
                         ) from None
    if not 0 <= lo < hi:
        raise ValueError(f"the infrared range must satisfy 0 <= min < max, got {lo}, {hi}")
    return lo, hi
