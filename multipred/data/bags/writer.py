"""A Dataset out as a ROS 2 bag with the WhiskEye's topics (what a robot would have recorded).

A Dataset keeps one sample per whisk, not the whisk controller's stream, so the bag's whisker
stream is synthesised from what the Dataset holds, ``ticks_per_whisk`` time steps per whisk:

* ``whiskers.theta`` / ``whiskers.xy`` (Float32MultiArray, 24 and 48 values) at every time step.
  At a sample's instant (peak protraction) they hold the sample's recorded tactile vector
  exactly; at every other step the 24 angles are the controller's commanded protraction
  ``clip(A cos(2 pi f (t - t_peak)) + bias, +-joint_limit)`` (free whisking, no contact) and the
  48 deflections are zero.
* ``whiskers.protracting`` (Bool) at every time step: True while the whiskers protract, False
  from the peak on, so that it falls from True to False exactly at each sample's instant.
* the camera frames (CompressedImage, JPEG or PNG; left eye and, when the Dataset has one, the
  right eye), the odometry (Odometry, yaw quaternion, zero twist), the ground-truth pose
  (Pose2D), the base pose (Pose2D) and the contact flags (UInt8MultiArray), once per whisk at
  the sample's instant.

Record times are the Dataset's ``times`` (seconds) plus ``start_ns``, and the bag's first
message is at ``start_ns`` (so an import gives the same times back); a set joined from several
recordings (``times`` restarting) is laid out one recording after the other, the next one
starting one whisk after the last sample of the previous one.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from multipred._optional import require
from multipred._progress import progress as progress_bar
from multipred.data.bags.images import encode_image
from multipred.data.bags.streams import NS
from multipred.data.bags.topics import WHISKEYE, Topics
from multipred.data.dataset import N_WHISKERS, Dataset

#: what the simulator's bags hold: the preset's topics plus the right eye, the head pose
#: (the Dataset's poses), the base pose on the preset's pose topic, the contact flags and the
#: base's infrared distances
SIMULATOR_TOPICS = replace(
    WHISKEYE, camera=replace(WHISKEYE.camera, right="/model/cam1/compressed"),
    pose="/whiskeye/head/pose", base_pose="/whiskeye/body/pose",
    contacts="/whiskeye/head/contacts", range="/whiskeye/body/ir")

_WHISKING = {"amplitude": float(np.radians(60)), "bias": 0.0, "frequency": 1.0,
             "joint_limit": float(np.radians(60))}


def _whisking(dataset: Dataset, whisking, ticks_per_whisk):
    settings = dataset.meta.get("settings") or {}
    batches = dataset.meta.get("batches") or []
    if not settings and batches:
        settings = batches[0].get("settings") or {}
    w = dict(_WHISKING)
    w.update({k: v for k, v in (settings.get("whiskers") or {}).items() if k in w})
    w.update(whisking or {})
    tpw = ticks_per_whisk or settings.get("ticks_per_whisk") or 40
    if isinstance(tpw, bool) or not isinstance(tpw, (int, np.integer)) or tpw < 4 or tpw % 2:
        raise ValueError(f"ticks_per_whisk must be an even integer >= 4, got {tpw!r}")
    if not w["frequency"] > 0:
        raise ValueError(f"whisking['frequency'] must be > 0 Hz, got {w['frequency']!r}")
    return w, int(tpw)


def _layout_times(times: np.ndarray, period: float) -> np.ndarray:
    """Times made increasing: each restart (a new recording) is moved one whisk after the last
    sample; samples closer than one whisk are refused."""
    out = np.array(times, dtype=np.float64)
    shift = 0.0
    for i in range(1, len(out)):
        t = times[i] + shift
        if t <= out[i - 1]:
            shift = out[i - 1] + period - times[i]
            t = times[i] + shift
        if t - out[i - 1] < period * (1 - 1e-6):
            raise ValueError(f"dataset.times: samples {i - 1} and {i} are {t - out[i - 1]:.4f} s "
                             f"apart, less than one whisk ({period:.4f} s)")
        out[i] = t
    return out


class _Messages:
    """Message constructors of one typestore."""

    def __init__(self, ts):
        self.ts, T = ts, ts.types
        self.T = T

    def stamp(self, ns: int, frame: str):
        T = self.T
        return T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=int(ns // NS), nanosec=int(ns % NS)),
            frame_id=frame)

    def array(self, kind: str, values):
        T = self.T
        layout = T["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
        return T[f"std_msgs/msg/{kind}MultiArray"](layout=layout, data=values)

    def image(self, ns: int, img: np.ndarray, fmt: str, frame: str):
        return self.T["sensor_msgs/msg/CompressedImage"](
            header=self.stamp(ns, frame), format=fmt,
            data=np.frombuffer(encode_image(img, fmt), dtype=np.uint8))

    def pose2d(self, p):
        return self.T["geometry_msgs/msg/Pose2D"](x=float(p[0]), y=float(p[1]),
                                                  theta=float(p[2]))

    def odometry(self, ns: int, p):
        T = self.T
        half = 0.5 * float(p[2])
        pose = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=0.0),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=np.sin(half),
                                                          w=np.cos(half)))
        zero = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        return T["nav_msgs/msg/Odometry"](
            header=self.stamp(ns, "odom"), child_frame_id="base_link",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](linear=zero, angular=zero),
                covariance=np.zeros(36)))


def write_bag(dataset: Dataset, path, *, topics: Topics | None = None,
              ticks_per_whisk: int | None = None, whisking: dict | None = None,
              image_format: str = "jpeg", storage: str = "sqlite3", start_ns: int = 0,
              progress: bool = False) -> Topics:
    """Write ``dataset`` as a ROS 2 bag folder at ``path`` (see the module docstring).

    Parameters
    ----------
    dataset : Dataset
        Needs ``times``; optional fields are written when both the Dataset and ``topics``
        have them.
    path : str or Path
        The bag folder to create; it must not exist. Written into a temporary folder beside
        it and renamed into place, so a failure leaves nothing behind.
    topics : Topics, optional
        Topic names (default :data:`SIMULATOR_TOPICS`).
    ticks_per_whisk : int, optional
        Whisker time steps per whisk (even); default from ``meta["settings"]``, else 40.
    whisking : dict, optional
        ``amplitude``, ``bias``, ``joint_limit`` (rad) and ``frequency`` (Hz) of the whisk
        controller; defaults from ``meta["settings"]["whiskers"]``, else the simulator's.
    image_format : {"jpeg", "png"}
        Compression of the camera frames (PNG is lossless).
    storage : {"sqlite3", "mcap"}
        The ROS 2 storage plugin.
    start_ns : int
        Record time (ns) of the Dataset's time 0.
    progress : bool
        Show a progress bar over the samples.

    Returns
    -------
    Topics
        The topics the bag holds (write it with :meth:`Topics.to_toml` for ``import-bag``).
    """
    require("rosbags", "writing ROS bags")
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    if not isinstance(dataset, Dataset):
        raise ValueError(f"dataset must be a Dataset, got {type(dataset).__name__}")
    if dataset.times is None:
        raise ValueError("dataset.times is needed to write a bag (the samples' instants), "
                         "got a Dataset without times")
    if image_format not in ("jpeg", "png"):
        raise ValueError(f"image_format must be 'jpeg' or 'png', got {image_format!r}")
    plugins = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}
    if storage not in plugins:
        raise ValueError(f"storage must be 'sqlite3' or 'mcap', got {storage!r}")
    if isinstance(start_ns, bool) or not isinstance(start_ns, (int, np.integer)) or start_ns < 0:
        raise ValueError(f"start_ns must be a non-negative integer, got {start_ns!r}")
    path = Path(path)
    if path.exists():
        raise ValueError(f"bag path {path} exists; a bag is never written over")
    topics = topics or SIMULATOR_TOPICS
    w, tpw = _whisking(dataset, whisking, ticks_per_whisk)
    period = 1.0 / w["frequency"]
    dt, half = period / tpw, tpw // 2
    times = _layout_times(dataset.times, period)
    if times[0] < dt * (1 - 1e-9):
        raise ValueError(f"dataset.times[0] must be at least one whisker time step "
                         f"({dt:.4f} s; the protraction before the first sample needs time), "
                         f"got {times[0]:.4f}")
    # the first whisk starts no earlier than time 0, when the recording starts
    first_k = -min(half, int(np.floor(times[0] / dt + 1e-9)))
    out_topics = replace(
        topics, whiskers=replace(topics.whiskers, subsamples=1), camera=replace(topics.camera, right=topics.camera.right
                               if dataset.visual_right is not None else None),
        odometry=topics.odometry if dataset.odometry is not None else None,
        base_pose=topics.base_pose if dataset.base_poses is not None else None,
        contacts=topics.contacts if dataset.contacts is not None else None,
        range=topics.range if dataset.range is not None else None)
    if out_topics.pose is None or out_topics.whiskers.protracting is None:
        raise ValueError("topics must name a [pose] topic and whiskers.protracting: the bag "
                         "carries the Dataset's poses and the protraction flag")
    ts = get_typestore(Stores.ROS2_HUMBLE)
    m = _Messages(ts)
    j = np.arange(-half, half + 1)
    drive = np.clip(w["amplitude"] * np.cos(2 * np.pi * w["frequency"] * j * dt) + w["bias"],
                    -w["joint_limit"], w["joint_limit"])
    zeros_xy = np.zeros(2 * N_WHISKERS, np.float32)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    try:
        with Writer(tmp / path.name, version=9, storage_plugin=plugins[storage]) as wr:
            c = {}
            for role, (topic, types) in out_topics.streams().items():
                msgtype = {"camera.topic": types[0], "camera.right": types[0],
                           "odometry.topic": types[0]}.get(role, types[-1])
                if role in ("pose.topic", "base_pose.topic"):
                    msgtype = "geometry_msgs/msg/Pose2D"
                c[role] = (wr.add_connection(topic, msgtype, typestore=ts), msgtype)

            def put(role, ns, msg):
                conn, msgtype = c[role]
                wr.write(conn, ns, ts.serialize_cdr(msg, msgtype))

            bar = progress_bar(range(len(dataset)), enable=progress, desc="write-bag",
                               unit="sample")
            for i in bar:
                first = first_k if i == 0 else -half + 1
                if i == 0 and times[0] + first * dt > 1e-9:  # the recording's first message
                    put("whiskers.protracting", start_ns, ts.types["std_msgs/msg/Bool"](data=False))
                for k in range(first, half + 1):
                    ns = start_ns + round((times[i] + k * dt) * NS)
                    if k == 0:
                        theta = dataset.tactile[i, :N_WHISKERS]
                        xy = dataset.tactile[i, N_WHISKERS:]
                    else:
                        theta = np.full(N_WHISKERS, drive[k + half], np.float32)
                        xy = zeros_xy
                    put("whiskers.theta", ns, m.array("Float32", np.asarray(theta, np.float32)))
                    put("whiskers.xy", ns, m.array("Float32", np.asarray(xy, np.float32)))
                    put("whiskers.protracting", ns,
                        ts.types["std_msgs/msg/Bool"](data=bool(-half < k < 0)))
                    if k:
                        continue
                    put("camera.topic", ns, m.image(ns, dataset.visual[i], image_format, "cam0"))
                    if "camera.right" in c:
                        put("camera.right", ns,
                            m.image(ns, dataset.visual_right[i], image_format, "cam1"))
                    if "odometry.topic" in c:
                        put("odometry.topic", ns, m.odometry(ns, dataset.odometry[i]))
                    put("pose.topic", ns, m.pose2d(dataset.poses[i]))
                    if "base_pose.topic" in c:
                        put("base_pose.topic", ns, m.pose2d(dataset.base_poses[i]))
                    if "contacts.topic" in c:
                        put("contacts.topic", ns,
                            m.array("UInt8", dataset.contacts[i].astype(np.uint8)))
                    if "range.topic" in c:
                        put("range.topic", ns,
                            m.array("Float32", np.asarray(dataset.range[i], np.float32)))
        (tmp / path.name).rename(path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out_topics


def check_new_folder(path) -> Path:
    """``path`` as a Path if nothing exists there yet (bags are never written over)."""
    path = Path(path)
    if path.exists():
        raise ValueError(f"--bag {path} exists; give a new folder for the bags")
    return path


def write_suite_bags(sets: dict, folder, *, image_format: str = "jpeg",
                     storage: str = "sqlite3", progress: bool = False) -> Path:
    """Write every set of a suite as ``folder/<set>/`` (a ROS 2 bag) plus ``folder/topics.toml``.

    ``folder`` must not exist; everything is written into a temporary folder beside it and
    renamed into place at the end, so a failure leaves nothing behind. The topics file names
    every topic the bags hold, so ``multipred import-bag folder/<set> --topics
    folder/topics.toml`` gives the set back (up to image compression; see :func:`write_bag`).
    """
    folder = check_new_folder(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)  # mkdtemp's private mode is not what the user asked for
    try:
        written = set()
        for name, ds in sets.items():
            written.add(write_bag(ds, tmp / name, image_format=image_format, storage=storage,
                                  progress=progress).to_toml())
        if len(written) != 1:
            raise ValueError("the sets' bags hold different topics; write them one by one "
                             "with write_bag")
        (tmp / "topics.toml").write_text(written.pop())
        tmp.rename(folder)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return folder
