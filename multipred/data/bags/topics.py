"""The topics file: which bag topics hold which sense, read from TOML with ``tomllib``.

Every key, with its default (``None``: optional, absent unless given)::

    max_offset = 0.05          # s: a frame / reading further than this from a sample's instant
                               # is not used (the sample is dropped and counted)
    [camera]                   # sensor_msgs/msg/CompressedImage or sensor_msgs/msg/Image
    topic = "/model/cam0/compressed"   # required: the left eye (the Dataset's visual)
    right = "/model/cam1/compressed"   # optional: the right eye (visual_right)
    width = 80                 # frames are resized to height x width x 3 (the model's input)
    height = 45
    [whiskers]                 # std_msgs/msg/Float32MultiArray, time-major
    theta = "/head/theta"      # required: 24 protraction angles (rad) per time step
    xy = "/head/xy"            # required: 48 deflections per time step, 24 x then 24 y
    protracting = "/model/protracting"  # optional std_msgs/msg/Bool; samples at True -> False
    subsamples = 1             # time steps packed in one theta / xy message
    min_sweep = 0.1            # rad: without `protracting`, a whisk cycle's peak is taken once
                               # the mean angle has fallen this far below its running maximum
    contact_threshold = 0.05   # optional: a whisker touches when |(x, y)| exceeds this
    [odometry]                 # nav_msgs/msg/Odometry or geometry_msgs/msg/Pose2D; optional
    topic = "/whiskeye/body/odom"
    [pose]                     # ground truth (the Dataset's poses), same types; optional
    topic = "/whiskeye/body/pose"
    [base_pose]                # ground-truth base pose (base_poses), same types; optional
    topic = "/whiskeye/body/base_pose"
    [contacts]                 # std_msgs/msg/UInt8MultiArray, 24 flags per message; optional
    topic = "/whiskeye/head/contacts"
    [range]                    # std_msgs/msg/Float32MultiArray, the base's 9 infrared
    topic = "/whiskeye/body/ir"  # distances (m) per message (the Dataset's range); optional

At least one of ``[pose]`` and ``[odometry]`` is needed; without ``[pose]`` the Dataset's poses
are the odometry (and its meta says so).
"""

from __future__ import annotations

import math
from dataclasses import MISSING, asdict, dataclass, fields
from pathlib import Path

from multipred.data.bags.errors import BagError

IMAGE_TYPES = ("sensor_msgs/msg/CompressedImage", "sensor_msgs/msg/Image")
ARRAY_TYPE = "std_msgs/msg/Float32MultiArray"
BOOL_TYPE = "std_msgs/msg/Bool"
POSE_TYPES = ("nav_msgs/msg/Odometry", "geometry_msgs/msg/Pose2D")
CONTACT_TYPE = "std_msgs/msg/UInt8MultiArray"
#: the sections that hold one key, ``topic``
SINGLE_TOPIC_SECTIONS = ("odometry", "pose", "base_pose", "contacts", "range")


@dataclass(frozen=True)
class CameraTopics:
    """The camera section: topics and the size frames are resized to."""

    topic: str
    right: str | None = None
    width: int = 80
    height: int = 45


@dataclass(frozen=True)
class WhiskerTopics:
    """The whiskers section: angle and deflection topics, the protraction flag, packing."""

    theta: str
    xy: str
    protracting: str | None = None
    subsamples: int = 1
    min_sweep: float = 0.1
    contact_threshold: float | None = None


@dataclass(frozen=True)
class Topics:
    """A parsed topics file (see the module docstring for every key)."""

    camera: CameraTopics
    whiskers: WhiskerTopics
    odometry: str | None = None
    pose: str | None = None
    base_pose: str | None = None
    contacts: str | None = None
    range: str | None = None
    max_offset: float = 0.05

    def streams(self) -> dict[str, tuple[str, tuple[str, ...]]]:
        """``{role: (topic, accepted message types)}`` for every topic this file names."""
        c, w = self.camera, self.whiskers
        out = {"camera.topic": (c.topic, IMAGE_TYPES), "whiskers.theta": (w.theta, (ARRAY_TYPE,)),
               "whiskers.xy": (w.xy, (ARRAY_TYPE,))}
        if c.right:
            out["camera.right"] = (c.right, IMAGE_TYPES)
        if w.protracting:
            out["whiskers.protracting"] = (w.protracting, (BOOL_TYPE,))
        for role in ("odometry", "pose", "base_pose"):
            if getattr(self, role):
                out[f"{role}.topic"] = (getattr(self, role), POSE_TYPES)
        if self.contacts:
            out["contacts.topic"] = (self.contacts, (CONTACT_TYPE,))
        if self.range:
            out["range.topic"] = (self.range, (ARRAY_TYPE,))
        return out

    def to_dict(self) -> dict:
        """A JSON-able dict in the topics file's layout (sections with their keys)."""
        out: dict = {"max_offset": self.max_offset,
                     "camera": {k: v for k, v in asdict(self.camera).items() if v is not None},
                     "whiskers": {k: v for k, v in asdict(self.whiskers).items()
                                  if v is not None}}
        for role in SINGLE_TOPIC_SECTIONS:
            if getattr(self, role):
                out[role] = {"topic": getattr(self, role)}
        return out

    def to_toml(self) -> str:
        """The topics file text that :func:`parse_topics` reads back as this object."""
        d = self.to_dict()
        lines = [f"max_offset = {_toml_value(d.pop('max_offset'))}"]
        for section, keys in d.items():
            lines += ["", f"[{section}]"] + [f"{k} = {_toml_value(v)}" for k, v in keys.items()]
        return "\n".join(lines) + "\n"


def _toml_value(v) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(v)


#: the WhiskEye's topics as the authors' capture scripts name them
WHISKEYE = Topics(
    camera=CameraTopics(topic="/model/cam0/compressed"),
    whiskers=WhiskerTopics(theta="/head/theta", xy="/head/xy", protracting="/model/protracting"),
    odometry="/whiskeye/body/odom", pose="/whiskeye/body/pose")

PRESETS = {"whiskeye": WHISKEYE}


def preset(name: str) -> Topics:
    """The named preset (``"whiskeye"``)."""
    if name not in PRESETS:
        raise BagError(f"unknown topics preset {name!r}; known: {', '.join(sorted(PRESETS))}")
    return PRESETS[name]


def _section(cls, data, section: str):
    if not isinstance(data, dict):
        raise BagError(f"topics file: [{section}] must be a table, got {data!r}")
    names = {f.name: f for f in fields(cls)}
    for key in data:
        if key not in names:
            raise BagError(f"topics file: unknown key {section}.{key} (known: "
                           f"{', '.join(names)})")
    for f in fields(cls):
        if f.default is MISSING and f.name not in data:
            raise BagError(f"topics file: missing key {section}.{f.name}")
    return cls(**data)


def _check_topic(value, key: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise BagError(f"topics file: {key} must be a topic name (a non-empty string), "
                       f"got {value!r}")
    return value


def _check_number(value, key: str, *, integer=False, minimum=0.0, strict=True):
    ok = isinstance(value, int if integer else (int, float)) and not isinstance(value, bool)
    if ok:
        ok = value > minimum if strict else value >= minimum
        ok = ok and not math.isnan(value)
    if not ok:
        kind = "an integer" if integer else "a number"
        rel = ">" if strict else ">="
        raise BagError(f"topics file: {key} must be {kind} {rel} {minimum}, got {value!r}")
    return value


def parse_topics(data: dict) -> Topics:
    """Validate a topics mapping (as read from TOML); unknown keys are refused by name."""
    if not isinstance(data, dict):
        raise BagError(f"topics file: expected a table, got {type(data).__name__}")
    known = {"max_offset", "camera", "whiskers", *SINGLE_TOPIC_SECTIONS}
    for key in data:
        if key not in known:
            raise BagError(f"topics file: unknown key {key} (known: {', '.join(sorted(known))})")
    for key in ("camera", "whiskers"):
        if key not in data:
            raise BagError(f"topics file: missing section [{key}]")
    cam = _section(CameraTopics, data["camera"], "camera")
    _check_topic(cam.topic, "camera.topic")
    if cam.right is not None:
        _check_topic(cam.right, "camera.right")
    _check_number(cam.width, "camera.width", integer=True, minimum=1)
    _check_number(cam.height, "camera.height", integer=True, minimum=1)
    wh = _section(WhiskerTopics, data["whiskers"], "whiskers")
    _check_topic(wh.theta, "whiskers.theta")
    _check_topic(wh.xy, "whiskers.xy")
    if wh.protracting is not None:
        _check_topic(wh.protracting, "whiskers.protracting")
    _check_number(wh.subsamples, "whiskers.subsamples", integer=True, minimum=0)
    _check_number(wh.min_sweep, "whiskers.min_sweep", minimum=0.0)
    if wh.contact_threshold is not None:
        _check_number(wh.contact_threshold, "whiskers.contact_threshold", strict=False)
    single = {}
    for role in SINGLE_TOPIC_SECTIONS:
        if role in data:
            sec = data[role]
            if not isinstance(sec, dict):
                raise BagError(f"topics file: [{role}] must be a table, got {sec!r}")
            for key in sec:
                if key != "topic":
                    raise BagError(f"topics file: unknown key {role}.{key} (known: topic)")
            if "topic" not in sec:
                raise BagError(f"topics file: missing key {role}.topic")
            single[role] = _check_topic(sec["topic"], f"{role}.topic")
    if "pose" not in single and "odometry" not in single:
        raise BagError("topics file: needs a [pose] or an [odometry] section (the samples' "
                       "poses)")
    max_offset = _check_number(data.get("max_offset", 0.05), "max_offset")
    return Topics(camera=cam, whiskers=wh, max_offset=float(max_offset), **single)


def read_topics(path) -> Topics:
    """Read and validate a topics file (TOML).

    Parameters
    ----------
    path : str or Path
        The file; every key is documented in :mod:`multipred.data.bags.topics`.

    Raises
    ------
    BagError
        The file is missing, is not TOML, or has an unknown, missing or ill-typed key.
    """
    try:
        import tomllib  # standard library since Python 3.11
    except ModuleNotFoundError:  # Python 3.10: the same parser as a package
        from multipred._optional import require

        tomllib = require("tomli", "reading topics files on Python 3.10")

    path = Path(path)
    if not path.is_file():
        raise BagError(f"--topics: no such file: {path}")
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise BagError(f"topics file {path}: not valid TOML: {exc}") from exc
    return parse_topics(data)
