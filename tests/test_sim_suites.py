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
