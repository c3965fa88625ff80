"""ROS bags in and out: topics files, the sampling at peak protraction against an oracle, bags
written by rosbags' own writers (ROS 1, ROS 2 sqlite3 and MCAP), the bag writer's round trip,
and bounded memory while streaming."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from multipred.data import Dataset
from multipred.data.bags import (
    WHISKEYE,
    BagError,
    Topics,
    import_bags,
    parse_topics,
    preset,
    read_topics,
    write_bag,
)
from multipred.data.bags.reader import _Importer
from multipred.data.bags.streams import PeakDetector, TimeBuffer, interpolate_pose
from tests import _bags

pytest.importorskip("rosbags")


def _topics(tmp_path, subsamples=1, flag=True, **extra):
    text = _bags.TOPICS_TOML.format(subsamples=subsamples)
    if not flag:
        text = text.replace('protracting = "/protracting"\n', "")
    for key, value in extra.items():
        text = text.replace("[whiskers]\n", f"[whiskers]\n{key} = {value}\n")
    path = tmp_path / "topics.toml"
    path.write_text(text)
    return read_topics(path)


def _check_against_oracle(ds, seconds=2.0, *, drop_first=0):
    exp = _bags.expected_samples(seconds)
    sl = slice(drop_first, None)
    assert len(ds) == len(exp["steps"]) - drop_first
    np.testing.assert_allclose(ds.times, exp["times"][sl], atol=1e-9)
    np.testing.assert_array_equal(ds.tactile, exp["tactile"][sl].astype(np.float32))
    for i, m in enumerate(exp["frames"][sl]):
        np.testing.assert_array_equal(ds.visual[i], _bags.frame(m, 45, 80))
    np.testing.assert_allclose(ds.odometry, exp["odometry"][sl], atol=1e-9)
    np.testing.assert_allclose(ds.poses, exp["poses"][sl], atol=1e-9)


# -- the pieces -------------------------------------------------------------------------------
def test_preset_and_topics_file_round_trip(tmp_path):
    assert preset("whiskeye") is WHISKEYE
    assert WHISKEYE.whiskers.theta == "/head/theta" and WHISKEYE.pose == "/whiskeye/body/pose"
    path = tmp_path / "t.toml"
    path.write_text(WHISKEYE.to_toml())
    assert read_topics(path) == WHISKEYE
    with pytest.raises(BagError, match="unknown topics preset 'robby'"):
        preset("robby")


@pytest.mark.parametrize("data, needle", [
    ({"camera": {"topic": "/c", "colour": 1}, "whiskers": {"theta": "/t", "xy": "/x"},
      "pose": {"topic": "/p"}}, "unknown key camera.colour"),
    ({"camera": {"topic": "/c"}, "whiskers": {"theta": "/t", "xy": "/x"},
      "pose": {"topic": "/p"}, "lidar": {}}, "unknown key lidar"),
    ({"camera": {"topic": "/c"}, "whiskers": {"theta": "/t"}, "pose": {"topic": "/p"}},
     "missing key whiskers.xy"),
    ({"camera": {"topic": "/c"}, "whiskers": {"theta": "/t", "xy": "/x"}},
     "needs a [pose] or an [odometry] section"),
    ({"camera": {"topic": "/c"}, "whiskers": {"theta": "/t", "xy": "/x", "subsamples": 0},
      "pose": {"topic": "/p"}}, "whiskers.subsamples must be an integer > 0"),
    ({"camera": {"topic": ""}, "whiskers": {"theta": "/t", "xy": "/x"},
      "pose": {"topic": "/p"}}, "camera.topic must be a topic name"),
    ({"camera": {"topic": "/c"}, "whiskers": {"theta": "/t", "xy": "/x"},
      "pose": {"topic": "/p", "frame": "map"}}, "unknown key pose.frame"),
    ({"max_offset": float("nan"), "camera": {"topic": "/c"},
      "whiskers": {"theta": "/t", "xy": "/x"}, "pose": {"topic": "/p"}}, "max_offset must be"),
])
def test_topics_refused_by_key(data, needle):
    with pytest.raises(BagError) as e:
        parse_topics(data)
    assert needle in str(e.value) and "\n" not in str(e.value)


def test_pose_interpolation_takes_the_short_way_round_the_circle():
    before, after = (0, np.array([0.0, 0.0, np.pi - 0.1])), (10, np.array([1.0, 2.0, -np.pi + 0.1]))
    p = interpolate_pose(5, before, after)
    np.testing.assert_allclose(p[:2], [0.5, 1.0])
    assert abs(abs(p[2]) - np.pi) < 1e-12  # through +-pi, not through 0
    np.testing.assert_allclose(interpolate_pose(10, before, after), [1.0, 2.0, -np.pi + 0.1])


def test_time_buffer_nearest_bracket_and_prune():
    b = TimeBuffer()
    for t in (0, 10, 20, 30):
        b.add(t, t)
    assert b.nearest(14) == (4, 10) and b.nearest(15) == (5, 20)  # ties go to the later one
    assert b.bracket(20) == ((20, 20), (20, 20)) and b.bracket(25) == ((20, 20), (30, 30))
    b.prune(25)
    assert [t for t, _ in b.items] == [20, 30]  # the newest item before the horizon stays


def test_peak_detector_one_peak_per_cycle_with_hysteresis():
    t = np.arange(0, 3.0, 0.01)
    mean = 0.5 * np.cos(2 * np.pi * 2 * t + np.pi) + 0.002 * np.sin(2 * np.pi * 37 * t)
    det = PeakDetector(0.1)
    peaks = [p[0] for k, m in enumerate(mean) if (p := det.feed(k, np.full(24, m)))]
    # the oracle: the argmax of the mean within each half-second cycle (ripple ignored)
    cycles = [k0 + int(np.argmax(mean[k0:k0 + 50])) for k0 in range(0, len(t) - 49, 50)]
    assert peaks == cycles


# -- bags from rosbags' own writers -------------------------------------------------------------
@pytest.mark.parametrize("kind, storage, image, odom", [
    ("ros1", None, "bgr8", "Odometry"),
    ("ros2", "sqlite3", "rgb8", "Pose2D"),
    ("ros2", "mcap", "compressed", "Odometry"),
])
def test_rosbags_writers_give_the_oracle_samples(tmp_path, kind, storage, image, odom):
    path = tmp_path / ("rec.bag" if kind == "ros1" else "rec")
    _bags.write_recording(path, kind=kind, storage=storage or "sqlite3", image=image, odom=odom)
    ds = import_bags([path], _topics(tmp_path), name="test1")
    _check_against_oracle(ds)
    rep = ds.meta["import"]
    assert ds.meta["set"] == "test1" and rep["kept"] == 4 and rep["dropped"] == {}
    assert rep["messages"] > 300 and rep["whisk_rate_hz"] == pytest.approx(2.0)
    assert rep["camera_offset_s"]["max"] <= 0.5 / _bags.CAM_RATE + 1e-9


@pytest.mark.parametrize("flag", [False, True])
def test_packed_subsamples_with_and_without_the_flag(tmp_path, flag):
    path = tmp_path / "rec"
    _bags.write_recording(path, subsamples=10, flag=flag, image="mono8")
    ds = import_bags([path], _topics(tmp_path, subsamples=10, flag=flag))
    exp = _bags.expected_samples()
    assert ds.meta["import"]["sampling"].startswith(
        "protraction flag" if flag else "maximum of the mean angle")
    np.testing.assert_array_equal(ds.tactile, exp["tactile"].astype(np.float32))
    # the recording starts with its first message: the flag at step 0, else the odometry at 3 ms
    start = 0.0 if flag else _bags.ODOM_PHASE
    np.testing.assert_allclose(ds.times, exp["times"] - start, atol=1e-9)
    grey = _bags.frame(int(exp["frames"][0]), 45, 80)[..., :1]
    np.testing.assert_array_equal(ds.visual[0], np.repeat(grey, 3, axis=2))


def test_several_bags_are_joined_in_time_order(tmp_path):
    _bags.write_recording(tmp_path / "b", seconds=2.0, t0_steps=100)  # the later half
    _bags.write_recording(tmp_path / "a", seconds=1.0)
    ds = import_bags([tmp_path / "b", tmp_path / "a"], _topics(tmp_path))
    _check_against_oracle(ds)


def test_frames_too_far_from_the_instant_are_dropped_and_counted(tmp_path):
    path = tmp_path / "rec"
    _bags.write_recording(path)
    topics = _topics(tmp_path)
    from dataclasses import replace

    ds = import_bags([path], replace(topics, max_offset=0.01))  # offsets 6 and 14 ms alternate
    exp = _bags.expected_samples()
    offsets = np.abs(exp["times"] - (_bags.CAM_PHASE + exp["frames"] / _bags.CAM_RATE))
    keep = offsets <= 0.01
    assert 0 < keep.sum() < len(keep)
    np.testing.assert_allclose(ds.times, exp["times"][keep], atol=1e-9)
    assert ds.meta["import"]["dropped"] == {"no camera.topic message within 0.01 s":
                                            int((~keep).sum())}


def test_contact_threshold_gives_contacts(tmp_path):
    path = tmp_path / "rec"
    _bags.write_recording(path)
    ds = import_bags([path], _topics(tmp_path, contact_threshold=0.02))
    xy = ds.tactile[:, 24:]
    np.testing.assert_array_equal(ds.contacts, np.hypot(xy[:, :24], xy[:, 24:]) > 0.02)
    assert ds.meta["import"]["contact_share"] == pytest.approx(ds.contacts.any(1).mean())


def test_memory_does_not_grow_with_the_recording():
    """The importer's buffers stay as small for a long stream as for a short one."""
    topics = Topics(camera=WHISKEYE.camera, whiskers=WHISKEYE.whiskers, pose="/p")

    def largest_buffer(seconds):
        roles = {t: r for r, (t, _) in topics.streams().items()}
        imp = _Importer(topics, roles)
        biggest = 0
        frame = SimpleNamespace(encoding="rgb8", height=45, width=80, step=240,
                                data=np.zeros(45 * 240, np.uint8))
        for k in range(int(seconds / 0.01)):
            ns = k * 10_000_000
            theta = SimpleNamespace(data=np.full(24, np.cos(2 * np.pi * k / 100 + np.pi)))
            imp.add("/head/theta", ns, theta)
            imp.add("/head/xy", ns, SimpleNamespace(data=np.zeros(48)))
            imp.add("/model/protracting", ns, SimpleNamespace(data=0 < k % 100 < 50))
            if k % 3 == 0:
                imp.add("/model/cam0/compressed", ns, frame)
            if k % 50 == 0:
                imp.add("/p", ns, SimpleNamespace(x=0.0, y=0.0, theta=0.1))
            biggest = max(biggest, max(len(b.items) for b in imp.buffers.values()),
                          len(imp.pending))
        imp.finish()
        return biggest, len(imp.kept)

    short, n_short = largest_buffer(5)
    long, n_long = largest_buffer(40)
    assert n_long > 4 * n_short and long == short and short <= 20


# -- the writer's round trip --------------------------------------------------------------------
def _dataset(n=6, seed=0, batches=1):
    rng = np.random.default_rng(seed)
    pose = lambda: np.c_[rng.uniform(-2, 2, (n, 2)), rng.uniform(-np.pi, np.pi, n)]
    per = n // batches
    times = np.tile(0.5 + np.arange(per), batches)
    return Dataset(rng.integers(0, 256, (n, 45, 80, 3), dtype=np.uint8),
                   rng.normal(0, 0.3, (n, 72)), pose(),
                   visual_right=rng.integers(0, 256, (n, 45, 80, 3), dtype=np.uint8),
                   odometry=pose(), base_poses=pose(), contacts=rng.random((n, 24)) < 0.3,
                   range=rng.uniform(0.04, 0.3, (n, 9)), times=times, meta={"set": "x"})


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_written_bag_imports_as_the_same_dataset(tmp_path, storage):
    ds = _dataset()
    topics = write_bag(ds, tmp_path / "bag", image_format="png", storage=storage)
    back = import_bags([tmp_path / "bag"], topics)
    for key, value in ds.arrays().items():
        if key in ("odometry", "times"):  # through a quaternion / integer nanoseconds
            np.testing.assert_allclose(getattr(back, key), value, atol=1e-9)
        else:
            np.testing.assert_array_equal(getattr(back, key), value, err_msg=key)
    assert back.meta["import"]["whisk_rate_hz"] == pytest.approx(1.0)


def test_range_topic_of_the_wrong_length_is_refused_by_name(tmp_path):
    from multipred.data.bags import BagError
    from multipred.data.bags.writer import SIMULATOR_TOPICS

    ds = _dataset()
    ds.range = ds.range[:, :8]  # a recording whose ring has 8 sensors, not the Robotino's 9
    topics = write_bag(ds, tmp_path / "bag", image_format="png")
    assert topics.range == SIMULATOR_TOPICS.range
    with pytest.raises(BagError, match=r"topic /whiskeye/body/ir: expected 9 infrared "
                                       r"distances per message, got 8"):
        import_bags([tmp_path / "bag"], topics)


def test_written_bag_with_jpeg_and_the_preset(tmp_path):
    ds = _dataset(n=6, batches=2)  # two recordings: laid out one after the other
    write_bag(ds, tmp_path / "bag")
    back = import_bags([tmp_path / "bag"], WHISKEYE)
    np.testing.assert_array_equal(back.tactile, ds.tactile)
    np.testing.assert_array_equal(back.poses, ds.base_poses)  # the preset's body pose
    np.testing.assert_allclose(back.times, 0.5 + np.arange(6), atol=1e-9)
    import cv2

    for i in range(len(ds)):  # exactly what a JPEG encode and decode of each frame gives
        _, buf = cv2.imencode(".jpg", ds.visual[i][..., ::-1])
        np.testing.assert_array_equal(back.visual[i], cv2.imdecode(buf, 1)[..., ::-1])
    assert back.meta["poses_from"] == "pose"


def test_written_bag_keeps_any_sample_times(tmp_path):
    """Samples at irregular instants (at least a whisk apart), the first one early."""
    ds = _dataset(n=4)
    ds = Dataset(ds.visual, ds.tactile, ds.poses, times=[0.05, 1.3, 2.3, 5.0])
    topics = write_bag(ds, tmp_path / "bag", image_format="png")
    back = import_bags([tmp_path / "bag"], topics)
    np.testing.assert_allclose(back.times, ds.times, atol=1e-9)
    np.testing.assert_array_equal(back.tactile, ds.tactile)
    np.testing.assert_array_equal(back.visual, ds.visual)


def test_writer_refuses_bad_input(tmp_path):
    ds = _dataset()
    write_bag(ds, tmp_path / "bag")
    with pytest.raises(ValueError, match="exists"):
        write_bag(ds, tmp_path / "bag")
    no_times = Dataset(ds.visual, ds.tactile, ds.poses)
    with pytest.raises(ValueError, match="dataset.times is needed"):
        write_bag(no_times, tmp_path / "b2")
    close = Dataset(ds.visual, ds.tactile, ds.poses, times=0.5 + 0.1 * np.arange(len(ds)))
    with pytest.raises(ValueError, match="less than one whisk"):
        write_bag(close, tmp_path / "b3")
    with pytest.raises(ValueError, match="times.0. must be at least one whisker time step"):
        write_bag(Dataset(ds.visual, ds.tactile, ds.poses, times=np.arange(len(ds)) * 1.0),
                  tmp_path / "b5")
    with pytest.raises(ValueError, match="image_format"):
        write_bag(ds, tmp_path / "b4", image_format="gif")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag"]


def test_suite_bags_all_or_nothing(tmp_path):
    from multipred.data.bags.writer import write_suite_bags

    good = _dataset(n=3)
    bad = Dataset(good.visual, good.tactile, good.poses)  # no times: cannot be a bag
    with pytest.raises(ValueError, match="dataset.times is needed"):
        write_suite_bags({"train": good, "test1": bad}, tmp_path / "bags")
    assert list(tmp_path.iterdir()) == []  # no folder, no temporary left behind
    folder = write_suite_bags({"train": good, "test1": good.subset([0, 1])}, tmp_path / "bags")
    assert sorted(p.name for p in folder.iterdir()) == ["test1", "topics.toml", "train"]
    topics = read_topics(folder / "topics.toml")
    assert len(import_bags([folder / "test1"], topics)) == 2
