"""``multipred import-bag`` and ``simulate --bag``: the round trip, the output policy, and every
bad input refused with one line that names the topic or key, a non-zero exit and nothing
written."""

from __future__ import annotations

import numpy as np
import pytest

from multipred.cli import main
from multipred.data import Dataset
from tests import _bags

pytest.importorskip("rosbags")


def _topics_file(tmp_path, text=None):
    path = tmp_path / "topics.toml"
    path.write_text(text or _bags.TOPICS_TOML.format(subsamples=1))
    return path


def _array(T, n, value=0.1):
    layout = T["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
    return T["std_msgs/msg/Float32MultiArray"](layout=layout,
                                               data=np.full(n, value, np.float32))


def test_import_writes_the_set_and_replaces_only_its_own_file(tmp_path, capsys):
    _bags.write_recording(tmp_path / "rec")
    out = tmp_path / "data"
    args = ["import-bag", str(tmp_path / "rec"), "--topics", str(_topics_file(tmp_path)),
            "--out", str(out), "--set", "train", "--no-progress"]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "4 samples" in text and "whisk rate 2.00 Hz" in text and "kept 4 samples" in text
    ds = Dataset.load(out / "train.npz")
    assert len(ds) == 4 and ds.meta["import"]["kept"] == 4 and ds.meta["set"] == "train"
    assert main(args) == 0 and "replaced the previous import" in capsys.readouterr().out
    other = tmp_path / "other"
    ds.subset([0, 1]).save(other / "train.npz")  # meta says import-bag: replaceable
    foreign = Dataset(ds.visual, ds.tactile, ds.poses, meta={"set": "train"})
    foreign.save(other / "train.npz")
    before = (other / "train.npz").read_bytes()
    args[args.index(str(out))] = str(other)
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "was not written by import-bag" in err and "\n" not in err
    assert (other / "train.npz").read_bytes() == before


def _ros1_truncated(tmp_path):
    path = tmp_path / "full.bag"
    _bags.write_recording(path, kind="ros1")
    cut = tmp_path / "cut.bag"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    return cut


def _ros2_truncated(tmp_path):
    _bags.write_recording(tmp_path / "cut")
    db = tmp_path / "cut" / "cut.db3"
    db.write_bytes(db.read_bytes()[:4096])
    return tmp_path / "cut"


def _junk(tmp_path):
    path = tmp_path / "junk.bag"
    path.write_bytes(b"not a bag at all\n" * 50)
    return path


def _with(**kw):
    def make(tmp_path):
        _bags.write_recording(tmp_path / "rec", **kw)
        return tmp_path / "rec"
    return make


BAD = {
    "missing topic": (_with(overrides={"/pose": None}), None,
                      "topic /pose (pose.topic) is not in"),
    "unexpected type": (_with(overrides={"/theta": (
        "std_msgs/msg/Float64MultiArray",
        lambda T, ns: T["std_msgs/msg/Float64MultiArray"](
            layout=T["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0),
            data=np.zeros(24)))}),
        None, "topic /theta (whiskers.theta) carries std_msgs/msg/Float64MultiArray"),
    "wrong length": (_with(overrides={"/xy": ("std_msgs/msg/Float32MultiArray",
                                              lambda T, ns: _array(T, 47))}),
                     None, "topic /xy: expected 48 values per message"),
    "NaN": (_with(overrides={"/theta": ("std_msgs/msg/Float32MultiArray",
                                        lambda T, ns: _array(T, 24, np.nan))}),
            None, "topic /theta: the message at"),
    "no whisk cycle": (_with(overrides={"/protracting": (
        "std_msgs/msg/Bool", lambda T, ns: T["std_msgs/msg/Bool"](data=True))}),
        None, "no whisk cycle in"),
    "unreadable bag": (_junk, None, "cannot read bag(s)"),
    "truncated ROS 1 bag": (_ros1_truncated, None, "cannot read bag(s)"),
    "truncated ROS 2 bag": (_ros2_truncated, None, "cannot read bag(s)"),
    "no such bag": (lambda tmp_path: tmp_path / "nothing.bag", None, "no such file or folder"),
    "unknown key": (_with(), _bags.TOPICS_TOML.format(subsamples=1).replace(
        "[whiskers]\n", "[whiskers]\ncolour = 1\n"), "unknown key whiskers.colour"),
    "bad TOML": (_with(), "[camera\n", "not valid TOML"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_one_line_non_zero_exit_nothing_written(tmp_path, capsys, case):
    make, topics_text, needle = BAD[case]
    bag = make(tmp_path)
    out = tmp_path / "data"
    code = main(["import-bag", str(bag), "--topics", str(_topics_file(tmp_path, topics_text)),
                 "--out", str(out), "--set", "train", "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert needle in err, err
    assert "\n" not in err and err.startswith("multipred import-bag: error: ")
    assert not out.exists()


def test_a_topic_absent_from_the_bag_is_named(tmp_path, capsys):
    _bags.write_recording(tmp_path / "rec")
    code = main(["import-bag", str(tmp_path / "rec"), "--preset", "whiskeye", "--out",
                 str(tmp_path / "d"), "--set", "s", "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err and not (tmp_path / "d").exists()
    assert "topic /model/cam0/compressed (camera.topic) is not in" in err and "/theta" in err


def test_bad_set_name_refused_before_reading(tmp_path, capsys):
    code = main(["import-bag", str(tmp_path / "none"), "--preset", "whiskeye", "--out",
                 str(tmp_path / "d"), "--set", "../up", "--no-progress"])
    assert code == 2 and "--set must be a plain name" in capsys.readouterr().err


def test_simulate_bag_import_round_trip(tmp_path, capsys):
    pytest.importorskip("pybullet")
    import cv2

    data, bags = tmp_path / "data", tmp_path / "bags"
    assert main(["simulate", "--suite", "physical", "--scale", "0.04", "--sets", "test1",
                 "--out", str(data), "--bag", str(bags), "--no-progress",
                 "--no-diagnostics"]) == 0
    assert sorted(p.name for p in bags.iterdir()) == ["test1", "topics.toml"]
    assert main(["import-bag", str(bags / "test1"), "--topics", str(bags / "topics.toml"),
                 "--out", str(tmp_path / "back"), "--set", "test1", "--no-progress"]) == 0
    a, b = Dataset.load(data / "test1.npz"), Dataset.load(tmp_path / "back" / "test1.npz")
    assert len(a) == len(b) >= 2
    assert a.range is not None  # the infrared ring travels through the bag too
    for key in ("tactile", "poses", "base_poses", "contacts", "range"):
        np.testing.assert_array_equal(getattr(b, key), getattr(a, key), err_msg=key)
    np.testing.assert_allclose(b.odometry, a.odometry, atol=1e-9)
    np.testing.assert_allclose(b.times, a.times, atol=1e-9)
    for eye in ("visual", "visual_right"):  # up to JPEG compression, exactly
        for i in range(len(a)):
            _, buf = cv2.imencode(".jpg", getattr(a, eye)[i][..., ::-1])
            np.testing.assert_array_equal(getattr(b, eye)[i], cv2.imdecode(buf, 1)[..., ::-1])
    capsys.readouterr()
    assert main(["simulate", "--suite", "physical", "--scale", "0.04", "--sets", "test1",
                 "--out", str(data), "--bag", str(bags), "--no-progress"]) == 2
    assert "--bag" in capsys.readouterr().err


def test_help_and_lazy_rosbags():
    """``import-bag --help`` explains itself, and importing the bag package (or multipred)
    does not import rosbags."""
    import subprocess
    import sys

    code = ("import sys, multipred, multipred.data.bags, multipred.cli.import_bag; "
            "assert 'rosbags' not in sys.modules and 'cv2' not in sys.modules")
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0
    with pytest.raises(SystemExit) as e:
        main(["import-bag", "--help"])
    assert e.value.code == 0
