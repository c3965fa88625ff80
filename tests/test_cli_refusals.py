"""Shapes, not counts; nothing dropped silently; one line, early, for every refusal; and every
command driven with a bad path, a bad value and a missing input without a traceback."""

import json

import numpy as np
import pytest

from multipred.cli import COMMANDS, main
from tests.cli_fixtures import IMAGE, make_data, refused, snapshot, tiny_profile, tiny_set


@pytest.fixture
def exported(tmp_path, monkeypatch, capsys):
    tiny_profile(monkeypatch)
    data = make_data(tmp_path / "data")
    assert main(["train", "--model", "multipred", "--data", str(data),
                 "--out", str(tmp_path / "mpn"), "--no-resume", "--no-amortise"]) == 0
    assert main(["export", str(tmp_path / "mpn"), "--out", str(tmp_path / "rt.npz")]) == 0
    capsys.readouterr()
    return tmp_path, data, tmp_path / "rt.npz"


# -- 3: shapes, not counts ------------------------------------------------------------------
def test_runtime_checks_height_width_channels(exported):
    from multipred.runtime import load

    _, _, rt = exported
    loc = load(rt, amortised=False, max_iter=5)
    tactile = np.zeros(72)
    ok = np.zeros(IMAGE, np.uint8)
    loc.step({"visual": ok, "tactile": tactile}, raw=True)
    loc.step({"visual": ok.reshape(-1), "tactile": tactile}, raw=True)  # a flattened frame
    turned = np.zeros((IMAGE[1], IMAGE[0], IMAGE[2]), np.uint8)  # same count, other shape
    with pytest.raises(ValueError, match=r"image shape \(5, 4, 3\).*trained on \(4, 5, 3\)"):
        loc.step({"visual": turned, "tactile": tactile}, raw=True)
    with pytest.raises(ValueError, match="one raw image of shape"):
        loc.step({"visual": ok.reshape(IMAGE[0] * IMAGE[1], 3), "tactile": tactile}, raw=True)


def test_localise_refuses_frames_of_another_shape(exported, capsys):
    root, _, rt = exported
    other = root / "turned"
    other.mkdir()
    tiny_set(5, n=5, image=(IMAGE[1], IMAGE[0], IMAGE[2])).save(other / "test1.npz")
    before = snapshot(root)
    refused(main, capsys, ["localise", "--model", rt, "--data", other, "--no-amortised"],
            "set 'test1': image shape (5, 4, 3) (height, width, channels), but the model was "
            "trained on (4, 5, 3)")
    assert snapshot(root) == before


# -- 4: nothing dropped silently ------------------------------------------------------------
def test_an_incomplete_mat_set_is_named(tmp_path, monkeypatch, capsys):
    from multipred.data.matlab import write_matlab

    tiny_profile(monkeypatch)
    data = tmp_path / "mat"
    for i, name in enumerate(("train", "test1", "test2")):
        write_matlab(tiny_set(i, n=5), data / name)
    (data / "test2" / "xy.mat").unlink()
    before = snapshot(tmp_path)
    refused(main, capsys, ["evaluate", "--control", "random", "--data", data],
            "set 'test2' of the authors' .mat layout is incomplete: missing xy.mat")
    assert snapshot(tmp_path) == before


def test_mat_sets_beside_npz_sets_are_not_left_out(tmp_path):
    from multipred.data import load_suite
    from multipred.data.matlab import write_matlab

    data = make_data(tmp_path / "d")
    write_matlab(tiny_set(3, n=5), data / "test1")  # the same set in both layouts: fine
    assert list(load_suite(data)) == ["train", "test1"]
    write_matlab(tiny_set(4, n=5), data / "test2")
    with pytest.raises(ValueError, match=r"\.mat sets \['test2'\] with no \.npz"):
        load_suite(data)


def test_no_test_sets_and_mixed_seeds_are_said(tmp_path, monkeypatch, capsys):
    tiny_profile(monkeypatch)
    data = make_data(tmp_path / "d", names=("train",))
    assert main(["evaluate", "--control", "random", "--data", str(data)]) == 0
    assert "note: the data holds no test sets; scoring train instead" in capsys.readouterr().out
    tiny_set(7, n=5, meta={"suite": "sim", "seed": 3, "scale": 0.01}).save(data / "test1.npz")
    assert main(["evaluate", "--control", "random", "--data", str(data)]) == 0
    assert "note: the sets come from different seeds: train 0, test1 3" in \
        capsys.readouterr().out


# -- 5: one line, early -----------------------------------------------------------------------
def test_messages_name_the_option_and_the_file(exported, capsys):
    root, data, rt = exported
    (root / "mpn" / "preprocessor.json").write_text('{"format": ')  # truncated
    before = snapshot(root)
    refused(main, capsys, ["localise", "--model", rt, "--data", data, "--tol", "abc"],
            "--tol must be 'reference' or a number")
    refused(main, capsys, ["localise", "--model", rt, "--data", data], "--no-amortised")
    refused(main, capsys, ["localise", "--model", rt, "--data", data, "--max-iter", "-1"],
            "--max-iter")
    refused(main, capsys, ["localise", "--model", rt, "--data", data, "--no-amortised",
                           "--sets", ","], "--sets names no set")
    refused(main, capsys, ["export", root / "mpn", "--out", root / "b.npz"],
            "preprocessor.json")
    assert snapshot(root) == before


def test_a_text_file_is_not_called_pickled(tmp_path, capsys):
    (tmp_path / "train.npz").write_text("x,y\n1,2\n")
    before = snapshot(tmp_path)
    line = refused(main, capsys, ["evaluate", "--control", "random", "--data",
                                  tmp_path / "train.npz"], "not an .npz file")
    assert "pickle" not in line
    assert snapshot(tmp_path) == before


def test_reproduce_command_takes_the_mat_layout(tmp_path, monkeypatch, capsys):
    from multipred.data.matlab import write_matlab
    from multipred.experiments import runner

    data = tmp_path / "mat"
    for i, name in enumerate(("train", "test1")):
        write_matlab(tiny_set(i, n=5), data / name)
    seen = {}
    monkeypatch.setattr(runner, "reproduce", lambda *a, **k: seen.update(k))
    assert main(["reproduce", "--data", str(data), "--out", str(tmp_path / "run"),
                 "--quiet"]) == 0, capsys.readouterr().err
    assert seen["data"] == str(data)


def test_reproduce_takes_the_mat_layout_simulate_writes(tmp_path):
    from multipred.data.matlab import write_matlab
    from multipred.experiments.stages import files_digest, make_data

    data = tmp_path / "mat"
    for i, name in enumerate(("train", "test1")):
        write_matlab(tiny_set(i, n=5), data / name)
    digest = files_digest(data)
    sizes = make_data(tmp_path / "stage", {}, suite="sim", seed=0, scale=1.0,
                      data_dir=str(data), progress=False)
    assert sizes == {"train": 5, "test1": 5}
    write_matlab(tiny_set(9, n=5), data / "test1")
    assert files_digest(data) != digest


# -- every command: a bad path, a bad value and a missing input; never a traceback ------------
CASES = {
    "demo": [["--out", "DATA/train.npz"], ["--samples", "0"], ["--out", ""]],
    "simulate": [["--out", "DATA/train.npz"], ["--scale", "-1", "--out", "NEW"],
                 ["--out", ""]],
    "train": [["--model", "multipred", "--data", "DATA", "--out", "DATA/train.npz/x"],
              ["--model", "multipred", "--data", "DATA", "--out", "NEW", "--epochs", "0"],
              ["--model", "multipred", "--data", "NONE", "--out", "NEW"]],
    "evaluate": [["--control", "random", "--data", "DATA", "--out", "DATA/train.npz"],
                 ["--control", "random", "--data", "DATA", "--out", ""],
                 ["--model-dir", "NONE", "--data", "DATA"]],
    "reproduce": [["--data", "DATA/train.npz", "--out", "NEW"],
                  ["--scale", "3", "--out", "NEW"],
                  ["--data", "NONE", "--out", "NEW"]],
    "combine": [["NONE", "NONE", "--out", "NEW"], ["DATA", "DATA", "--out", ""],
                ["NONE", "--out", "NEW"]],
    "export": [["NONE", "--out", "NEW/rt.npz"], ["DATA", "--out", "NEW/rt.npz",
                                                  "--amortise-samples", "1"],
               ["DATA", "--out", "NEW/rt.npz"]],
    "localise": [["--model", "DATA/train.npz", "--data", "DATA"],
                 ["--model", "NONE", "--data", "DATA", "--tol", "x"],
                 ["--model", "NONE", "--data", "DATA"]],
    "import-bag": [["NONE", "--preset", "whiskeye", "--out", "DATA", "--set", "train"],
                   ["NONE", "--preset", "whiskeye", "--out", "NEW", "--set", "a/b"],
                   ["NONE", "--preset", "whiskeye", "--out", "NEW", "--set", "run"]],
    "slam": [["--views", "oracle", "--data", "DATA", "--out", "DATA/train.npz"],
             ["--views", "oracle", "--data", "DATA", "--out", "NEW", "--cell-size", "-1"],
             ["--views", "oracle", "--data", "NONE", "--out", "NEW"]],
}


def test_the_cases_cover_every_command():
    assert set(CASES) == set(COMMANDS)


@pytest.mark.parametrize("command, case", [(c, i) for c in CASES for i in range(3)])
def test_every_command_refuses_in_one_line(command, case, tmp_path, capsys):
    if command == "simulate":
        pytest.importorskip("pybullet")
    data = make_data(tmp_path / "data")
    args = [a.replace("DATA", str(data)).replace("NONE", str(tmp_path / "none"))
            .replace("NEW", str(tmp_path / "new")) for a in CASES[command][case]]
    before = snapshot(tmp_path)
    try:
        code = main([command, *args])
    except SystemExit as exc:  # argparse's own refusal: usage and one error line
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1].startswith(f"multipred {command}: error: "), err
    assert snapshot(tmp_path) == before
    assert not (tmp_path / "new").exists()
    json.dumps(err)  # plain text
