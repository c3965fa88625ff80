"""``evaluate_model``'s numbers against direct calls of the analysis functions.

A tiny stand-in model whose representation and reconstruction depend on which modalities are
present (so drop-out visibly changes every number), three short simulated-suite sets whose paths
retrace each other (so the ROC between sets 2 and 3 exists), and every reported number recomputed
here from ``rsa``, ``rsa_readings``, ``per_sample_mse``, ``place_recognition_roc`` and
``ViewCellMemory``.
"""

import json

import numpy as np
import pytest

from multipred.analysis import (
    ViewCellMemory,
    per_sample_mse,
    place_recognition_roc,
    pose_distance,
    pose_rdm,
    representation_rdm,
    rsa,
)
from multipred.analysis.rsa_readings import rsa_readings
from multipred.experiments.evaluate import (
    ROC_FIELDS,
    VIEWCELL_FIELDS,
    condition_inputs,
    evaluate_model,
)
from multipred.experiments.models import _Entry, correlation_distances
from multipred.experiments.profiles import CONDITIONS, Profile

DIMS = {"visual": 8, "tactile": 5}
ALPHA = 0.05
PROFILE = Profile(name="tiny", scale=0.01, modalities={"visual": [4], "tactile": [3]}, latent=6,
                  rsa_alpha=ALPHA, pose_threshold=0.25, n_thresholds=40)
RNG = np.random.default_rng(0)
A = {m: RNG.normal(size=(d, 6)) for m, d in DIMS.items()}
B = {m: RNG.normal(size=(6, d)) for m, d in DIMS.items()}


class Toy(_Entry):
    """Representation: tanh of the summed projections of the present modalities."""

    name = "toy"
    generative = True

    def __init__(self, *args):
        super().__init__(*args)
        self.tags = []  # the data-set tags every call was given (models cache by them)

    def represent(self, inputs, tag=""):
        self.tags.append(tag)
        return _toy_z(inputs)

    def reconstruct(self, inputs, z=None):
        z = _toy_z(inputs) if z is None else z
        return {m: 0.5 * z @ B[m] + 0.01 * len(inputs) for m in DIMS}


def _toy_z(inputs):
    h = sum(np.asarray(inputs[m], np.float64) @ A[m] for m in sorted(inputs))
    return np.tanh(h + 0.3 * len(inputs))


class ToyMany(Toy):
    """The same model inferring every set under every condition in one call."""

    def represent(self, inputs, tag=""):
        raise AssertionError("a model with represent_many is asked through it")

    def represent_many(self, batches):
        return {key: _toy_z(x) for key, x in batches.items()}


class DistancesOnly(Toy):
    """A model that gives distances and no representation (like the template matcher)."""

    generative = False

    def represent(self, inputs, tag=""):
        return None

    def distances(self, query, reference, tags=("", "")):
        self.tags.append(tags)
        return correlation_distances(_toy_z(query), _toy_z(reference))


def _sets():
    """Three sets along one closed path: set 3 retraces set 2 with small offsets."""
    rng = np.random.default_rng(1)
    n = 14
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    path = np.c_[np.cos(t), np.sin(t), np.arctan2(np.cos(t), -np.sin(t))]
    poses = {"test1": path + [2.0, 0, 0],
             "test2": path.copy(),
             "test3": path + np.c_[rng.normal(0, 0.03, (n, 2)), np.zeros(n)]}
    poses["test3"][::4, :2] += 0.6  # some far candidates: a ROC with True and False matches
    poses["test3"][1::4, 0] += 0.22  # true at the profile's pose threshold 0.25, not at 0.2
    maps = {m: rng.normal(size=(4, d)) for m, d in DIMS.items()}  # the world's look and feel
    tests = {}
    for s, p in poses.items():
        h = np.c_[p[:, :2], np.cos(p[:, 2]), np.sin(p[:, 2])]
        tests[s] = {m: (np.tanh(h @ maps[m]) + 0.05 * rng.normal(size=(n, d)))
                    .astype(np.float32 if m == "visual" else np.float64) for m, d in DIMS.items()}
    return tests, poses


@pytest.fixture  # per test: each test's calls are its own (mutation testing maps them)
def evaluated():
    tests, poses = _sets()
    entry = Toy(PROFILE, 0, (1, 1, 1))
    metrics, arrays = evaluate_model(entry, tests, poses, PROFILE, "sim")
    return entry, tests, poses, metrics, arrays


def test_rsa_per_set_and_pooled_are_the_analysis_functions(evaluated):
    entry, tests, poses, metrics, arrays = evaluated
    for cond in CONDITIONS:
        pairs, zs = [], []
        for s in tests:
            z = _toy_z(condition_inputs(tests[s], cond))
            np.testing.assert_allclose(arrays[f"z/{s}/{cond}"], z, rtol=1e-6, atol=1e-6)
            d, p = representation_rdm(z.astype(np.float32)), pose_rdm(poses[s])
            assert arrays[f"z/{s}/{cond}"].dtype == arrays[f"rdm/{s}/{cond}"].dtype == np.float32
            np.testing.assert_allclose(arrays[f"rdm/{s}/{cond}"], d, atol=1e-6)
            res = rsa(d, p, alpha=ALPHA, n_boot=0)
            np.testing.assert_allclose(arrays[f"p/{s}/{cond}"], res.p, rtol=1e-9)
            got = metrics["rsa"][cond]["sets"][s]
            assert got["mean_rho"] == pytest.approx(res.mean_rho, abs=1e-12)
            assert got["fraction_significant"] == pytest.approx(res.fraction_significant)
            assert got["n"] == len(tests[s]["visual"])
            np.testing.assert_allclose(arrays[f"rho/{s}/{cond}"], res.rho, atol=1e-12)
            pairs.append((d, p))
            zs.append(z.astype(np.float32))
        joint = (representation_rdm(np.concatenate(zs)),
                 pose_rdm(np.concatenate([poses[s] for s in tests])))
        want = rsa_readings(pairs, joint, alpha=ALPHA)
        for reading, numbers in want.items():
            for k, v in numbers.items():
                assert metrics["rsa"][cond][reading][k] == pytest.approx(v, abs=1e-12), \
                    (cond, reading, k)
    # drop-out changes the numbers (so a condition that ignored the drop-out would show)
    rho = {c: metrics["rsa"][c]["sets"]["test2"]["mean_rho"] for c in CONDITIONS}
    assert len({round(v, 6) for v in rho.values()}) == 3
    assert entry.tags == [s for _c in CONDITIONS for s in tests]  # each set named by its tag


def test_a_model_with_represent_many_is_asked_once(evaluated):
    _entry, tests, poses, metrics, _arrays = evaluated
    many, _ = evaluate_model(ToyMany(PROFILE, 0, (1, 1, 1)), tests, poses, PROFILE, "sim")
    assert json.dumps(many, sort_keys=True) == json.dumps(metrics, sort_keys=True)


def test_reconstruction_mse_is_per_sample_mse_of_the_condition(evaluated):
    entry, tests, _poses, metrics, arrays = evaluated
    for cond in CONDITIONS:
        for m in DIMS:
            errs = []
            for s in tests:
                rec = entry.reconstruct(condition_inputs(tests[s], cond))
                assert rec[m].shape == tests[s][m].shape
                e = per_sample_mse(tests[s][m], rec[m], name=m)
                np.testing.assert_allclose(arrays[f"mse/{s}/{cond}/{m}"], e, rtol=1e-5)
                errs.append(e)
                if s == "test1":  # examples for the figures: the first set's first 4 samples
                    np.testing.assert_allclose(arrays[f"recon/{s}/{cond}/{m}"], rec[m][:4],
                                               rtol=1e-6)
                    np.testing.assert_allclose(arrays[f"input/{s}/{m}"], tests[s][m][:4],
                                               rtol=1e-6)
                    assert arrays[f"recon/{s}/{cond}/{m}"].dtype == np.float32
                    assert arrays[f"input/{s}/{m}"].dtype == np.float32
                else:
                    assert f"recon/{s}/{cond}/{m}" not in arrays and f"input/{s}/{m}" not in arrays
            got = metrics["reconstruction"][cond][m]
            assert got["mean_mse"] == pytest.approx(np.concatenate(errs).mean(), rel=1e-5)
            assert got["median_mse"] == pytest.approx(np.median(np.concatenate(errs)), rel=1e-5)
    v = {c: metrics["reconstruction"][c]["visual"]["mean_mse"] for c in CONDITIONS}
    assert len({round(x, 6) for x in v.values()}) == 3


def test_roc_between_sets_2_and_3_is_computed_and_right(evaluated):
    entry, tests, poses, metrics, arrays = evaluated
    assert metrics["roc_2_3"] is not None and "roc_2_3_skipped" not in metrics
    d23 = correlation_distances(entry.represent(tests["test2"]), entry.represent(tests["test3"]))
    roc = place_recognition_roc(d23, poses["test2"], None, poses["test3"], metric="precomputed",
                                pose_threshold=0.25, thresholds=np.linspace(0.001, 1, 40))
    for k, v in roc.summary().items():
        got = metrics["roc_2_3"][k]
        assert (got is None and not np.isfinite(v)) or got == pytest.approx(v, abs=1e-5), k
    assert 0 < roc.summary()["tp"] < 14 and roc.summary()["fp"] + roc.summary()["tn"] > 0
    assert metrics["roc_2_3"]["confusion"] == np.asarray(roc.confusion).tolist()
    for f in ROC_FIELDS:
        np.testing.assert_allclose(arrays[f"roc/{f}"], getattr(roc, f), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(arrays["roc/distances"], d23, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(arrays["roc/pose_distances"],
                               pose_distance(poses["test2"], poses["test3"]), atol=1e-6)
    assert arrays["roc/distances"].dtype == arrays["roc/pose_distances"].dtype == np.float32


def test_viewcells_run_at_the_rocs_best_threshold(evaluated):
    _entry, tests, poses, metrics, arrays = evaluated
    best = metrics["roc_2_3"]["best_threshold"]
    vc = metrics["viewcells"]
    assert vc["threshold_source"] == "roc" and vc["threshold"] == pytest.approx(best)
    z = np.concatenate([arrays[f"z/{s}/both"] for s in tests])
    res = ViewCellMemory(threshold=best, metric="correlation", pose_threshold=0.25).run(
        z, np.concatenate([poses[s] for s in tests]))
    assert vc["n_cells"] == res.n_cells
    assert vc["n_relocalisations"] == int(np.count_nonzero(res.is_relocalisation))
    assert vc["loop_closure_quality"] == pytest.approx(res.loop_closure_quality())
    closures = res.cross_set_relocalisations([0, 14, 28])
    names = list(tests)
    assert vc["closures"] == {f"{names[a]}->{names[b]}": int(closures[a, b]) for a in range(3)
                              for b in range(3) if a != b and closures[a, b]}
    assert vc["within_set"] == {names[a]: int(closures[a, a]) for a in range(3)}
    for f in VIEWCELL_FIELDS:
        np.testing.assert_array_equal(arrays[f"viewcell/{f}"], getattr(res, f))
    np.testing.assert_array_equal(arrays["viewcell/set_starts"], [0, 14, 28])


def test_a_distances_only_model_gets_the_same_rsa_and_roc(evaluated):
    _entry, tests, poses, metrics, _arrays = evaluated
    model = DistancesOnly(PROFILE, 0, (1, 1, 1))
    other, arrays = evaluate_model(model, tests, poses, PROFILE, "sim")
    assert all(arrays[f"rdm/{s}/{c}"].dtype == np.float32 for s in tests for c in CONDITIONS)
    assert model.tags[:3] == [(s, s) for s in tests]  # each set's own distances, by its tag
    assert other["reconstruction"] == {}
    for cond in CONDITIONS:
        for s in tests:
            assert other["rsa"][cond]["sets"][s]["mean_rho"] == pytest.approx(
                metrics["rsa"][cond]["sets"][s]["mean_rho"], abs=1e-5)
        assert other["rsa"][cond]["all_sets"]["mean_rho"] == pytest.approx(
            metrics["rsa"][cond]["all_sets"]["mean_rho"], abs=1e-5)
    assert other["roc_2_3"]["auc"] == pytest.approx(metrics["roc_2_3"]["auc"], abs=1e-6)
    assert other["viewcells"]["n_cells"] == metrics["viewcells"]["n_cells"]
    assert ("test2", "test3") in model.tags and ("all", "all") in model.tags


@pytest.mark.parametrize("make", [Toy, DistancesOnly])
def test_without_a_roc_the_threshold_is_the_distance_quantile(make):
    tests, poses = _sets()
    never = Profile(**{**PROFILE.to_dict(), "models": ("toy",), "pose_threshold": 1e-9})
    m, arrays = evaluate_model(make(never, 0, (1, 1, 1)), tests, poses, never, "sim")
    assert m["roc_2_3"] is None and "pose_threshold=1e-09" in m["roc_2_3_skipped"]
    assert not any(k.startswith("roc/") for k in arrays)
    d = correlation_distances(*[np.concatenate([_toy_z(tests[s]) for s in tests])] * 2)
    q = float(np.quantile(d[~np.eye(len(d), dtype=bool)], 0.05))
    vc = m["viewcells"]
    assert vc["threshold_source"] == "quantile" and vc["threshold"] == pytest.approx(q, rel=1e-4)
    res = ViewCellMemory(threshold=q, metric="precomputed", pose_threshold=1e-9).run(
        d, np.concatenate([poses[s] for s in tests]))
    assert vc["n_cells"] == res.n_cells and vc["n_relocalisations"] == res.relocalisations.size


def test_physical_suite_has_no_place_recognition_and_a_fixed_threshold_is_used():
    tests, poses = _sets()
    m, _ = evaluate_model(Toy(PROFILE, 0, (1, 1, 1)), tests, poses, PROFILE, "physical")
    assert "roc_2_3" not in m and "viewcells" not in m
    fixed = Profile(**{**PROFILE.to_dict(), "models": ("toy",), "viewcell_threshold": 0.4})
    m, _ = evaluate_model(Toy(fixed, 0, (1, 1, 1)), tests, poses, fixed, "sim")
    assert m["viewcells"]["threshold"] == 0.4 and m["viewcells"]["threshold_source"] == "profile"


class OwnDistances(Toy):
    """Representations for the RSA, and distances of its own (Euclidean) for matching."""

    def distances(self, query, reference, tags=("", "")):
        a, b = _toy_z(query), _toy_z(reference)
        return np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)) / 4


def test_the_roc_uses_a_models_own_distances():
    tests, poses = _sets()
    m, arrays = evaluate_model(OwnDistances(PROFILE, 0, (1, 1, 1)), tests, poses, PROFILE, "sim")
    own = OwnDistances(PROFILE, 0, (1, 1, 1)).distances(tests["test2"], tests["test3"])
    np.testing.assert_allclose(arrays["roc/distances"], own, rtol=1e-5, atol=1e-7)
    roc = place_recognition_roc(own, poses["test2"], None, poses["test3"], metric="precomputed",
                                pose_threshold=0.25, thresholds=np.linspace(0.001, 1, 40))
    assert m["roc_2_3"]["auc"] == pytest.approx(roc.auc, abs=1e-9)


def test_a_sim_suite_without_set_3_has_no_roc():
    tests, poses = _sets()
    for gone in ("test3", "test2"):
        t = {k: v for k, v in tests.items() if k != gone}
        p = {k: v for k, v in poses.items() if k != gone}
        m, arrays = evaluate_model(Toy(PROFILE, 0, (1, 1, 1)), t, p, PROFILE, "sim")
        assert "roc_2_3" not in m and not any(k.startswith("roc/") for k in arrays)
        assert m["viewcells"]["threshold_source"] == "quantile"


class FarDistances(Toy):
    """Distances beyond every ROC threshold: no pair is ever a candidate, so the precision (and
    with it the precision-recall AUC) is undefined at every threshold."""

    def distances(self, query, reference, tags=("", "")):
        return correlation_distances(_toy_z(query), _toy_z(reference)) + 3.0


def test_a_non_finite_roc_summary_value_is_written_as_null():
    tests, poses = _sets()
    m, arrays = evaluate_model(FarDistances(PROFILE, 0, (1, 1, 1)), tests, poses, PROFILE, "sim")
    roc = place_recognition_roc(arrays["roc/distances"].astype(np.float64), poses["test2"], None,
                                poses["test3"], metric="precomputed", pose_threshold=0.25,
                                thresholds=np.linspace(0.001, 1, 40))
    summary = roc.summary()
    undefined = [k for k, v in summary.items() if not np.isfinite(v)]
    assert "precision" in undefined and "pr_auc" in undefined
    for k, v in summary.items():
        assert (m["roc_2_3"][k] is None) if k in undefined else m["roc_2_3"][k] == pytest.approx(v)
    json.dumps(m["roc_2_3"], allow_nan=False)  # strict JSON: no NaN literal


def test_only_the_modalities_asked_for_are_evaluated():
    tests, poses = _sets()
    m, arrays = evaluate_model(Toy(PROFILE, 0, (1, 1, 1)), tests, poses, PROFILE, "sim",
                               modalities=["tactile"])
    assert list(m["rsa"]) == ["tactile"] and list(m["reconstruction"]) == ["tactile"]
    assert list(m["reconstruction"]["tactile"]) == ["tactile"]
    assert not any("visual" in k or "both" in k for k in arrays)
    errs = []
    for s in tests:
        t = np.asarray(tests[s]["tactile"], np.float64)
        z = np.tanh(t @ A["tactile"] + 0.3)  # the toy's representation of touch alone
        np.testing.assert_allclose(arrays[f"z/{s}/tactile"], z, rtol=1e-6, atol=1e-6)
        res = rsa(representation_rdm(z.astype(np.float32)), pose_rdm(poses[s]), alpha=ALPHA,
                  n_boot=0)
        assert m["rsa"]["tactile"]["sets"][s]["mean_rho"] == pytest.approx(res.mean_rho,
                                                                            abs=1e-9)
        errs.append(np.mean((t - (0.5 * z @ B["tactile"] + 0.01)) ** 2, axis=1))
    assert m["reconstruction"]["tactile"]["tactile"]["mean_mse"] == pytest.approx(
        np.concatenate(errs).mean(), rel=1e-5)
    assert m["viewcells"]["n_cells"] == ViewCellMemory(
        threshold=m["viewcells"]["threshold"], metric="correlation", pose_threshold=0.25).run(
        np.concatenate([arrays[f"z/{s}/tactile"] for s in tests]),
        np.concatenate([poses[s] for s in tests])).n_cells


class Sampled(Toy):
    """A stochastic model: every inference draws a new representation (like a sampling VAE)."""

    def __init__(self, *args):
        super().__init__(*args)
        self.rng = np.random.default_rng(5)

    def represent(self, inputs, tag=""):
        z = _toy_z(inputs)
        return z + self.rng.normal(0, 0.2, z.shape)

    def reconstruct(self, inputs, z=None):
        return super().reconstruct(inputs, self.represent(inputs) if z is None else z)


def test_the_reconstruction_decodes_the_representation_that_was_scored():
    tests, poses = _sets()
    _m, arrays = evaluate_model(Sampled(PROFILE, 0, (1, 1, 1)), tests, poses, PROFILE, "sim")
    for cond in CONDITIONS:
        for s in tests:
            z = arrays[f"z/{s}/{cond}"].astype(np.float64)
            n_present = len(condition_inputs(tests[s], cond))
            for m in DIMS:
                rec = 0.5 * z @ B[m] + 0.01 * n_present
                want = np.mean((np.asarray(tests[s][m], np.float64) - rec) ** 2, axis=1)
                np.testing.assert_allclose(arrays[f"mse/{s}/{cond}/{m}"], want, rtol=1e-4)


class NarrowTouch(Toy):
    """A model whose reconstruction of touch lacks a column."""

    def reconstruct(self, inputs, z=None):
        rec = super().reconstruct(inputs, z)
        return {**rec, "tactile": rec["tactile"][:, :-1]}


def test_a_reconstruction_of_the_wrong_shape_is_refused_by_its_modality():
    tests, poses = _sets()
    with pytest.raises(ValueError, match=r"^tactile and its reconstruction must have the same"):
        evaluate_model(NarrowTouch(PROFILE, 0, (1, 1, 1)), tests, poses, PROFILE, "physical")


def test_roc_counts_are_written_as_integers(evaluated):
    _entry, _tests, _poses, metrics, _arrays = evaluated
    roc = metrics["roc_2_3"]
    counts = {k: roc[k] for k in ("tp", "fn", "fp", "tn", "n_queries")}
    assert all(type(v) is int for v in counts.values()), counts
    assert [[roc["tp"], roc["fn"]], [roc["fp"], roc["tn"]]] == roc["confusion"]
    assert roc["n_queries"] == 14
    assert f'"tp": {roc["tp"]},' in json.dumps(roc)  # "3", not "3.0"
