"""The data section of reports: Datasets in, JSON-able diagnostics and Markdown out."""

import json

import numpy as np

from multipred.data import Dataset, Preprocessor
from multipred.experiments.data_report import diagnostics_markdown, suite_diagnostics


def _dataset(n, seed, contacts=True):
    rng = np.random.default_rng(seed)
    c = rng.random((n, 24)) < 0.4 if contacts else None
    if contacts:
        c[0] = False  # one sample without any contact
    return Dataset(rng.integers(0, 255, (n, 6, 8, 3), dtype=np.uint8),
                   rng.random((n, 72)).astype(np.float32),
                   np.column_stack([rng.random((n, 2)), rng.uniform(-3, 3, n)]), contacts=c)


def test_suite_diagnostics_are_json_and_render():
    sets = {"train": _dataset(10, 0), "test1": _dataset(6, 1), "test2": _dataset(5, 2, False),
            "test3": _dataset(2, 3)}
    diag = suite_diagnostics(sets)
    assert list(diag) == ["train", "test1", "test2"]  # test3 is too small for an RSA
    d = diag["test1"]
    c = sets["test1"].contacts
    assert d["contact_share"] == c.any(1).mean()
    assert d["whiskers_per_contact"] == c.sum(1)[c.any(1)].mean()
    assert set(d["rsa"]) == {"tactile", "visual", "random"} and set(d["above_random"]) == {
        "tactile", "visual"}
    assert "contact_share" not in diag["test2"]
    json.dumps(diag, allow_nan=False)
    # the scaler comes from the training set unless one is given
    again = suite_diagnostics(sets, Preprocessor().fit(sets["train"]))
    assert again == diag
    md = diagnostics_markdown(diag)
    assert md[2].startswith("| set | samples | contact | whiskers per contact | touch alone")
    assert any(line.startswith("| test1 | 6 | ") for line in md)
    assert any(line.startswith("| test2 | 5 | n/a | n/a |") for line in md)
    assert diagnostics_markdown({}) == []


def test_range_is_reported_when_every_set_has_it():
    rng = np.random.default_rng(7)
    sets = {}
    for name, n, seed in (("train", 12, 0), ("test1", 10, 1)):
        ds = _dataset(n, seed)
        # ranges that code place: the distance to a wall at x = 1.25, on every sensor
        r = np.clip(0.04 + 0.25 * (1.0 - ds.poses[:, :1]) + 0.01 * rng.random((n, 9)), 0.04, 0.3)
        r[:3] = 0.3  # all-clear readings: constant rows, fine for the Euclidean RDM
        sets[name] = Dataset(ds.visual, ds.tactile, ds.poses, contacts=ds.contacts, range=r)
    diag = suite_diagnostics(sets)
    d = diag["test1"]
    assert set(d["rsa"]) == {"tactile", "visual", "range", "random"}
    assert "range" in d["above_random"] and d["n"] == 10  # no sample dropped for range
    # the range RSA is the Euclidean RDM of the raw metres against the pose RDM
    from multipred.analysis.rdm import pose_rdm, representation_rdm
    from multipred.analysis.rsa import rsa

    expect = rsa(representation_rdm(sets["test1"].range, metric="euclidean"),
                 pose_rdm(sets["test1"].poses), alpha=0.001, n_boot=0).mean_rho
    assert d["rsa"]["range"]["mean_rho"] == float(expect)
    md = diagnostics_markdown(diag)
    assert "range alone" in md[2] and md[2].endswith("range > random (p) |")
    assert md[3].count("---|") == len(md[2].split("|")) - 2
    # a set whose ranges never change (nothing in reach) has no range RSA: n/a in its row
    quiet = _dataset(6, 4)
    sets["test2"] = Dataset(quiet.visual, quiet.tactile, quiet.poses, range=np.full((6, 9), 0.3))
    diag = suite_diagnostics(sets)
    assert "range" not in diag["test2"]["rsa"] and "range" in diag["test1"]["rsa"]
    row = next(line for line in diagnostics_markdown(diag) if line.startswith("| test2 |"))
    assert row.count("n/a") == 3 and row.endswith("| - |")  # contact, whiskers, range
    # one set without range: range is left out everywhere (no mixed tables)
    sets["test2"] = _dataset(6, 2)
    assert "range" not in suite_diagnostics(sets)["test1"]["rsa"]
