"""ROS 1 and ROS 2 bags to a :class:`~multipred.data.Dataset`, one sample per whisk.

The bags are streamed in time order (several bags of one recording are merged by time); a
sample is taken at each whisk's peak protraction (the falling edge of the protraction flag, or
the maximum of the mean angle per cycle without it). Its tactile vector is the 24 angles and 48
deflections nearest to that instant, its image the camera frame nearest to it (within
``max_offset``), and its odometry and poses are interpolated at it (angles on the circle).
Times are the bags' record times, in seconds since the start of the earliest bag.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from multipred._optional import require
from multipred._progress import progress as progress_bar
from multipred.data.bags.errors import BagError
from multipred.data.bags.images import decode_image, resize
from multipred.data.bags.streams import (
    NS,
    PeakDetector,
    TimeBuffer,
    interpolate_pose,
    yaw_from_quaternion,
)
from multipred.data.bags.topics import Topics
from multipred.data.dataset import N_RANGE, N_WHISKERS, Dataset

log = logging.getLogger(__name__)
GENERATOR = "multipred.data.bags"
_POSE_FIELDS = {"odometry": "odometry", "pose": "poses", "base_pose": "base_poses"}


def _open_reader(paths):
    rosbags = require("rosbags", "reading ROS bags")  # noqa: F841  (names the extra)
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    for p in paths:
        if not Path(p).exists():
            raise BagError(f"bag {p}: no such file or folder")
    try:
        reader = AnyReader([Path(p) for p in paths],
                           default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except BagError:
        raise
    except Exception as exc:  # rosbags raises several kinds for unreadable files
        raise BagError(f"cannot read bag(s) {', '.join(str(p) for p in paths)}: "
                       f"{_one_line(exc)}") from exc
    return reader


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")


def _connections(reader, topics: Topics, names: str):
    """``{topic: role}`` and the connections to read; missing topics and wrong types refused."""
    by_topic: dict = {}
    for conn in reader.connections:
        by_topic.setdefault(conn.topic, []).append(conn)
    roles, wanted = {}, []
    for role, (topic, types) in topics.streams().items():
        if topic not in by_topic:
            held = ", ".join(sorted(by_topic)) or "no topics"
            raise BagError(f"topic {topic} ({role}) is not in {names} (it holds: {held})")
        for conn in by_topic[topic]:
            if conn.msgtype not in types:
                raise BagError(f"topic {topic} ({role}) carries {conn.msgtype}, expected "
                               f"{' or '.join(types)}")
        if topic in roles:
            raise BagError(f"topic {topic} is named twice in the topics file ({roles[topic]} "
                           f"and {role})")
        roles[topic] = role
        wanted += by_topic[topic]
    return roles, wanted


def _array(msg, topic: str, width: int, subsamples: int, t: int) -> np.ndarray:
    data = np.asarray(msg.data, dtype=np.float64)
    want = width * subsamples
    if data.ndim != 1 or data.size != want:
        raise BagError(f"topic {topic}: expected {want} values per message ({width} x "
                       f"subsamples = {subsamples}), got {data.size}")
    if not np.all(np.isfinite(data)):
        raise BagError(f"topic {topic}: the message at record time {t / NS:.3f} s holds NaN or infinite "
                       "values")
    return data.reshape(subsamples, width)


def _pose(msg, topic: str, t: int) -> np.ndarray:
    if hasattr(msg, "theta"):  # geometry_msgs/msg/Pose2D
        p = np.array([msg.x, msg.y, msg.theta], dtype=np.float64)
    else:  # nav_msgs/msg/Odometry
        pos, q = msg.pose.pose.position, msg.pose.pose.orientation
        p = np.array([pos.x, pos.y, yaw_from_quaternion(q.x, q.y, q.z, q.w)])
    if not np.all(np.isfinite(p)):
        raise BagError(f"topic {topic}: the pose at record time {t / NS:.3f} s holds NaN or "
                       "infinite values")
    return p


class _Importer:
    """The streaming state of one import (see :func:`import_bags`)."""

    def __init__(self, topics: Topics, roles: dict):
        self.cfg, self.roles = topics, roles
        w = topics.whiskers
        self.off = round(topics.max_offset * NS)
        self.buffers = {role: TimeBuffer() for role in roles.values()
                        if role != "whiskers.protracting"}
        self.last_stamp: dict = {}
        self.flag = None
        self.detector = None if w.protracting else PeakDetector(w.min_sweep)
        self.nearest = ["camera.topic", "whiskers.xy"]
        self.nearest += [r for r in ("camera.right", "contacts.topic", "range.topic")
                         if r in self.buffers]
        if w.protracting:
            self.nearest.append("whiskers.theta")
        self.interp = [r for r in ("odometry.topic", "pose.topic", "base_pose.topic")
                       if r in self.buffers]
        # packed whisker messages stamp their sub-samples before their arrival: wait for one
        self.packed = {"whiskers.theta", "whiskers.xy"} if w.subsamples > 1 else set()
        self.pending: list = []
        self.kept: list = []
        self.instants: list = []
        self.dropped: dict = {}
        self.now = None

    # -- messages ---------------------------------------------------------------------------
    def add(self, topic: str, t: int, msg) -> None:
        role = self.roles[topic]
        self.now = t
        w = self.cfg.whiskers
        if role == "whiskers.protracting":
            value = bool(msg.data)
            if self.flag is True and not value:
                self._new_sample(t)
            self.flag = value
        elif role in ("whiskers.theta", "whiskers.xy"):
            width = N_WHISKERS if role == "whiskers.theta" else 2 * N_WHISKERS
            rows = _array(msg, topic, width, w.subsamples, t)
            for ts, row in self._subsample_times(topic, t, rows):
                self.buffers[role].add(ts, row)
                if role == "whiskers.theta" and self.detector is not None:
                    peak = self.detector.feed(ts, row)
                    if peak is not None:
                        self._new_sample(peak[0], theta=peak[1])
        elif role == "contacts.topic":
            flags = np.asarray(msg.data)
            if flags.size != N_WHISKERS:
                raise BagError(f"topic {topic}: expected {N_WHISKERS} contact flags per message, "
                               f"got {flags.size}")
            self.buffers[role].add(t, flags != 0)
        elif role == "range.topic":
            d = np.asarray(msg.data, dtype=np.float32)
            if d.size != N_RANGE:
                raise BagError(f"topic {topic}: expected {N_RANGE} infrared distances per "
                               f"message, got {d.size}")
            if not np.all(np.isfinite(d)) or np.any(d < 0):
                raise BagError(f"topic {topic}: infrared distances must be finite and >= 0 m "
                               f"(message at {t / NS:.3f} s)")
            self.buffers[role].add(t, d)
        elif role in self.interp:
            self.buffers[role].add(t, _pose(msg, topic, t))
        else:  # camera: kept undecoded until a sample picks it
            self.buffers[role].add(t, msg)
        self._resolve(final=False)

    def _subsample_times(self, topic, t, rows):
        prev = self.last_stamp.get(topic)
        self.last_stamp[topic] = t
        s = len(rows)
        if s == 1:
            return [(t, rows[0])]
        if prev is None or prev >= t:  # no spacing known yet: only the newest sub-sample
            return [(t, rows[-1])]
        return [(prev + (j + 1) * (t - prev) // s, rows[j]) for j in range(s)]

    def _new_sample(self, t: int, theta=None) -> None:
        sample = {"t": int(t), "values": {}}
        if theta is not None:
            sample["values"]["whiskers.theta"] = (0, theta)
        self.instants.append(int(t))
        self.pending.append(sample)

    # -- pending samples --------------------------------------------------------------------
    def _drop(self, reason: str) -> None:
        self.dropped[reason] = self.dropped.get(reason, 0) + 1

    def _resolve(self, final: bool) -> None:
        still = []
        for s in self.pending:
            outcome = self._try(s, final)
            if outcome is None:
                still.append(s)
            elif outcome is True:
                self.kept.append(self._row(s))
            else:
                self._drop(outcome)
        self.pending = still
        base = self.now - 2 * self.off
        if self.detector is not None and self.detector.candidate_time is not None:
            base = min(base, self.detector.candidate_time - self.off)
        for role, buf in self.buffers.items():
            horizon = min([base] + [s["t"] - self.off for s in self.pending
                                    if role not in s["values"]])
            buf.prune(horizon)

    def _try(self, s, final):
        """True when every field is found, a drop reason, or None to wait for more messages."""
        t, vals, off = s["t"], s["values"], self.off
        wait = False
        for role in self.nearest:
            if role in vals:
                continue
            buf = self.buffers[role]
            reached = bool(buf.items) and buf.items[-1][0] >= t  # nothing nearer can come
            if not (final or reached or (self.now > t + off and role not in self.packed)):
                wait = True
                continue
            found = buf.nearest(t)
            if found is None or found[0] > off:
                return f"no {role} message within {self.cfg.max_offset:g} s"
            vals[role] = found
        for role in self.interp:
            if role in vals:
                continue
            before, after = self.buffers[role].bracket(t)
            if before is not None and after is not None:
                vals[role] = (0, interpolate_pose(t, before, after))
            elif after is not None:
                if after[0] - t > off:
                    return f"no {role} message before the instant"
                vals[role] = (after[0] - t, after[1])
            elif final:
                if before is None or t - before[0] > off:
                    return f"no {role} message after the instant"
                vals[role] = (t - before[0], before[1])
            else:
                wait = True
        return None if wait else True

    # -- result -----------------------------------------------------------------------------
    def finish(self) -> None:
        if self.now is not None:
            self._resolve(final=True)

    def _row(self, s) -> dict:
        """A complete sample: images decoded and resized now, so nothing raw is kept."""
        cam, w, v = self.cfg.camera, self.cfg.whiskers, s["values"]
        row = {"times": s["t"], "camera_offset": v["camera.topic"][0] / NS,
               "visual": resize(decode_image(v["camera.topic"][1], cam.topic),
                                cam.height, cam.width)}
        if "camera.right" in v:
            row["visual_right"] = resize(decode_image(v["camera.right"][1], cam.right),
                                         cam.height, cam.width)
        xy = v["whiskers.xy"][1]
        row["tactile"] = np.concatenate([v["whiskers.theta"][1], xy]).astype(np.float32)
        for role, name in _POSE_FIELDS.items():
            if f"{role}.topic" in v:
                row[name] = v[f"{role}.topic"][1]
        if "range.topic" in v:
            row["range"] = v["range.topic"][1]
        if "contacts.topic" in v:
            row["contacts"] = v["contacts.topic"][1]
        elif w.contact_threshold is not None:
            row["contacts"] = np.hypot(xy[:N_WHISKERS], xy[N_WHISKERS:]) > w.contact_threshold
        return row

    def rows(self) -> dict:
        """The kept samples in time order, field by field."""
        kept = sorted(self.kept, key=lambda r: r["times"])
        keys = kept[0].keys() if kept else ("times", "camera_offset")
        return {k: [r[k] for r in kept] for k in keys}


def _report(imp: _Importer, rows: dict, n_messages: int, start: int, end: int) -> dict:
    instants = np.array(imp.instants, dtype=np.int64)
    gaps = np.diff(np.sort(instants)) / NS
    offsets = np.array(rows["camera_offset"])
    rep = {"messages": int(n_messages), "duration_s": (end - start) / NS,
           "whisk_cycles": len(instants), "kept": len(rows["times"]),
           "dropped": dict(sorted(imp.dropped.items())),
           "whisk_rate_hz": float(1.0 / np.median(gaps)) if len(gaps) and np.median(gaps) > 0
           else None,
           "camera_offset_s": {"median": float(np.median(offsets)), "max": float(offsets.max())}
           if offsets.size else None,
           "sampling": "protraction flag falling edge" if imp.cfg.whiskers.protracting
           else "maximum of the mean angle per whisk cycle"}
    if rows.get("contacts"):
        c = np.array(rows["contacts"], dtype=bool)
        touching = c.any(axis=1)
        rep["contact_share"] = float(touching.mean())
        rep["whiskers_per_contact"] = float(c.sum(1)[touching].mean()) if touching.any() \
            else None
    return rep


def import_bags(paths, topics: Topics, *, name: str = "recording", progress: bool = False,
                meta: dict | None = None) -> Dataset:
    """Read one recording (one or several bags, merged in time order) into a Dataset.

    Parameters
    ----------
    paths : sequence of str or Path
        ROS 1 ``.bag`` files or ROS 2 bag folders (sqlite3 or MCAP), in any order.
    topics : Topics
        Which topic holds which sense (:func:`~multipred.data.bags.read_topics` or
        :func:`~multipred.data.bags.preset`).
    name : str
        The set's name (stored in ``meta["set"]``).
    progress : bool
        Show a progress bar over the messages.
    meta : dict, optional
        Extra entries for the Dataset's meta.

    Returns
    -------
    Dataset
        One sample per kept whisk; ``meta["import"]`` holds the import report (samples kept
        and dropped with the reasons, camera offsets, whisk rate, contact statistics).

    Raises
    ------
    BagError
        A bag cannot be read, a topic is missing or carries another message type, an array has
        the wrong length, or no whisk cycle gave a sample; the message names the topic.
    """
    paths = [Path(p) for p in (paths if isinstance(paths, (list, tuple)) else [paths])]
    if not paths:
        raise BagError("no bag given")
    names = ", ".join(str(p) for p in paths)
    reader = _open_reader(paths)
    try:
        roles, conns = _connections(reader, topics, names)
        imp = _Importer(topics, roles)
        total = sum(c.msgcount for c in conns)
        bar = progress_bar(total=total, enable=progress, desc="import-bag", unit="msg")
        n = 0
        try:
            for conn, t, raw in reader.messages(connections=conns):
                try:
                    msg = reader.deserialize(raw, conn.msgtype)
                except Exception as exc:
                    raise BagError(f"topic {conn.topic}: cannot deserialize the message at "
                                   f"{(t - reader.start_time) / NS:.3f} s: {_one_line(exc)}"
                                   ) from exc
                imp.add(conn.topic, t, msg)
                n += 1
                if n % 1000 == 0:
                    bar.update(1000)
        except BagError:
            raise
        except Exception as exc:  # truncated or corrupt storage surfaces while streaming
            raise BagError(f"cannot read bag(s) {names} after {n} messages: "
                           f"{_one_line(exc)}") from exc
        finally:
            bar.update(n % 1000)
            bar.close()
        imp.finish()
        start, end = int(reader.start_time), int(reader.end_time)
    finally:
        reader.close()
    if not imp.instants:
        how = (f"topic {topics.whiskers.protracting} never fell from True to False"
               if topics.whiskers.protracting else
               f"the mean angle on topic {topics.whiskers.theta} never rose and fell by "
               f"whiskers.min_sweep = {topics.whiskers.min_sweep:g} rad")
        raise BagError(f"no whisk cycle in {names}: {how}")
    rows = imp.rows()
    report = _report(imp, rows, n, start, end)
    if not rows["times"]:
        raise BagError(f"every one of the {len(imp.instants)} whisk cycles in {names} was "
                       f"dropped: {report['dropped']}")
    from multipred import __version__

    info = {"suite": None, "set": name, "generator": GENERATOR, "version": __version__,
            "bags": [p.name for p in paths], "topics": topics.to_dict(), "import": report,
            "poses_from": "pose" if topics.pose else "odometry"}
    info.update(meta or {})
    fields = {k: np.asarray(v) for k, v in rows.items() if k != "camera_offset"}
    fields["times"] = (fields["times"] - start) / NS
    if "poses" not in fields:
        fields["poses"] = fields["odometry"]
    log.debug("imported %d samples from %s", len(fields["times"]), names)
    return Dataset(meta=info, **fields)


def format_report(report: dict) -> list[str]:
    """The import report as printable lines."""
    lines = [(f"{report['messages']} messages over {report['duration_s']:.1f} s; "
              f"{report['whisk_cycles']} whisk cycles ({report['sampling']})")]
    rate = report.get("whisk_rate_hz")
    lines.append(f"whisk rate {rate:.2f} Hz" if rate else "whisk rate: fewer than 2 cycles")
    lines.append(f"kept {report['kept']} samples, dropped "
                 f"{sum(report['dropped'].values())}")
    for reason, count in report["dropped"].items():
        lines.append(f"  dropped {count}: {reason}")
    off = report.get("camera_offset_s")
    if off:
        lines.append(f"camera frame offset: median {off['median'] * 1e3:.1f} ms, max "
                     f"{off['max'] * 1e3:.1f} ms")
    if "contact_share" in report:
        wpc = report["whiskers_per_contact"]
        lines.append(f"contact share {report['contact_share']:.0%}, whiskers per contact "
                     + (f"{wpc:.1f}" if wpc is not None else "n/a"))
    else:
        lines.append("contacts: unknown (no [contacts] topic, no whiskers.contact_threshold)")
    return lines
