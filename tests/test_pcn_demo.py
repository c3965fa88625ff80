"""The temporary main job ``multipred demo`` runs, reports and saves a loadable model."""

from multipred import MultiPredNet
from multipred.cli import main


def test_demo_runs_and_saves(tmp_path, capsys):
    out = tmp_path / "demo.npz"
    assert main(["demo", "--samples", "60", "--epochs", "2", "--every", "1",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "epoch    2" in text and "random control" in text and "tactile only" in text
    net = MultiPredNet.load(out)
    assert net.input_dims_ == {"visual": 120, "tactile": 24} and len(net.history_) == 2


def test_demo_refuses_bad_arguments(capsys):
    assert main(["demo", "--samples", "3"]) == 2
    assert "--samples" in capsys.readouterr().err
