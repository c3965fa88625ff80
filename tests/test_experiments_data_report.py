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
