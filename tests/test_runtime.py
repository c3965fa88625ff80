"""The NumPy-only runtime: its steps against a float64 oracle, its file checks, its imports.

Everything here needs NumPy and pytest alone (``tox -e runtime``): the files are written by
hand in the export layout, not by the package's exporter.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from multipred._io import FileFormatError, save_npz
from multipred.runtime import FORMAT, FORMAT_VERSION, load, read_spec

ROOT = Path(__file__).resolve().parents[1]
SIZES = {"visual": [7, 4], "tactile": [5, 3]}
DIMS = {"visual": 12, "tactile": 72}
K = 3
LR = {"visual": 4e-3, "tactile": 4e-3, "latent": 4e-3}


def _write(path, dtype="float32", pre=True, edit=None):
    rng = np.random.default_rng(0)
    arrays = {}
    for i, m in enumerate(SIZES):
        below = [DIMS[m]] + SIZES[m][:-1]
        for l, (n, nb) in enumerate(zip(SIZES[m], below)):
            arrays[f"W_{i}_{l}"] = rng.uniform(-0.5, 0.5, (n, nb)).astype(dtype)
        arrays[f"Wz_{i}"] = rng.uniform(-0.5, 0.5, (K, SIZES[m][-1])).astype(dtype)
    header = {"format": FORMAT, "format_version": FORMAT_VERSION, "dtype": dtype,
              "modality_order": list(SIZES), "modalities": SIZES, "latent": K,
              "input_dims": DIMS, "cause_lr": LR, "cause_init": 0.1, "slope": 0.2,
              "criteria": {"visual": [1e-3] * 3, "tactile": [1e-4, 2e-3, 3e-3]},
              "preprocessing": None, "amortiser": None}
    if pre:
        header["preprocessing"] = {"tactile_min": [-1.0] * 72, "tactile_max": [3.0] * 71 + [-1.0],
                                   "image_shape": [2, 2, 3]}
    if edit is not None:
        edit(header, arrays)
    return save_npz(path, arrays, header)


@pytest.fixture
def model_file(tmp_path):
    return _write(tmp_path / "m.npz")


def _sample(seed=1):
    rng = np.random.default_rng(seed)
    return {"visual": rng.random(12).astype(np.float32),
            "tactile": rng.random(72).astype(np.float32)}


def _oracle(spec, x, present, steps, start=None):
    """The equations of docs/pcn.md in float64, one sample, ``steps`` synchronous updates."""
    W = {m: [w.astype(np.float64) for w in ws] for m, ws in spec["weights"].items()}
    Wz = {m: w.astype(np.float64) for m, w in spec["latent_weights"].items()}

    def f(a):
        return np.where(a > 0, a, 0.2 * a)

    def df(a):
        return np.where(a > 0, 1.0, 0.2)

    if start is None:
        c = {m: [np.full(s, 0.1) for s in sizes] for m, sizes in SIZES.items()}
        z = np.full(K, 0.1)
    else:
        c = {m: [np.asarray(a, np.float64)[0] for a in start["causes"][m]] for m in SIZES}
        z = np.asarray(start["latent"], np.float64)[0]
    for _ in range(steps):
        gc = {m: [] for m in SIZES}
        gz = np.zeros(K)
        for m, sizes in SIZES.items():
            xm = x[m] if m in present else np.zeros(DIMS[m])
            for i in range(len(sizes)):
                t = xm if i == 0 else c[m][i - 1]
                a = c[m][i] @ W[m][i]
                bottom = -2 * ((t - f(a)) * df(a)) @ W[m][i].T
                p_above = f(c[m][i + 1] @ W[m][i + 1]) if i + 1 < len(sizes) else f(z @ Wz[m])
                gc[m].append(bottom + 2 * (c[m][i] - p_above))
            if m in present:
                a = z @ Wz[m]
                gz += -2 * ((c[m][-1] - f(a)) * df(a)) @ Wz[m].T
        c = {m: [c[m][i] - LR[m] * gc[m][i] for i in range(len(SIZES[m]))] for m in SIZES}
        z = z - LR["latent"] * gz
    return z


@pytest.mark.parametrize("present", [("visual", "tactile"), ("visual",), ("tactile",)])
def test_steps_match_a_float64_oracle(model_file, present):
    loc = load(model_file, warm_start=False, amortised=False, max_iter=25, tol=0)
    x = _sample()
    r = loc.step({m: x[m] for m in present})
    assert r.n_iter == 25 and r.start == "cause_init" and not r.converged
    np.testing.assert_allclose(r.z, _oracle(loc._spec, x, present, 25), rtol=1e-5, atol=1e-6)


def test_warm_start_continues_from_the_previous_causes(model_file):
    loc = load(model_file, warm_start=True, amortised=False, max_iter=10, tol=0)
    x1, x2 = _sample(1), _sample(2)
    loc.step(x1)
    prev = {"latent": loc._prev["latent"].copy(),
            "causes": {m: [a.copy() for a in cs] for m, cs in loc._prev["causes"].items()}}
    r = loc.step(x2)
    assert r.start == "warm"
    np.testing.assert_allclose(r.z, _oracle(loc._spec, x2, SIZES, 10, prev), rtol=1e-5,
                               atol=1e-6)
    loc.reset()
    assert loc.step(x2).start == "cause_init"


def test_stopping_rule_and_view_cells(model_file):
    loc = load(model_file, warm_start=False, amortised=False, max_iter=40, tol=1e9,
               threshold=0.05)
    r0 = loc.step(_sample(1), pose=[1.0, 2.0, 0.5])
    assert r0.n_iter == 1 and r0.converged  # every error below 1e9: stops after one update
    assert r0.cell == 0 and not r0.is_relocalisation and r0.distance == np.inf
    r1 = loc.step(_sample(1))
    assert r1.is_relocalisation and r1.cell == 0 and r1.distance < 1e-9
    res = loc.result()
    assert res.n_cells == 1 and res.relocalisations.tolist() == [1]
    np.testing.assert_array_equal(res.cell_poses[0], [1.0, 2.0, 0.5])
    loc.reset()
    assert loc.memory.n_cells == 0


def test_raw_input_is_preprocessed_like_the_training_data(model_file):
    loc = load(model_file, amortised=False)
    img = np.arange(12, dtype=np.uint8).reshape(2, 2, 3) * 20
    tac = np.linspace(-1, 3, 72)
    out = loc.preprocess({"visual": img, "tactile": tac})
    np.testing.assert_allclose(out["visual"], img.reshape(-1) / 255.0, rtol=1e-6)
    expect = (tac + 1) / 4.0
    expect[-1] = tac[-1] + 1  # a constant training feature: span 0, divided by 1
    np.testing.assert_allclose(out["tactile"], expect, rtol=1e-6)
    assert out["visual"].dtype == np.float32 and out["tactile"].dtype == np.float32


def test_float16_files_are_computed_in_float32(tmp_path):
    path = _write(tmp_path / "h.npz", dtype="float16")
    spec = read_spec(path)
    assert spec["weights"]["visual"][0].dtype == np.float32
    with np.load(path) as z:
        np.testing.assert_array_equal(spec["weights"]["visual"][0], z["W_0_0"].astype(np.float32))
    r = load(path, warm_start=False, amortised=False, max_iter=5).step(_sample())
    assert r.z.dtype == np.float32 and np.all(np.isfinite(r.z))


@pytest.mark.parametrize("kwargs, match", [
    ({"amortised": True}, "fit_amortiser"),
    ({"amortised": False, "max_iter": -1}, "max_iter"),
    ({"amortised": False, "warm_start": False, "max_iter": 0}, "max_iter=0"),
    ({"amortised": False, "tol": "loose"}, "tol"),
    ({"amortised": False, "tol": {"visual": [1, 2, 3]}}, "missing"),
    ({"amortised": False, "threshold": -1.0}, "threshold"),
])
def test_bad_settings_refused(model_file, kwargs, match):
    with pytest.raises(ValueError, match=match):
        load(model_file, **kwargs)


@pytest.mark.parametrize("sample, match", [
    ({}, "non-empty"),
    ({"smell": np.zeros(3)}, "unknown modality"),
    ({"visual": np.zeros(11)}, "ONE sample of 12"),
    ({"visual": np.zeros((2, 12))}, "ONE sample"),
    ({"visual": np.full(12, np.nan)}, "NaN"),
    ({"visual": np.array(["a"] * 12)}, "numbers"),
])
def test_bad_samples_refused(model_file, sample, match):
    loc = load(model_file, amortised=False)
    with pytest.raises(ValueError, match=match):
        loc.step(sample)


def test_raw_without_preprocessing_refused(tmp_path):
    loc = load(_write(tmp_path / "np.npz", pre=False), amortised=False)
    with pytest.raises(ValueError, match="preprocessing"):
        loc.step(_sample(), raw=True)


@pytest.mark.parametrize("edit, match", [
    (lambda h, a: h.update(format_version=99), "format_version"),
    (lambda h, a: h.update(format="multipred.MultiPredNet"), "expected 'multipred.Runtime'"),
    (lambda h, a: h.update(dtype="int8"), "storage dtype"),
    (lambda h, a: h.pop("criteria"), "header"),
    (lambda h, a: h["criteria"].update(visual=[1e-3]), r"criteria\['visual'\]"),
    (lambda h, a: a.pop("W_1_0"), "'W_1_0' is missing"),
    (lambda h, a: a.update(W_0_1=a["W_0_1"][:, :-1]), "shape"),
    (lambda h, a: a.update(Wz_0=a["Wz_0"].astype(np.float64)), "dtype"),
    (lambda h, a: a.update(Wz_1=np.full_like(a["Wz_1"], np.inf)), "NaN or infinite"),
    (lambda h, a: h["preprocessing"].update(tactile_min=[5.0] * 72), "max >= min"),
    (lambda h, a: h.update(amortiser={"subsets": ["visual"]}), "'A_mu_0' is missing"),
])
def test_damaged_files_refused(tmp_path, edit, match):
    path = _write(tmp_path / "bad.npz", edit=edit)
    with pytest.raises(FileFormatError, match=match):
        load(path, amortised=False)


def test_truncated_missing_and_foreign_files(tmp_path, model_file):
    cut = tmp_path / "cut.npz"
    cut.write_bytes(model_file.read_bytes()[:200])
    with pytest.raises(FileFormatError, match="truncated or corrupt"):
        load(cut)
    with pytest.raises(FileNotFoundError):
        load(tmp_path / "none.npz")
    plain = tmp_path / "plain.npz"
    np.savez(plain, a=np.zeros(2))
    with pytest.raises(FileFormatError, match="not a multipred file"):
        load(plain)


BLOCKER = """
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('numba', 'scipy', 'tqdm', 'torch'):
            raise ImportError('blocked: ' + name)
sys.meta_path.insert(0, Block())
import numpy as np
from multipred.runtime import load
loc = load(sys.argv[1], threshold=0.3, amortised=False, max_iter=5)
r = loc.step({'visual': np.full(12, 0.5, np.float32)})
from multipred.slam import RatSLAM
slam = RatSLAM(view_threshold=0.1, shape=(9, 9, 36))
s = load(sys.argv[1], amortised=False, max_iter=5, slam=slam).step(
    {'visual': np.full(12, 0.5, np.float32)}, odometry=(0.0, 0.0, 0.0))
assert slam.backend == 'numpy' and s.map_pose.shape == (3,)
heavy = sorted(m for m in sys.modules if m.split('.')[0] in ('numba', 'scipy', 'tqdm', 'torch'))
print(r.n_iter, heavy)
"""


def test_runtime_imports_numpy_alone(model_file):
    p = subprocess.run([sys.executable, "-c", BLOCKER, str(model_file)], check=False,
                       capture_output=True,
                       text=True, timeout=120, cwd=ROOT,
                       env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert p.returncode == 0, p.stderr
    assert p.stdout.split()[0] == "5" and p.stdout.strip().endswith("[]")


def test_slam_in_the_runtime_agrees_with_the_package_and_needs_odometry(model_file):
    from multipred.slam import RatSLAM

    # the 4 places' representations lie >= 1e-4 apart (random weights, 3 latents)
    kw = {"view_threshold": 4e-5, "view_metric": "euclidean", "shape": (11, 11, 36),
          "cell_size": 0.1, "inject_skip_newest": 1}
    loc = load(model_file, amortised=False, warm_start=False, max_iter=20,
               slam=RatSLAM(**kw))
    assert loc.slam.backend == "numpy"
    with pytest.raises(ValueError, match="odometry is required"):
        loc.step(_sample(0))
    with pytest.raises(ValueError, match="odometry must be 3 finite"):
        loc.step(_sample(0), odometry=(0.0, np.nan, 0.0))
    rng = np.random.default_rng(7)
    odo = np.cumsum(np.column_stack([np.full(30, 0.005), np.zeros(30), np.full(30, 0.02)]), 0)
    samples = [_sample(int(rng.integers(0, 4))) for _ in range(30)]  # 4 places, revisited
    res = [loc.step(x, odometry=o) for x, o in zip(samples, odo)]
    ref = RatSLAM(**kw)                   # the package's own (Numba where usable)
    steps = [ref.step(r.z.astype(np.float64), o) for r, o in zip(res, odo)]
    np.testing.assert_allclose(loc.slam.trajectory(), ref.trajectory(), atol=1e-9)
    assert [r.is_loop_closure for r in res] == [s.is_loop_closure for s in steps]
    assert any(r.is_loop_closure for r in res)
    np.testing.assert_allclose(res[-1].map_pose, steps[-1].pose, atol=1e-9)
    loc.reset()
    assert loc.slam.n_steps == 0


def test_header_is_plain_json(model_file):
    with np.load(model_file, allow_pickle=False) as z:
        header = json.loads(str(z["__header__"][()]))
    assert header["format"] == FORMAT and header["dtype"] == "float32"


# ---------------------------------------------------------------------- every kind, every layer
# A model of three senses, one of each preprocessing kind, with layers of distinct widths, one
# cause rate per modality, a non-default leak and cause_init.
KSIZES = {"visual": [6, 4, 2], "tactile": [3], "range": [5, 2]}
KDIMS = {"visual": 12, "tactile": 6, "range": 4}
KLR = {"visual": 3e-3, "tactile": 7e-3, "range": 2e-3, "latent": 5e-3}
TAC_LO, TAC_HI = [-1, 0, 0, 2, 0, 1], [3, 2, 4, 2, 5, 3]  # JSON integers; feature 3 constant
PRE2 = {"modalities": {"visual": {"kind": "image", "shape": [2, 2, 3]},
                       "tactile": {"kind": "bounded", "min": TAC_LO, "max": TAC_HI},
                       "range": {"kind": "range", "min": 0.05, "max": 2.0}}}


def _write_kinds(path, pre=PRE2, slope=0.35, cause_init=0.23, weights=None, edit=None):
    rng = np.random.default_rng(5)
    arrays = {}
    for i, m in enumerate(KSIZES):
        below = [KDIMS[m]] + KSIZES[m][:-1]
        for l, (n, nb) in enumerate(zip(KSIZES[m], below)):
            arrays[f"W_{i}_{l}"] = rng.uniform(-0.6, 0.6, (n, nb)).astype(np.float32)
        arrays[f"Wz_{i}"] = rng.uniform(-0.6, 0.6, (K, KSIZES[m][-1])).astype(np.float32)
    if weights is not None:
        arrays = {k: weights(a.shape).astype(np.float32) for k, a in arrays.items()}
    header = {"format": FORMAT, "format_version": FORMAT_VERSION, "dtype": "float32",
              "modality_order": list(KSIZES), "modalities": KSIZES, "latent": K,
              "input_dims": KDIMS, "cause_lr": KLR, "cause_init": cause_init, "slope": slope,
              "criteria": {m: [1e-3] * (len(s) + 1) for m, s in KSIZES.items()},
              "preprocessing": json.loads(json.dumps(pre)), "amortiser": None}
    if edit is not None:
        edit(header["preprocessing"]["modalities"])
    return save_npz(path, arrays, header)


def test_stored_preprocessing_of_every_kind_is_read_back_as_written(tmp_path):
    pre = read_spec(_write_kinds(tmp_path / "k.npz"))["preprocessing"]
    states = pre["modalities"]
    assert states["visual"] == {"kind": "image", "shape": (2, 2, 3)}
    assert pre["image_shape"] == (2, 2, 3)
    for got in (states["tactile"]["min"], pre["tactile_min"]):
        assert got.dtype == np.float64
        np.testing.assert_array_equal(got, TAC_LO)
    for got in (states["tactile"]["max"], pre["tactile_max"]):
        assert got.dtype == np.float64
        np.testing.assert_array_equal(got, TAC_HI)
    assert states["tactile"]["kind"] == "bounded"
    assert states["range"] == {"kind": "range", "min": 0.05, "max": 2.0}
    assert type(states["range"]["min"]) is float and type(states["range"]["max"]) is float
    assert set(states) == set(KSIZES)


def test_raw_input_of_every_kind_against_hand_scaled_values(tmp_path):
    loc = load(_write_kinds(tmp_path / "k.npz"), amortised=False, warm_start=False,
               max_iter=7, tol=0)
    img = (np.arange(12, dtype=np.uint8) * 21).reshape(2, 2, 3)
    tac = np.array([[0.0, 3.0, -2.0, 7.0, 2.5, 1.0]])           # one row, shape (1, 6)
    rng = np.array([0.0, 0.5, 1.0, 3.0])                         # below, inside, beyond the range
    want = {"visual": img.reshape(-1) / 255.0,
            "tactile": np.array([1 / 4, 3 / 2, -1 / 2, 5.0, 1 / 2, 0.0]),  # (x - lo) / span
            "range": (np.clip(rng, 0.05, 2.0) - 0.05) / 1.95}
    for frame in (img, img[None], img.reshape(-1)):              # (H, W, C), (1, H, W, C), flat
        out = loc.preprocess({"visual": frame, "tactile": tac, "range": rng})
        for m, v in want.items():
            assert out[m].shape == (KDIMS[m],) and out[m].dtype == np.float32, m
            np.testing.assert_allclose(out[m], v, rtol=1e-6, atol=1e-7, err_msg=m)
    r = loc.step({"visual": img, "tactile": tac, "range": rng}, raw=True)
    loc.reset()
    ref = loc.step({m: v.astype(np.float32) for m, v in want.items()})
    np.testing.assert_array_equal(r.z, ref.z)


def test_a_modality_without_stored_preprocessing_passes_unchanged(tmp_path):
    pre = {"modalities": {m: s for m, s in PRE2["modalities"].items() if m != "range"}}
    loc = load(_write_kinds(tmp_path / "k.npz", pre=pre), amortised=False)
    d = np.array([0.3, 4.0, -1.0, 2.5])
    out = loc.preprocess({"range": d, "tactile": np.zeros(6)})
    np.testing.assert_array_equal(out["range"], d)
    np.testing.assert_allclose(out["tactile"], [0.25, 0, 0, -2, 0, -0.5])


@pytest.mark.parametrize("sample, match", [
    ({"visual": np.zeros((2, 2, 2, 3), np.uint8)}, "one raw image of shape"),   # two frames
    ({"visual": np.zeros((2, 12), np.uint8)}, "one raw image of shape"),
    ({"visual": np.zeros((2, 3, 2), np.uint8)},
     r"sample\['visual'\]: image shape \(2, 3, 2\)"),
    ({"tactile": np.zeros(5)}, r"sample\['tactile'\] must hold 6 raw values"),
    ({"range": np.zeros(3)}, r"sample\['range'\] must hold 4 raw values"),
    ({"range": np.zeros(5)}, r"sample\['range'\] must hold 4 raw values"),
    ({"smell": np.zeros(3)}, "unknown modality"),
    ([np.zeros(12)], "non-empty dict"),
])
def test_bad_raw_samples_refused_by_name(tmp_path, sample, match):
    loc = load(_write_kinds(tmp_path / "k.npz"), amortised=False)
    with pytest.raises(ValueError, match=match):
        loc.step(sample, raw=True)


def test_a_stored_bound_of_another_width_is_refused(tmp_path):
    from multipred.runtime import Localiser

    spec = read_spec(_write_kinds(tmp_path / "k.npz"))
    spec["preprocessing"]["modalities"]["tactile"].update(min=np.zeros(5), max=np.ones(5))
    loc = Localiser(spec, amortised=False)
    with pytest.raises(ValueError, match="preprocessing of 'tactile' holds 5 values"):
        loc.preprocess({"tactile": np.zeros(6)})


def _set(m, **kw):
    return lambda states: states[m].update(kw)


@pytest.mark.parametrize("edit, match", [
    (_set("visual", shape=[2, 2, 2]), r"'visual' \(image\)"),        # 8 values, the model 12
    (_set("visual", shape=[2, 6]), r"'visual' \(image\)"),
    (_set("range", min=[0.05], max=[2.0]), r"'range' \(range\)"),     # a range is two numbers
    (_set("range", min=1.0, max=1.0), r"'range' \(range\)"),
    (_set("range", min=1.0, max=0.5), r"'range' \(range\)"),
    (_set("range", max=float("inf")), r"'range' \(range\)"),
    (_set("range", kind="sonar"), r"'range' \(sonar\)"),
    (_set("tactile", min=[0] * 5, max=[1] * 5), r"'tactile' \(bounded\)"),  # model: 6 inputs
    (_set("tactile", max=[3, 2, 4, 1, 5, 3]), r"'tactile' \(bounded\)"),    # max < min
    (_set("tactile", min=0.0, max=1.0), r"'tactile' \(bounded\)"),
    (_set("tactile", max=[3, 2, 4, 2, 5, float("nan")]), r"'tactile' \(bounded\)"),
])
def test_damaged_stored_preprocessing_refused_by_modality(tmp_path, edit, match):
    path = _write_kinds(tmp_path / "bad.npz", edit=edit)
    with pytest.raises(FileFormatError, match=match) as info:
        read_spec(path)
    assert str(info.value).startswith(f"{path}: the preprocessing of")  # one message, not two


def _start_mse(spec, x, v, slope):
    """Per-layer mean squared errors of the constant start ``v``, float64 (module layers, then
    latent -> top), as the stopping rule reads them before the first update."""
    out = {}
    for m, sizes in KSIZES.items():
        W = [w.astype(np.float64) for w in spec["weights"][m]]
        Wz = spec["latent_weights"][m].astype(np.float64)
        mse = []
        for i, n in enumerate(sizes):
            target = x[m].astype(np.float64) if i == 0 else np.full(sizes[i - 1], v)
            a = np.full(n, v) @ W[i]
            e = target - np.where(a > 0, a, slope * a)
            mse.append(e @ e / e.size)
        a = np.full(K, v) @ Wz
        e = v - np.where(a > 0, a, slope * a)
        out[m] = mse + [e @ e / sizes[-1]]
    return out


@pytest.mark.parametrize("side", ["above", "below"])
def test_each_layers_criterion_is_its_own_mean_squared_error(tmp_path, side):
    path = _write_kinds(tmp_path / "k.npz")
    spec = read_spec(path)
    rng = np.random.default_rng(4)
    x = {m: rng.random(d).astype(np.float32) for m, d in KDIMS.items()}
    mse = _start_mse(spec, x, 0.23, 0.35)
    for m, sizes in KSIZES.items():
        for j in range(len(sizes) + 1):
            tol = {k: [1e9] * (len(s) + 1) for k, s in KSIZES.items()}
            tol[m][j] = mse[m][j] * (1.3 if side == "above" else 0.7)
            loc = load(path, amortised=False, warm_start=False, max_iter=1, tol=tol)
            r = loc.step(x)
            assert r.n_iter == 1 and r.converged == (side == "above"), (m, j)


def test_a_missing_modalitys_own_layers_are_exempt_but_its_latent_error_counts(tmp_path):
    path = _write_kinds(tmp_path / "k.npz")
    rng = np.random.default_rng(4)
    x = {m: rng.random(d).astype(np.float32) for m, d in KDIMS.items()}
    sub = {"visual": x["visual"], "range": x["range"]}
    mse = _start_mse(read_spec(path), dict(x, tactile=np.zeros(6)), 0.23, 0.35)
    tol = {k: [1e9] * (len(s) + 1) for k, s in KSIZES.items()}
    tol["tactile"][0] = mse["tactile"][0] * 0.7  # the dropped sense's layer: not counted
    assert load(path, amortised=False, max_iter=1, tol=tol).step(sub).converged
    tol["tactile"][1] = mse["tactile"][1] * 0.7  # its latent -> top error: counted
    assert not load(path, amortised=False, max_iter=1, tol=tol).step(sub).converged


@pytest.mark.parametrize("j", [0, 1, 2, 3])
def test_a_criterion_is_strict_even_for_an_exact_zero_error(tmp_path, j):
    # cause_init 0 and zero inputs: every error is exactly 0 and stays 0; a criterion of 0 is
    # never met (mse < tol, as the package), so the run goes to max_iter
    path = _write_kinds(tmp_path / "z.npz", cause_init=0.0)
    tol = {k: [1e9] * (len(s) + 1) for k, s in KSIZES.items()}
    tol["visual"][j] = 0.0
    r = load(path, amortised=False, warm_start=False, max_iter=4, tol=tol).step(
        {m: np.zeros(d, np.float32) for m, d in KDIMS.items()})
    assert (r.n_iter, r.converged) == (4, False)
    np.testing.assert_array_equal(r.z, 0.0)
    tol["visual"][j] = 1e-30
    r = load(path, amortised=False, warm_start=False, max_iter=4, tol=tol).step(
        {m: np.zeros(d, np.float32) for m, d in KDIMS.items()})
    assert (r.n_iter, r.converged) == (1, True)


def test_load_runs_500_updates_by_default(model_file):
    assert load(model_file, amortised=False, tol=0).step(_sample()).n_iter == 500


def test_start_energies_are_exact_float64_sums(tmp_path):
    # weights, causes and inputs on coarse binary grids and a leak of 0.25: every error is
    # exact in float32 but its square is not, so only a float64 sum gives the exact energy
    grid = np.random.default_rng(8)
    path = _write_kinds(tmp_path / "e.npz", slope=0.25,
                        weights=lambda shape: grid.integers(-16, 17, shape) / 16)
    loc = load(path, amortised=False)
    W, Wz = loc._spec["weights"], loc._spec["latent_weights"]

    def cand():
        return {"causes": {m: [grid.integers(-32, 33, (1, n)).astype(np.float32) / 16
                               for n in s] for m, s in KSIZES.items()},
                "latent": grid.integers(-32, 33, (1, K)).astype(np.float32) / 16}

    cands = [cand(), cand(), cand()]
    x = {m: grid.integers(0, 65, (1, d)).astype(np.float32) / 64 for m, d in KDIMS.items()}
    present = ["visual", "range"]
    want = np.zeros(3)
    for k, c in enumerate(cands):
        for m in present:
            cs = [a.astype(np.float64)[0] for a in c["causes"][m]]
            for i, w in enumerate(W[m]):
                t = x[m].astype(np.float64)[0] if i == 0 else cs[i - 1]
                a = cs[i] @ w.astype(np.float64)
                e = t - np.where(a > 0, a, 0.25 * a)
                want[k] += e @ e
            a = c["latent"].astype(np.float64)[0] @ Wz[m].astype(np.float64)
            e = cs[-1] - np.where(a > 0, a, 0.25 * a)
            want[k] += e @ e
    got = loc.energies(x, present, cands)
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got, want)


def _kinds_oracle(spec, x, present, steps, v=0.23, slope=0.35):
    """The equations of docs/pcn.md in float64 for the three-sense model: one rate per
    modality and for the latent layer, the file's leak and cause_init."""
    W = {m: [w.astype(np.float64) for w in ws] for m, ws in spec["weights"].items()}
    Wz = {m: w.astype(np.float64) for m, w in spec["latent_weights"].items()}

    def f(a):
        return np.where(a > 0, a, slope * a)

    c = {m: [np.full(s, v) for s in sizes] for m, sizes in KSIZES.items()}
    z = np.full(K, v)
    for _ in range(steps):
        new = {}
        gz = np.zeros(K)
        for m, sizes in KSIZES.items():
            xm = x[m].astype(np.float64) if m in present else np.zeros(KDIMS[m])
            new[m] = []
            for i in range(len(sizes)):
                t = xm if i == 0 else c[m][i - 1]
                a = c[m][i] @ W[m][i]
                bottom = -2 * ((t - f(a)) * np.where(a > 0, 1.0, slope)) @ W[m][i].T
                p_above = f(c[m][i + 1] @ W[m][i + 1]) if i + 1 < len(sizes) else f(z @ Wz[m])
                new[m].append(c[m][i] - KLR[m] * (bottom + 2 * (c[m][i] - p_above)))
            if m in present:
                a = z @ Wz[m]
                gz += -2 * ((c[m][-1] - f(a)) * np.where(a > 0, 1.0, slope)) @ Wz[m].T
        c, z = new, z - KLR["latent"] * gz
    return z


@pytest.mark.parametrize("present", [tuple(KSIZES), ("visual",), ("tactile", "range")])
def test_three_senses_of_unequal_depth_and_rates_match_the_oracle(tmp_path, present):
    loc = load(_write_kinds(tmp_path / "k.npz"), amortised=False, warm_start=False,
               max_iter=30, tol=0)
    rng = np.random.default_rng(6)
    x = {m: rng.random(d).astype(np.float32) for m, d in KDIMS.items()}
    r = loc.step({m: x[m] for m in present})
    assert (r.n_iter, r.start, r.converged) == (30, "cause_init", False)
    np.testing.assert_allclose(r.z, _kinds_oracle(loc._spec, x, present, 30), rtol=1e-5,
                               atol=1e-6)


def test_a_sample_is_cast_to_float32_like_its_rounded_copy(tmp_path):
    loc = load(_write_kinds(tmp_path / "k.npz"), amortised=False, warm_start=False,
               max_iter=40, tol=0)
    rng = np.random.default_rng(11)
    x64 = {m: rng.random(d) * 0.9 + 0.05 for m, d in KDIMS.items()}   # float64, many digits
    a = loc.step(x64)
    b = loc.step({m: v.astype(np.float32) for m, v in x64.items()})
    np.testing.assert_array_equal(a.z, b.z)
    assert a.z.dtype == np.float32
    c = loc.step({m: v.astype(np.float32)[None] for m, v in x64.items()})  # (1, d) rows
    np.testing.assert_array_equal(c.z, b.z)


@pytest.mark.parametrize("shape", [(1, 1, 12), (2, 6), (12, 1), (3, 4)])
def test_a_sample_of_the_right_size_but_not_one_row_is_refused(model_file, shape):
    loc = load(model_file, amortised=False)
    with pytest.raises(ValueError, match=r"ONE sample of 12 values"):
        loc.step({"visual": np.zeros(shape, np.float32)})


@pytest.mark.parametrize("tol, match", [
    ({**{m: [1.0] * (len(s) + 1) for m, s in SIZES.items()}, "smell": [1.0]}, r"unknown \['smell'\]"),
    ({"visual": [1.0, 1.0], "tactile": [1.0] * 3}, r"tol\['visual'\] must hold 3"),
    ({"visual": [1.0, float("nan"), 1.0], "tactile": [1.0] * 3}, r"tol\['visual'\]"),
    ({"visual": [1.0] * 3, "tactile": [1.0, -1e-9, 1.0]}, r"tol\['tactile'\]"),
    (float("inf"), "finite number"), (-1.0, "finite number"), (None, "finite number"),
    (True, "finite number"), (np.float64("nan"), "finite number"),
])
def test_bad_criteria_refused(model_file, tol, match):
    with pytest.raises(ValueError, match=match):
        load(model_file, amortised=False, tol=tol)


def test_criteria_given_as_rows_read_like_flat_ones(tmp_path):
    path = _write_kinds(tmp_path / "k.npz")
    rng = np.random.default_rng(4)
    x = {m: rng.random(d).astype(np.float32) for m, d in KDIMS.items()}
    mse = _start_mse(read_spec(path), x, 0.23, 0.35)
    for side in (1.3, 0.7):
        tol = {k: np.full((1, len(s) + 1), 1e9) for k, s in KSIZES.items()}
        tol["visual"][0, 2] = mse["visual"][2] * side
        r = load(path, amortised=False, warm_start=False, max_iter=1, tol=tol).step(x)
        assert r.converged == (side > 1)


class _Bare:
    """A LocaliserBase whose inference is the start (for its own defaults)."""

    @staticmethod
    def make(spec, **kw):
        from multipred.runtime import LocaliserBase

        class Bare(LocaliserBase):
            def _refine(self, x, present, start):
                return start, 0, False

        return Bare(spec, **kw)


@pytest.mark.parametrize("make", ["Localiser", "LocaliserBase"])
def test_the_classes_defaults(model_file, make):
    from multipred.runtime import Localiser

    spec = read_spec(model_file)
    build = Localiser if make == "Localiser" else _Bare.make
    with pytest.raises(ValueError, match="fit_amortiser"):  # amortised=True by default
        build(spec)
    loc = build(spec, amortised=False)
    assert (loc.warm_start, loc.amortised, loc.max_iter, loc.threshold, loc.memory) == \
        (True, False, 500, None, None)
    assert build(spec, amortised=False, threshold=0.07).threshold == 0.07


@pytest.mark.parametrize("max_iter", [2.5, True, "5", None])
def test_max_iter_must_be_an_integer(model_file, max_iter):
    with pytest.raises(ValueError, match="max_iter must be an integer"):
        load(model_file, amortised=False, max_iter=max_iter)


def test_slam_must_be_an_instance_with_pose_cells(model_file):
    for bad in (object(), "ratslam"):
        with pytest.raises(ValueError, match="slam must be"):
            load(model_file, amortised=False, slam=bad)


def test_step_results_without_memory_and_the_step_count(model_file):
    import time

    loc = load(model_file, amortised=False, max_iter=3)
    assert loc.n_steps == 0
    t0 = time.perf_counter()
    r = loc.step(_sample(1))
    elapsed = time.perf_counter() - t0
    assert (r.cell, r.is_relocalisation, r.event, r.slam, r.map_pose) == (-1, False, None,
                                                                          None, None)
    assert np.isnan(r.distance) and not r.is_loop_closure
    assert 0 <= r.latency <= elapsed
    loc.step(_sample(2))
    assert loc.n_steps == 2
    loc.reset()
    assert loc.n_steps == 0 and loc.step(_sample(1)).start == "cause_init"
    assert loc.n_steps == 1


def test_step_results_carry_the_memorys_and_the_back_ends_records(model_file):
    from multipred.slam import RatSLAM

    loc = load(model_file, amortised=False, max_iter=3, threshold=0.05,
               slam=RatSLAM(view_threshold=0.1, shape=(9, 9, 36)))
    r = loc.step(_sample(1), pose=[0.5, 0.25, 1.0], odometry=(0.0, 0.0, 0.0))
    assert (r.event.cell, r.event.is_relocalisation) == (r.cell, r.is_relocalisation) == (0, False)
    assert r.event.distance == r.distance == np.inf
    assert r.slam is not None and r.slam.pose is r.map_pose
    assert r.is_loop_closure == bool(r.slam.is_loop_closure)


def test_diverging_inference_is_refused_without_numpy_warnings(tmp_path):
    import warnings

    path = _write(tmp_path / "d.npz", edit=lambda h, a: h.update(
        cause_lr={"visual": 1e3, "tactile": 1e3, "latent": 1e3}))
    loc = load(path, amortised=False, max_iter=200, tol=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match="inference diverged"):
            loc.step(_sample(1))


def test_version_1_preprocessing_is_read_into_every_entry(tmp_path):
    def ints(h, a):
        h["preprocessing"].update(tactile_min=[-1] * 72, tactile_max=[3] * 71 + [-1])

    pre = read_spec(_write(tmp_path / "v1.npz", edit=ints))["preprocessing"]
    assert pre["image_shape"] == (2, 2, 3)
    assert pre["modalities"]["visual"] == {"kind": "image", "shape": (2, 2, 3)}
    tac = pre["modalities"]["tactile"]
    assert tac["kind"] == "bounded"
    for got, want in ((pre["tactile_min"], [-1] * 72), (pre["tactile_max"], [3] * 71 + [-1]),
                      (tac["min"], [-1] * 72), (tac["max"], [3] * 71 + [-1])):
        assert got.dtype == np.float64
        np.testing.assert_array_equal(got, want)
    assert read_spec(_write(tmp_path / "none.npz", pre=False))["preprocessing"] is None


@pytest.mark.parametrize("edit", [
    lambda p: p.update(tactile_max=[3.0] * 71),                          # unequal lengths
    lambda p: p.update(tactile_min=[-1.0] * 70, tactile_max=[3.0] * 70),  # the model has 72
    lambda p: p.update(image_shape=[2, 6]),                               # not (H, W, C)
    lambda p: p.update(image_shape=[2, 2, 2]),                            # 8 values, model 12
])
def test_damaged_version_1_preprocessing_refused(tmp_path, edit):
    path = _write(tmp_path / "bad.npz", edit=lambda h, a: edit(h["preprocessing"]))
    with pytest.raises(FileFormatError, match=r"preprocessing (tactile_min|image_shape)"):
        read_spec(path)


def test_a_damaged_amortiser_is_refused_naming_the_file(tmp_path):
    path = _write(tmp_path / "am.npz", edit=lambda h, a: h.update(amortiser={"subsets": []}))
    with pytest.raises(FileFormatError, match="'A_mu_0' is missing") as info:
        read_spec(path)
    assert str(info.value).startswith(f"{path}: amortiser")


def test_max_iter_0_needs_the_amortised_guess(model_file):
    # a warm start alone has nothing to start the first sample from, and would then repeat
    # the constant cause_init for ever
    with pytest.raises(ValueError, match="max_iter=0 needs amortised"):
        load(model_file, amortised=False, warm_start=True, max_iter=0)
