import subprocess
import sys

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")
import matplotlib.pyplot as plt
from matplotlib.figure import Figure

import multipred.plots as mp
from multipred.analysis import (
    ViewCellMemory,
    cross_distances,
    place_recognition_roc,
    pose_rdm,
    random_control,
    representation_rdm,
    rsa,
)
from multipred.data.synthetic import make_synthetic


def test_import_does_not_load_matplotlib():
    code = "import sys, multipred.plots; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


@pytest.fixture(scope="module")
def analysed():
    data, poses = make_synthetic(90, seed=0)
    Z = data["visual"]
    P = pose_rdm(poses)
    res = {"model": rsa(representation_rdm(Z), P, n_boot=50),
           "random": rsa(representation_rdm(random_control(90)), P, n_boot=50)}
    vc = ViewCellMemory(0.1).run(Z, poses)
    roc = place_recognition_roc(Z[:45], poses[:45], Z[45:], poses[45:], pose_threshold=0.5)
    D, PD = cross_distances(Z[:45], poses[:45], Z[45:], poses[45:])
    return {"Z": Z, "poses": poses, "P": P, "res": res, "vc": vc, "roc": roc, "D": D, "PD": PD}


def _figures(analysed):
    Z, poses, P, res, vc, roc, D, PD = (analysed[k] for k in
                                        ("Z", "poses", "P", "res", "vc", "roc", "D", "PD"))
    rng = np.random.default_rng(0)
    imgs = rng.integers(0, 256, (2, 45, 80, 3), dtype=np.uint8)
    mse = {"A": {"both": rng.random(20), "visual": rng.random(20)}, "B": {"both": rng.random(20)}}
    return {
        "rdm": mp.plot_rdm(P, title="pose"),
        "rdms": mp.plot_rdms({"pose": P, "rep": representation_rdm(Z)}, max_samples=50),
        "boxes": mp.plot_rho_boxplots(res, rho_critical=res["model"].rho_critical),
        "traces": mp.plot_rho_traces({k: r.rho for k, r in res.items()}, rho_critical=0.3),
        "cumulative": mp.plot_cumulative_significant(res),
        "summary": mp.plot_rsa_summary(res, title="both"),
        "index": mp.plot_viewcell_index(vc, set_starts=[0, 30, 60]),
        "quiver": mp.plot_relocalisation_quiver(poses, vc, set_starts=[0, 30, 60]),
        "heatmaps": mp.plot_match_heatmaps(PD, D, roc.candidate),
        "roc": mp.plot_roc_curve(roc),
        "gmean": mp.plot_gmean(roc),
        "confusion": mp.plot_confusion(roc),
        "pr": mp.plot_pr_curve(roc),
        "fig13": mp.plot_roc_summary(roc, PD, D),
        "fig13_small": mp.plot_roc_summary(roc),
        "mse_boxes": mp.plot_mse_boxplots(mse, title="tactile"),
        "mse_traces": mp.plot_mse_traces({"A": rng.random(20)}),
        "images": mp.plot_image_reconstructions(imgs, {"m": imgs.reshape(2, -1) / 255.0},
                                                sample_ids=[3, 7]),
        "tactile": mp.plot_tactile_reconstructions(rng.random((2, 72)),
                                                   {"m": rng.random((2, 72))}),
    }


def test_every_plot_returns_a_figure_and_renders(analysed, tmp_path):
    before = plt.get_fignums()
    figs = _figures(analysed)
    for name, fig in figs.items():
        assert isinstance(fig, Figure), name
        fig.savefig(tmp_path / f"{name}.png", dpi=30)
        assert (tmp_path / f"{name}.png").stat().st_size > 1000
    assert plt.get_fignums() == before  # nothing registered with pyplot, nothing to show


def test_plot_contents(analysed):
    res, roc = analysed["res"], analysed["roc"]
    fig = mp.plot_rho_boxplots(res, rho_critical=0.25)
    ax = fig.axes[0]
    assert any(np.allclose(line.get_ydata(), 0.25) for line in ax.get_lines())
    fig = mp.plot_cumulative_significant(res)
    y = fig.axes[0].get_lines()[0].get_ydata()
    assert y[-1] == res["model"].significant.sum()
    poses, vc = analysed["poses"], analysed["vc"]
    fig = mp.plot_relocalisation_quiver(poses, vc, set_starts=[0, 30, 60],
                                        labels=["train", "a", "b"])
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert legend == ["train", "a", "b", "re-localisation"]
    with pytest.raises(ValueError, match="labels names 2 sets"):
        mp.plot_relocalisation_quiver(poses, vc, set_starts=[0, 30, 60], labels=["a", "b"])
    fig, ax = plt.subplots()
    try:
        assert mp.plot_gmean(roc, ax=ax) is fig  # drawing into given axes
    finally:
        plt.close(fig)


def test_bad_input_refused(analysed):
    res, vc, D, PD = analysed["res"], analysed["vc"], analysed["D"], analysed["PD"]
    with pytest.raises(ValueError, match="2-D"):
        mp.plot_rdm(np.zeros(5))
    with pytest.raises(ValueError, match="set_starts"):
        mp.plot_viewcell_index(vc, set_starts=[5, 10])
    with pytest.raises(ValueError, match="ViewCellResult"):
        mp.plot_viewcell_index(object())
    with pytest.raises(ValueError, match="ROCResult"):
        mp.plot_roc_curve(res["model"])
    with pytest.raises(ValueError, match="same shape"):
        mp.plot_match_heatmaps(PD, D[:3])
    with pytest.raises(ValueError, match="non-empty dict"):
        mp.plot_rho_boxplots({})
    with pytest.raises(ValueError, match="has shape"):
        mp.plot_tactile_reconstructions(np.zeros((2, 72)), {"m": np.zeros((3, 72))})
