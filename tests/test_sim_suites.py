import numpy as np
import pytest

pytest.importorskip("pybullet")

from multipred.cli import main
from multipred.data import load_suite
from simulation import WhiskEyeSim, generate_suite, get_arena
from simulation.suites import SUITES, suite_sizes


def test_paper_counts_and_scale():
    assert suite_sizes("sim") == {"train": 2400, **{f"test{i}": 400 for i in range(1, 7)}}
    assert suite_sizes("physical") == {"train": 1270, **{f"test{i}": 73 for i in range(1, 5)}}
    assert suite_sizes("sim", 0.01) == {"train": 24, **{f"test{i}": 4 for i in range(1, 7)}}
    with pytest.raises(ValueError, match="suite must be one of"):
        suite_sizes("mars")


def _area(a, b):
    return max(0, min(a[1], b[1]) - max(a[0], b[0])) * max(0, min(a[3], b[3]) - max(a[2], b[2]))


def test_sim_regions_arranged_for_loop_closures():
    reg = {s.name: s.batches[0].region for s in SUITES["sim"] if s.name != "train"}
    assert _area(reg["test2"], reg["test3"]) > 10  # same ground
    assert _area(reg["test5"], reg["test6"]) > 10
    assert 0 < _area(reg["test5"], reg["test1"]) <= 0.5 * _area(reg["test1"], reg["test1"])
    assert all(_area(reg["test4"], reg[k]) == 0 for k in reg if k != "test4")
    starts = {s.name: s.batches[0].start for s in SUITES["sim"] if s.name != "train"}
    assert np.hypot(starts["test2"][0] - starts["test3"][0],
                    starts["test2"][1] - starts["test3"][1]) > 2  # different starts


def test_every_start_pose_is_free():
    for specs in SUITES.values():
        for spec in specs:
            with WhiskEyeSim(get_arena(spec.arena, spec.layout), seed=0) as sim:
                for b in spec.batches:
                    sim.robot.reset(*b.start)  # raises if the robot would touch anything


def test_small_suite_regenerates_bit_identically(tmp_path):
    a = generate_suite("physical", seed=2, scale=0.02, progress=False)
    assert list(a) == ["train", "test1", "test2", "test3", "test4"]
    assert len(a["train"]) == 25 and all(len(a[f"test{i}"]) == 1 for i in range(1, 5))
    assert a["train"].meta["suite"] == "physical" and len(a["train"].meta["batches"]) == 5
    assert a["test3"].meta["arena"]["layout"] == "test3"
    b = generate_suite("physical", seed=2, scale=0.02, progress=False, sets=["train"])
    assert b["train"] == a["train"]
    c = generate_suite("physical", seed=3, scale=0.02, progress=False, sets=["train"])
    assert not np.array_equal(c["train"].tactile, a["train"].tactile)
    with pytest.raises(ValueError, match="unknown"):
        generate_suite("physical", sets=["test9"], progress=False)
    with pytest.raises(ValueError, match="scale"):
        generate_suite("sim", scale=0, progress=False)


def test_command_writes_one_file_per_set(tmp_path, capsys):
    out = tmp_path / "suite"
    rc = main(["simulate", "--suite", "sim", "--scale", "0.005", "--seed", "1", "--out", str(out),
               "--sets", "train", "test4", "--no-progress", "--mat"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "train" in text and "test4" in text and "samples/s" in text
    assert sorted(p.name for p in out.glob("*.npz")) == ["test4.npz", "train.npz"]
    suite = load_suite(out)
    assert len(suite["train"]) == 12 and len(suite["test4"]) == 2
    from multipred.data import read_matlab
    assert read_matlab(out / "test4") == suite["test4"]
    assert main(["simulate", "--suite", "sim", "--scale", "-2", "--out", str(out)]) == 2
    assert "--scale must be a positive number" in capsys.readouterr().err


def test_missing_pybullet_names_the_extra(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "pybullet", None)
    with pytest.raises(ImportError, match=r"multipred\[sim\]"):
        WhiskEyeSim(get_arena("sim"), seed=0)


def test_trial_suite_laps_through_free_doorways_with_robotino_odometry():
    from simulation.suites import ROBOTINO_ODOMETRY

    assert suite_sizes("trial") == {"train": 2400, "run": 3000}
    train, run = SUITES["trial"]
    assert train == SUITES["sim"][0] and run.odometry == ROBOTINO_ODOMETRY
    legs = run.batches[0].legs
    transits = [leg for leg in legs if leg[2]]
    assert len(transits) == 12 and sum(leg[0] for leg in legs) == run.batches[0].n
    with WhiskEyeSim(get_arena("sim", None), seed=0) as sim:
        for _n, _region, waypoints in transits:
            for x, y in waypoints:
                for th in np.linspace(-np.pi, np.pi, 16, endpoint=False):
                    sim.robot.reset(x, y, th)       # raises if a waypoint is not free
    # both lap directions pass each doorway: revisits from other headings
    doors = [tuple(leg[2]) for leg in transits]
    assert any(d[::-1] in doors for d in doors)


def test_odometry_scale_error_is_systematic():
    from simulation.recorder import OdometryConfig

    cfg = OdometryConfig(translation_noise=0.0, rotation_noise=0.0, drift_rate=0.0,
                         translation_scale=0.1, rotation_scale=0.0)
    with WhiskEyeSim(get_arena("sim", None), seed=4, odometry=cfg) as sim:
        ds = sim.record(12, (-2.2, -2.4, 0.4), region=(-4.5, -0.5, -2.8, -0.2))
    true_len = np.hypot(*np.diff(ds.base_poses[:, :2], axis=0).T).sum()
    odo_len = np.hypot(*np.diff(ds.odometry[:, :2], axis=0).T).sum()
    assert true_len > 0.05
    # per tick the read distance is 1.1 x the true one; sample-to-sample chords shorten both
    # alike, so the ratio holds to the curvature's second order
    assert odo_len / true_len == pytest.approx(1.1, rel=0.01)
    np.testing.assert_allclose(np.diff(ds.odometry[:, 2]) % (2 * np.pi),
                               np.diff(ds.base_poses[:, 2]) % (2 * np.pi), atol=1e-9)


def test_region_schedule_is_followed_and_checked():
    with WhiskEyeSim(get_arena("sim", None), seed=1) as sim:
        with pytest.raises(ValueError, match="region_schedule"):
            sim.record(4, (-2.2, -2.4, 0.4), region_schedule=[(2, (0, 1, 0, 1)), (1, (0, 1, 0, 1))])
        sim.record(3, (-2.2, -2.4, 0.4),
                   region_schedule=[(0, (-4.5, -0.5, -2.8, -0.2)),
                                    (2, (0.5, 4.5, -2.8, -0.2), ((-0.8, -1.55), (0.8, -1.55)))])
        assert sim.behaviour.region == (0.5, 4.5, -2.8, -0.2)
        assert sim.behaviour.route or sim.behaviour.mode == "orient"
