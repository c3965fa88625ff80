"""Synthetic robot recordings written with rosbags' own writers (ROS 1, ROS 2 sqlite3 / MCAP),
with the exact samples an import must give (the test oracle)."""

from __future__ import annotations

import dataclasses

import numpy as np

START_NS = 1_000_000_000_000  # record times start at 1000 s (ROS 1 refuses time 0)
STEP = 0.01                   # whisker time step (s)
FREQ = 2.0                    # whisks per second: peaks at (k + 1/2) / FREQ
CAM_RATE, CAM_PHASE = 25.0, 0.004
ODOM_RATE, ODOM_PHASE = 10.0, 0.003
POSE_RATE, POSE_PHASE = 20.0, 0.007
TOPICS_TOML = """
[camera]
topic = "/cam"
[whiskers]
theta = "/theta"
xy = "/xy"
protracting = "/protracting"
subsamples = {subsamples}
[odometry]
topic = "/odom"
[pose]
topic = "/pose"
"""


def theta_at(k: int) -> np.ndarray:
    """24 angles at step k: a whisk around a per-whisker bias (mean peaks at the peak steps)."""
    t = k * STEP
    return (0.5 * np.cos(2 * np.pi * FREQ * t + np.pi) + 0.01 * np.arange(24)).astype(np.float32)


def xy_at(k: int) -> np.ndarray:
    """48 deflections at step k, different at every step."""
    return (0.001 * k + 0.0001 * np.arange(48)).astype(np.float32)


def odom_at(t: float) -> np.ndarray:
    """Odometry pose (x, y, theta) at time t; theta crosses +pi."""
    return np.array([0.1 * t, -0.05 * t, np.mod(3.0 + 0.8 * t + np.pi, 2 * np.pi) - np.pi])


def pose_at(t: float) -> np.ndarray:
    return np.array([1.0 + 0.2 * t, 0.5 - 0.1 * t, np.mod(-3.0 - 0.9 * t + np.pi, 2 * np.pi) - np.pi])


def frame(m: int, h: int = 90, w: int = 160) -> np.ndarray:
    """RGB frame m: flat colours that encode m."""
    img = np.zeros((h, w, 3), np.uint8)
    img[..., 0], img[..., 1], img[..., 2] = m % 256, (3 * m) % 256, 200
    return img


def _fill(T, msgtype, **values):
    cls = T[msgtype]
    names = {f.name for f in dataclasses.fields(cls)} - {"__msgtype__"}
    if "seq" in names:
        values.setdefault("seq", 0)
    return cls(**{k: v for k, v in values.items() if k in names})


def _header(T, ns):
    stamp = _fill(T, "builtin_interfaces/msg/Time", sec=ns // 10**9, nanosec=ns % 10**9)
    return _fill(T, "std_msgs/msg/Header", stamp=stamp, frame_id="f")


def _array(T, values, kind="Float32"):
    layout = _fill(T, "std_msgs/msg/MultiArrayLayout", dim=[], data_offset=0)
    return _fill(T, f"std_msgs/msg/{kind}MultiArray", layout=layout, data=values)


def _pose_msg(T, ns, p, kind):
    if kind == "Pose2D":
        return _fill(T, "geometry_msgs/msg/Pose2D", x=p[0], y=p[1], theta=p[2])
    q = _fill(T, "geometry_msgs/msg/Quaternion", x=0.0, y=0.0, z=np.sin(p[2] / 2),
              w=np.cos(p[2] / 2))
    pos = _fill(T, "geometry_msgs/msg/Point", x=p[0], y=p[1], z=0.0)
    pose = _fill(T, "geometry_msgs/msg/Pose", position=pos, orientation=q)
    v = _fill(T, "geometry_msgs/msg/Vector3", x=0.0, y=0.0, z=0.0)
    return _fill(T, "nav_msgs/msg/Odometry", header=_header(T, ns), child_frame_id="b",
                 pose=_fill(T, "geometry_msgs/msg/PoseWithCovariance", pose=pose,
                            covariance=np.zeros(36)),
                 twist=_fill(T, "geometry_msgs/msg/TwistWithCovariance",
                             twist=_fill(T, "geometry_msgs/msg/Twist", linear=v, angular=v),
                             covariance=np.zeros(36)))


def _image(T, ns, img, kind):
    if kind == "compressed":
        import cv2

        _ok, buf = cv2.imencode(".png", img[..., ::-1])
        return _fill(T, "sensor_msgs/msg/CompressedImage", header=_header(T, ns), format="png",
                     data=np.frombuffer(buf.tobytes(), np.uint8))
    enc = {"rgb8": img, "bgr8": img[..., ::-1], "mono8": img[..., :1]}[kind]
    h, w, c = enc.shape
    return _fill(T, "sensor_msgs/msg/Image", header=_header(T, ns), height=h, width=w,
                 encoding=kind, is_bigendian=0, step=w * c,
                 data=np.ascontiguousarray(enc).reshape(-1))


def write_recording(path, *, kind="ros2", storage="sqlite3", seconds=2.0, subsamples=1,
                    image="bgr8", odom="Odometry", flag=True, overrides=None,
                    t0_steps=0):
    """Write a recording; returns the list of (topic, type) written.

    ``overrides``: {topic: (msgtype, callable(T, ns) -> message) or None} replaces or leaves
    out a stream (for the bad-input tests). Whisker steps run from ``t0_steps`` to ``seconds / STEP``.
    """
    from rosbags.typesys import Stores, get_typestore

    overrides = overrides or {}
    if kind == "ros1":
        from rosbags.rosbag1 import Writer

        ts = get_typestore(Stores.ROS1_NOETIC)
        writer, ser = Writer(path), ts.serialize_ros1
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        ts = get_typestore(Stores.ROS2_HUMBLE)
        plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}[storage]
        writer, ser = Writer(path, version=9, storage_plugin=plugin), ts.serialize_cdr
    T = ts.types
    img_type = "sensor_msgs/msg/CompressedImage" if image == "compressed" \
        else "sensor_msgs/msg/Image"
    streams = {"/theta": "std_msgs/msg/Float32MultiArray",
               "/xy": "std_msgs/msg/Float32MultiArray", "/cam": img_type,
               "/odom": f"{'geometry_msgs' if odom == 'Pose2D' else 'nav_msgs'}/msg/{odom}",
               "/pose": "geometry_msgs/msg/Pose2D"}
    if flag:
        streams["/protracting"] = "std_msgs/msg/Bool"
    for topic, override in overrides.items():  # None: the topic is left out
        if override is None:
            streams.pop(topic)
        else:
            streams[topic] = override[0]
    events = []  # (ns, order, topic, factory)
    n_steps = round(seconds / STEP)
    for k in range(t0_steps, n_steps + 1):
        ns = START_NS + round(k * STEP * 1e9)
        if k % subsamples == subsamples - 1:
            ks = range(k - subsamples + 1, k + 1)
            events.append((ns, 0, "/theta", lambda T, ns, ks=ks: _array(
                T, np.concatenate([theta_at(j) for j in ks]))))
            events.append((ns, 1, "/xy", lambda T, ns, ks=ks: _array(
                T, np.concatenate([xy_at(j) for j in ks]))))
        phase = (k * STEP * FREQ) % 1.0
        events.append((ns, 2, "/protracting", lambda T, ns, p=phase: _fill(
            T, "std_msgs/msg/Bool", data=bool(0 < p < 0.5 - 1e-9))))
    for rate, phase, topic in ((CAM_RATE, CAM_PHASE, "/cam"), (ODOM_RATE, ODOM_PHASE, "/odom"),
                               (POSE_RATE, POSE_PHASE, "/pose")):
        m = 0
        while phase + m / rate <= seconds + 0.05:
            t = phase + m / rate
            ns = START_NS + round(t * 1e9)
            if topic == "/cam":
                f = lambda T, ns, m=m: _image(T, ns, frame(m), image)
            elif topic == "/odom":
                f = lambda T, ns, t=t: _pose_msg(T, ns, odom_at(t), odom)
            else:
                f = lambda T, ns, t=t: _pose_msg(T, ns, pose_at(t), "Pose2D")
            events.append((ns, 3, topic, f))
            m += 1
    events.sort(key=lambda e: (e[0], e[1]))
    with writer:
        conns = {topic: writer.add_connection(topic, msgtype, typestore=ts)
                 for topic, msgtype in streams.items()}
        for ns, _, topic, factory in events:
            if topic not in streams:
                continue
            if topic in overrides:
                factory = overrides[topic][1]
            writer.write(conns[topic], ns, ser(factory(T, ns), streams[topic]))
    return streams


def expected_samples(seconds=2.0):
    """Oracle: the peak steps, their tactile vectors, frames, odometry and poses."""
    peaks = [k for k in range(round(seconds / STEP) + 1)
             if abs((k * STEP * FREQ) % 1.0 - 0.5) < 1e-9]
    t = np.array([k * STEP for k in peaks])
    frames = np.rint((t - CAM_PHASE) * CAM_RATE).astype(int)
    return {"steps": peaks, "times": t,
            "tactile": np.stack([np.concatenate([theta_at(k), xy_at(k)]) for k in peaks]),
            "frames": frames, "odometry": np.stack([odom_at(x) for x in t]),
            "poses": np.stack([pose_at(x) for x in t])}
