"""The output policy of every command: no output over an input, a data set or another
command's file; a folder records what wrote it and readers refuse one whose files disagree;
one writer at a time; nothing left behind by a refusal; file modes follow the umask."""

import importlib.util
import json
import os

import pytest

from multipred.cli import main
from tests.cli_fixtures import make_data, refused, snapshot, tiny_profile


@pytest.fixture
def work(tmp_path, monkeypatch):
    tiny_profile(monkeypatch)
    data = make_data(tmp_path / "data")
    return tmp_path, data


@pytest.fixture
def trained(work, capsys):
    root, data = work
    assert main(["train", "--model", "multipred", "--data", str(data),
                 "--out", str(root / "mpn"), "--no-resume"]) == 0
    capsys.readouterr()
    return root, data, root / "mpn"


# -- 1: an output never overwrites an input, a data set or another command's file ------------
@pytest.mark.parametrize("source, target, needle", [
    ("data/train.npz", "data/train.npz", "is one of this command's inputs"),
    ("data", "data/train.npz", "lies in the data folder"),
    ("data", "data/metrics.json", "lies in the data folder"),
    ("data", "", "--out is empty"),
    ("data", "data/train.npz/m.json", "is a file, not a folder"),
])
def test_evaluate_out_never_lands_on_data(work, capsys, source, target, needle):
    root, _ = work
    before = snapshot(root)
    out = str(root / target) if target else ""
    refused(main, capsys, ["evaluate", "--control", "random", "--data", root / source,
                           "--out", out], needle)
    assert snapshot(root) == before


def test_train_refuses_a_data_folder_and_another_kind(trained, capsys):
    root, data, mpn = trained
    before = snapshot(root)
    if importlib.util.find_spec("pybullet") is not None:
        refused(main, capsys, ["simulate", "--out", data, "--scale", "0.01"],
                "without a record of 'multipred simulate'")
    refused(main, capsys, ["train", "--model", "multipred", "--data", data / "train.npz",
                           "--out", data], "--out")
    refused(main, capsys, ["train", "--model", "jmvae-zero", "--data", data, "--out", mpn],
            "holds a 'multipred' model")
    assert snapshot(root) == before


def test_export_and_combine_refuse_their_inputs_and_foreign_files(trained, capsys):
    root, data, mpn = trained
    run = root / "run"
    run.mkdir()
    (run / "metrics.json").write_text(json.dumps({"run": {"seed": 0}}))
    before = snapshot(root)
    refused(main, capsys, ["export", mpn, "--out", data / "test1.npz"], "--out")
    refused(main, capsys, ["export", mpn, "--out", mpn / "model.npz"],
            "was written by 'multipred train'")
    refused(main, capsys, ["export", root / "rt0.npz", "--out", root / "rt0.npz"], "inputs")
    refused(main, capsys, ["combine", run, run, "--out", run], "one-seed run")
    refused(main, capsys, ["demo", "--out", data / "train.npz", "--samples", "10"], "data")
    refused(main, capsys, ["demo", "--out", root, "--samples", "10"], "is a folder")
    assert snapshot(root) == before


def test_an_interrupted_train_continues_in_its_folder(work, capsys, monkeypatch):
    from multipred.experiments import models as models_mod
    from multipred.pcn import MultiPredNet

    root, data = work
    monkeypatch.setattr(models_mod, "CHECKPOINT_EVERY", 1)
    real_fit, calls = MultiPredNet.fit, []

    def interrupted(self, *a, **k):  # the second epoch is interrupted, after a checkpoint
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real_fit(self, *a, **k)

    monkeypatch.setattr(MultiPredNet, "fit", interrupted)
    args = ["train", "--model", "multipred", "--data", str(data), "--out", str(root / "m"),
            "--epochs", "2"]
    assert main(args) == 130
    assert list((root / "m" / "checkpoints").rglob("*.npz"))
    monkeypatch.setattr(MultiPredNet, "fit", real_fit)
    assert main(args) == 0, capsys.readouterr().err
    assert (root / "m" / "model.npz").is_file()


def test_overwriting_its_own_output_is_said_in_one_line(work, capsys):
    root, data = work
    out = root / "m.json"
    args = ["evaluate", "--control", "random", "--data", str(data), "--out", str(out)]
    assert main(args) == 0
    assert "\noverwriting" not in "\n" + capsys.readouterr().out
    assert main(args) == 0
    said = [line for line in capsys.readouterr().out.splitlines()
            if line.startswith("overwriting")]
    assert said == [f"overwriting {out} (an earlier output of 'multipred evaluate')"]
    assert json.loads(out.read_text())["written_by"] == "multipred evaluate"


def test_a_refused_command_leaves_no_folder(work, capsys):
    root, _data = work
    before = snapshot(root)
    refused(main, capsys, ["train", "--model", "multipred", "--data", root / "none.npz",
                           "--out", root / "new" / "deep"], "no such data file")
    refused(main, capsys, ["evaluate", "--control", "random", "--data", root / "none",
                           "--out", root / "new2" / "m.json"], "no such data file")
    only_train = make_data(root / "only-train", names=("train",))
    before = snapshot(root)
    refused(main, capsys, ["reproduce", "--data", only_train, "--out", root / "new3" / "run",
                           "--quiet"], "at least one test set")
    assert not any((root / n).exists() for n in ("new", "new2", "new3"))
    assert snapshot(root) == before


# -- 2: a folder records what wrote it; readers refuse a folder whose files disagree ----------
def test_train_records_the_folder(trained):
    from multipred._record import RECORD, sha256_of

    _, _, mpn = trained
    rec = json.loads((mpn / RECORD).read_text())
    assert rec["command"] == "train" and rec["model"] == "multipred"
    assert len(rec["data_digest"]) == 16
    assert rec["files"] == {n: sha256_of(mpn / n)
                            for n in ("entry.json", "model.npz", "preprocessor.json")}


def test_a_stale_model_file_is_named_not_exported(trained, capsys, tmp_path):
    from multipred.pcn import MultiPredNet

    root, data, mpn = trained
    other = MultiPredNet({"visual": [4], "tactile": [4]}, latent=2, seed=9)
    other.fit({"visual": [[0.1] * 60] * 3, "tactile": [[0.2] * 72] * 3}, epochs=1,
              progress=False)
    other.save(mpn / "model.npz")  # a file from elsewhere, put in by hand
    before = snapshot(root)
    refused(main, capsys, ["export", mpn, "--out", root / "rt.npz"], f"{mpn / 'model.npz'}")
    refused(main, capsys, ["evaluate", "--model-dir", mpn, "--data", data], "model.npz")
    assert snapshot(root) == before


def test_entry_of_another_kind_is_named(trained, capsys):
    root, _data, mpn = trained
    info = json.loads((mpn / "entry.json").read_text())
    (mpn / "entry.json").write_text(json.dumps({**info, "model": "jmvae-zero"}))
    before = snapshot(root)
    refused(main, capsys, ["export", mpn, "--out", root / "rt.npz"], "entry.json")
    assert snapshot(root) == before


def test_a_crash_while_writing_keeps_the_old_file_and_the_folder_is_refused(
        trained, capsys, monkeypatch):
    from pathlib import Path

    root, data, mpn = trained
    old_entry = (mpn / "entry.json").read_bytes()
    real = Path.write_text

    def disk_full(self, text, *a, **k):
        if self.name.startswith(".entry.json."):  # the temporary file of entry.json
            real(self, text[:10])
            raise OSError("No space left on device")
        return real(self, text, *a, **k)

    monkeypatch.setattr(Path, "write_text", disk_full)
    refused(main, capsys, ["train", "--model", "multipred", "--data", data, "--out", mpn,
                           "--no-resume", "--seed", "1"], "No space left on device")
    monkeypatch.undo()
    tiny_profile(monkeypatch)
    assert (mpn / "entry.json").read_bytes() == old_entry
    assert not [p.name for p in mpn.iterdir() if p.name.startswith(".entry.json.")]
    before = snapshot(root)
    refused(main, capsys, ["export", mpn, "--out", root / "rt.npz"], f"{mpn / 'model.npz'}")
    assert snapshot(root) == before


def test_a_second_writer_is_refused(trained, capsys):
    import fcntl

    from multipred.cli._output import LOCK

    root, data, mpn = trained
    before = snapshot(root)
    with open(mpn / LOCK, "a+") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        refused(main, capsys, ["train", "--model", "multipred", "--data", data, "--out", mpn,
                               "--no-resume"], "another multipred command is writing")
    assert snapshot(root) == before


def test_json_and_npz_files_follow_the_umask(work, capsys):
    root, data = work
    old = os.umask(0o027)
    try:
        assert main(["train", "--model", "multipred", "--data", str(data),
                     "--out", str(root / "m"), "--no-resume"]) == 0
    finally:
        os.umask(old)
    for name in ("model.npz", "entry.json", "preprocessor.json"):
        assert (root / "m" / name).stat().st_mode & 0o777 == 0o640, name


@pytest.mark.parametrize("layout", ["stages", "seed-0/stages"])
def test_an_interrupted_reproduce_is_resumed_in_its_folder(tmp_path, capsys, layout):
    """A run killed before its record was written holds only its stage cache (one seed:
    stages/; several seeds: seed-<S>/stages/); the same command continues there."""
    from multipred.cli._output import CommandError, check_folder_output
    from multipred.cli.reproduce import _a_run

    out = tmp_path / "run"
    (out / layout / "data-0123").mkdir(parents=True)
    assert check_folder_output(out, command="reproduce", owned=_a_run) == out
    other = tmp_path / "other"
    (other / "seed-0" / "notes").mkdir(parents=True)
    with pytest.raises(CommandError, match="did not write"):
        check_folder_output(other, command="reproduce", owned=_a_run)
