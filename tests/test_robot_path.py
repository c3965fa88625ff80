"""The README's robot path, exactly as written, on a tiny model: train -> export -> load -> step.

``multipred train`` fits the amortised first guess, so the exported file loads with the runtime's
defaults (``amortised=True``); ``multipred localise`` runs at its default operating point.
"""

import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("numba")

from multipred.data import Dataset
from multipred.runtime import load

SHAPE = (3, 4, 3)  # tiny images: 36 visual inputs


def _places(n, seed, offset=0):
    """Samples along a path whose images and whiskers follow the pose (so places repeat)."""
    rng = np.random.default_rng(seed)
    h = np.linspace(0, 1, n)[:, None] * [1.0, 0.5] + offset
    proj = np.random.default_rng(99).random((2, 36))
    img = np.clip(h @ proj * 200 + rng.integers(0, 10, (n, 36)), 0, 255).astype(np.uint8)
    tac = h @ np.random.default_rng(98).normal(size=(2, 72)) + 0.01 * rng.normal(size=(n, 72))
    return Dataset(img.reshape(n, *SHAPE), tac, np.c_[h * 2, np.zeros(n)])


def _cli(*args):
    p = subprocess.run([sys.executable, "-m", "multipred.cli", *map(str, args)], check=False,
                       capture_output=True, text=True, timeout=600)
    return p.returncode, p.stdout, p.stderr


def test_the_readme_robot_path_runs_as_written(tmp_path, monkeypatch):
    data = tmp_path / "data"
    _places(40, 0).save(data / "train.npz")
    _places(12, 1).save(data / "test1.npz")
    _places(12, 2).save(data / "test2.npz")  # the same places again
    code, out, err = _cli("train", "--model", "multipred", "--data", data, "--out",
                          tmp_path / "MODEL_DIR", "--epochs", "1", "--no-resume",
                          "--amortise-samples", "30")
    assert code == 0, err
    monkeypatch.chdir(tmp_path)
    code, out, err = _cli("export", "MODEL_DIR", "--out", "whiskeye.npz")
    assert code == 0, err
    assert "no amortised guess" not in out

    loc = load("whiskeye.npz", threshold=0.3, max_iter=5)
    assert loc.amortised  # the runtime's default start is there
    test1, test2 = _places(12, 1), _places(12, 2)
    steps = []
    for ds in (test1, test2):
        for i in range(len(ds)):
            r = loc.step({"visual": ds.visual[i], "tactile": ds.tactile[i]},
                         pose=ds.poses[i], raw=True)
            steps.append(r)
            assert r.z.shape == (100,) and np.all(np.isfinite(r.z))
            assert r.start == "amortised" or r.start == "warm"
            assert 1 <= r.n_iter <= 5
    assert steps[0].start == "amortised"  # nothing to warm-start from at the first sample
    assert any(r.is_relocalisation for r in steps[12:])  # the second pass revisits

    code, out, err = _cli("localise", "--model", "whiskeye.npz", "--data", data,
                          "--threshold", "0.3", "--no-progress")
    assert code == 0, err
    assert "24 samples from test1, test2" in out
    assert "updates per sample median 5, max 5" in out  # the default operating point


def test_train_without_the_amortised_guess_says_how_to_load(tmp_path):
    data = tmp_path / "data"
    _places(30, 0).save(data / "train.npz")
    code, _, err = _cli("train", "--model", "multipred", "--data", data, "--out",
                        tmp_path / "m", "--epochs", "1", "--no-resume", "--no-amortise")
    assert code == 0, err
    code, out, err = _cli("export", tmp_path / "m", "--out", tmp_path / "w.npz")
    assert code == 0 and "no amortised guess" in out
    with pytest.raises(ValueError, match="no-amortise.*amortised=False"):
        load(tmp_path / "w.npz", threshold=0.3, max_iter=5)
    code, _, err = _cli("train", "--model", "multipred", "--data", data, "--out",
                        tmp_path / "m2", "--amortise-samples", "1")
    assert code == 2 and "--amortise-samples must be >= 2" in err
