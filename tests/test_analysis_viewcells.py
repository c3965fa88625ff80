import numpy as np
import pytest

from multipred.analysis import ViewCellMemory, pose_distance, representation_distance
from multipred.data.synthetic import make_synthetic


def _hand_case():
    X = np.array([[0.0, 0.0], [1.0, 0.0], [0.05, 0.0], [1.02, 0.0], [3.0, 0.0]])
    poses = np.array([[0, 0, 0], [5, 0, 0], [0.1, 0, 0], [9, 0, 0], [2, 2, 0]], dtype=float)
    return X, poses


def test_hand_computed_sequence():
    X, poses = _hand_case()
    out = ViewCellMemory(threshold=0.1, metric="euclidean", pose_threshold=0.2).run(X, poses)
    np.testing.assert_array_equal(out.cell, [0, 1, 0, 1, 2])
    np.testing.assert_array_equal(out.is_relocalisation, [False, False, True, True, False])
    np.testing.assert_array_equal(out.matched_cell, [-1, -1, 0, 1, -1])
    np.testing.assert_allclose(out.distance, [np.inf, 1.0, 0.05, 0.02, 2.0])
    np.testing.assert_array_equal(out.cell_samples, [0, 1, 4])
    np.testing.assert_allclose(out.matched_pose[2], poses[0])
    assert np.all(np.isnan(out.matched_pose[[0, 1, 4]]))
    # sample 2 matched a pose 0.1 m away (correct), sample 3 one 4 m away (wrong)
    np.testing.assert_allclose(out.match_error[[2, 3]], [0.1, 4.0])
    assert out.loop_closure_quality() == pytest.approx(0.5)
    assert out.loop_closure_quality(pose_threshold=5.0) == pytest.approx(1.0)
    np.testing.assert_array_equal(out.cross_set_relocalisations([0, 2]), [[0, 0], [2, 0]])


def test_threshold_is_strict():
    X = np.array([[0.0], [0.1]])
    out = ViewCellMemory(threshold=0.1, metric="euclidean").run(X, np.zeros((2, 3)))
    assert out.n_cells == 2  # distance equal to the threshold: novel


@pytest.mark.parametrize("metric", ["correlation", "cosine", "euclidean"])
def test_streaming_equals_batch(metric):
    data, poses = make_synthetic(150, seed=1)
    Z = data["visual"]
    thr = {"correlation": 0.1, "cosine": 0.02, "euclidean": 1.0}[metric]
    batch = ViewCellMemory(thr, metric).run(Z, poses)
    mem = ViewCellMemory(thr, metric)
    events = [mem.observe(z, p) for z, p in zip(Z, poses, strict=True)]
    stream = mem.result()
    assert 5 < batch.n_cells < 150 and batch.relocalisations.size > 5  # both kinds happen
    for name in ("cell", "is_relocalisation", "matched_cell", "distance", "cell_samples",
                 "cell_poses", "poses"):
        np.testing.assert_array_equal(getattr(stream, name), getattr(batch, name), err_msg=name)
    np.testing.assert_array_equal(stream.matched_pose, batch.matched_pose)
    assert [e.cell for e in events] == batch.cell.tolist()
    # continuing a run after streaming part of it gives the same as one run
    mem2 = ViewCellMemory(thr, metric)
    for z, p in zip(Z[:40], poses[:40], strict=True):
        mem2.observe(z, p)
    cont = mem2.run(Z[40:], poses[40:], reset=False)
    np.testing.assert_array_equal(cont.cell, batch.cell)


def test_brute_force_oracle():
    """Re-derive every decision from the full distance matrix."""
    data, poses = make_synthetic(120, seed=4)
    Z = data["tactile"]
    thr = 0.05
    out = ViewCellMemory(thr).run(Z, poses)
    D = representation_distance(Z, metric="correlation", dtype=np.float64)
    cells = []
    for i in range(Z.shape[0]):
        if cells:
            d = D[i, cells]
            j = int(np.argmin(d))
            if d[j] < thr:
                assert out.is_relocalisation[i] and out.matched_cell[i] == j
                assert out.distance[i] == pytest.approx(d[j], abs=1e-9)
                continue
        assert not out.is_relocalisation[i]
        cells.append(i)
    np.testing.assert_array_equal(out.cell_samples, cells)


def test_precomputed_matches_representation_metric():
    X, poses = _hand_case()
    D = representation_distance(X, metric="euclidean", dtype=np.float64)
    a = ViewCellMemory(0.1, "euclidean").run(X, poses)
    b = ViewCellMemory(0.1, "precomputed").run(D, poses)
    np.testing.assert_array_equal(a.cell, b.cell)
    np.testing.assert_allclose(a.distance, b.distance)
    mem = ViewCellMemory(0.1, "precomputed")
    for i in range(5):
        mem.observe(D[i, :i], poses[i])  # only the distances to earlier samples
    np.testing.assert_array_equal(mem.result().cell, a.cell)
    cross = pose_distance(poses)
    assert cross.shape == (5, 5)


def test_no_relocalisation_quality_is_nan():
    out = ViewCellMemory(0.01, "euclidean").run(np.eye(3), np.zeros((3, 3)))
    assert np.isnan(out.loop_closure_quality())


def test_refusals():
    X, poses = _hand_case()
    with pytest.raises(ValueError, match="same number of samples"):
        ViewCellMemory(0.1, "euclidean").run(X, poses[:3])
    with pytest.raises(ValueError, match="NaN"):
        ViewCellMemory(0.1, "euclidean").run(np.full((3, 2), np.nan), poses[:3])
    with pytest.raises(ValueError, match="threshold"):
        ViewCellMemory(-0.1)
    with pytest.raises(ValueError, match="pose_cell"):
        ViewCellMemory(0.1, "euclidean").observe([1.0, 2.0], [0.0, 0.0, 0.0], pose_cell=[1.0])
    with pytest.raises(ValueError, match="metric must be one of"):
        ViewCellMemory(0.1, "hamming")
    mem = ViewCellMemory(0.1)
    with pytest.raises(ValueError, match="sample 0 is constant"):
        mem.observe(np.ones(4), np.zeros(3))
    mem.observe(np.arange(4.0), np.zeros(3))
    with pytest.raises(ValueError, match="has 5 features"):
        mem.observe(np.arange(5.0), np.zeros(3))
    with pytest.raises(ValueError, match="3 features"):
        mem.observe(np.arange(4.0), np.zeros(2))
    pre = ViewCellMemory(0.1, "precomputed")
    pre.observe(np.zeros(0), np.zeros(3))
    with pytest.raises(ValueError, match="distances to the 1 previously observed"):
        pre.observe(np.zeros(0), np.zeros(3))
    with pytest.raises(ValueError, match="at least 4 columns"):
        ViewCellMemory(0.1, "precomputed").run(np.zeros((5, 3)), poses)
    out = ViewCellMemory(0.1, "euclidean").run(X, poses)
    with pytest.raises(ValueError, match="set_starts"):
        out.cross_set_relocalisations([1, 3])


def test_threshold_zero_makes_every_sample_a_cell_and_pose_cells_are_stored():
    m = ViewCellMemory(0.0, "euclidean")
    out = m.run(np.zeros((4, 2)), np.zeros((4, 3)))        # identical samples, never matched
    assert out.n_cells == 4 and not out.is_relocalisation.any()
    assert np.isnan(m.cell_pose_cells).all()
    m = ViewCellMemory(0.5, "euclidean")
    m.observe([0.0, 0.0], [0.0, 0.0, 0.0], pose_cell=[1.0, 2.0, 3.0])
    ev = m.observe([0.1, 0.0], [1.0, 0.0, 0.0], pose_cell=[9.0, 9.0, 9.0])
    assert ev.is_relocalisation
    np.testing.assert_array_equal(ev.cell_pose_cell, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(m.cell_pose_cells, [[1.0, 2.0, 3.0]])


def test_cross_set_counts_and_every_kind_of_bad_set_start():
    X, poses = _hand_case()
    out = ViewCellMemory(threshold=0.1, metric="euclidean", pose_threshold=0.2).run(X, poses)
    one = out.cross_set_relocalisations([0])                 # one set: every event in it
    assert one.dtype == np.int64 and one.tolist() == [[2]]
    three = out.cross_set_relocalisations(np.array([0, 2, 3]))
    assert three.dtype == np.int64
    # sample 2 (set 1) matched cell 0 (made in set 0); sample 3 (set 2) matched cell 1 (set 0)
    np.testing.assert_array_equal(three, [[0, 0, 0], [1, 0, 0], [1, 0, 0]])
    assert out.cross_set_relocalisations([0, 4]).tolist() == [[2, 0], [0, 0]]   # last start n-1
    for bad in ([], [[0, 2]], [1, 3], [0, 2, 2], [0, 3, 2], [0, 5], [0, 2, 7], [0, 6, 2],
                [0.0, 2.0], [0, 2.5], ["0", "2"]):
        with pytest.raises(ValueError, match="^set_starts must be increasing"):
            out.cross_set_relocalisations(bad)


def test_loop_closure_quality_is_strict_checked_and_quiet():
    import warnings

    X, poses = _hand_case()
    out = ViewCellMemory(threshold=0.1, metric="euclidean", pose_threshold=0.2).run(X, poses)
    # the two events are 0.1 and 4.0 away: a threshold equal to an error does not count it
    assert out.loop_closure_quality(pose_threshold=0.1) == 0.0
    assert out.loop_closure_quality(pose_threshold=4.0) == 0.5
    assert out.loop_closure_quality(pose_threshold=4.0 + 1e-9) == 1.0
    for bad in (-1.0, 0.0, float("nan")):
        with pytest.raises(ValueError, match="^pose_threshold must"):
            out.loop_closure_quality(pose_threshold=bad)
    none = ViewCellMemory(0.01, "euclidean").run(np.eye(3), np.zeros((3, 3)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")                       # no "mean of empty slice"
        assert np.isnan(none.loop_closure_quality())


def test_the_result_carries_the_memorys_pose_settings():
    X = np.array([[0.0, 0.0], [1.0, 0.0], [0.05, 0.0]])
    poses = np.array([[0.0, 0.0, 0.0], [5.0, 0.0, 0.0], [0.3, 0.4, 1.0]])
    mem = ViewCellMemory(0.1, "euclidean", pose_threshold=0.9, rot_scale=0.25, trans_scale=1.5)
    out = mem.run(X, poses)
    # sample 2 matched cell 0: 0.25 * 1 rad + 1.5 * 0.5 m
    assert out.match_error[2] == pytest.approx(0.25 * 1.0 + 1.5 * 0.5)
    assert (out.pose_threshold, out.rot_scale, out.trans_scale) == (0.9, 0.25, 1.5)
    assert out.loop_closure_quality() == 0.0                 # 1.0 is not under 0.9
    assert out.loop_closure_quality(pose_threshold=1.01) == 1.0


def test_an_empty_result_keeps_its_dtypes_and_runs_start_afresh():
    empty = ViewCellMemory(0.1, "euclidean").result()
    assert empty.cell.dtype == np.int64 and empty.matched_cell.dtype == np.int64
    assert empty.is_relocalisation.dtype == bool and empty.cell.shape == (0,)
    assert empty.matched_pose.shape == (0, 3) and empty.poses.shape == (0, 3)
    X, poses = _hand_case()
    mem = ViewCellMemory(0.1, "euclidean")
    first = mem.run(X, poses)
    again = mem.run(X, poses)                                # reset by default
    np.testing.assert_array_equal(again.cell, first.cell)
    more = mem.run(X[:2], poses[:2], reset=False)            # continues: 7 samples
    assert more.cell.shape == (7,) and more.is_relocalisation[-2:].tolist() == [True, True]
    with pytest.raises(ValueError, match="X has 3 features, the memory holds 2-d"):
        mem.run(np.ones((2, 3)), poses[:2], reset=False)
    # integer representations are the same representations
    np.testing.assert_array_equal(
        ViewCellMemory(0.5, "euclidean").run((X * 100).astype(int), poses).cell,
        ViewCellMemory(0.5, "euclidean").run(X * 100, poses).cell)


def test_run_refuses_bad_arrays_by_their_names():
    X, poses = _hand_case()
    mem = ViewCellMemory(0.1, "euclidean")
    for args, msg in (((X[:, 0], poses), "^X must be 2-D"), ((X, poses[:, :2]), "^poses must"),
                      ((X, poses[:4]), "^X and poses must have the same number of samples"),
                      ((np.full((5, 2), np.nan), poses), "^X contains 10 NaN")):
        with pytest.raises(ValueError, match=msg):
            mem.run(*args)
    pre = ViewCellMemory(0.1, "precomputed")
    D = np.abs(np.subtract.outer(X[:, 0], X[:, 0]))
    # exactly wide enough: row i holds its distances to the i earlier samples
    np.testing.assert_array_equal(pre.run(D[:, :4], poses).cell,
                                  ViewCellMemory(0.1, "euclidean").run(X, poses).cell)


def test_cosine_rows_are_not_centred_and_the_tolerance_is_relative_and_inclusive():
    X = np.array([[1.0, 2.0, 4.0], [2.0, 1.0, 4.0], [1.0, 2.5, 4.0]])  # nonzero means
    mem = ViewCellMemory(threshold=0.0, metric="cosine")
    out = mem.run(X, np.zeros((3, 3)))
    ref = representation_distance(X[1:], X[:1], metric="cosine", dtype=np.float64)[:, 0]
    np.testing.assert_allclose(out.distance[1:], ref, rtol=1e-12)
    for metric, row, ok in (("cosine", [1e-12, 0.0], False),  # the norm is the tolerance itself
                            ("cosine", [1.5e-12, 0.0], True),  # below 1 the scale is 1
                            ("correlation", [1e6, 1e6, 1e6 + 1e-7], False)):  # relative to 1e6
        mem = ViewCellMemory(metric=metric)
        if ok:
            mem.observe(row, [0.0, 0.0, 0.0])
        else:
            what = "constant" if metric == "correlation" else "all-zero"
            with pytest.raises(ValueError, match=rf"^sample 0 is {what}; its {metric} distance"):
                mem.observe(row, [0.0, 0.0, 0.0])


def test_observe_checks_each_input_by_name_and_keeps_float_poses():
    mem = ViewCellMemory(metric="euclidean")
    for args, match in ((([1.0, 2.0], [0.0, 0.0]), r"^pose \(sample 0\) must have 3 features"),
                        (([1.0, 2.0], [[0.0, 0.0, 0.0]]), r"^pose \(sample 0\) must be 1-D"),
                        (([[1.0, 2.0]], [0.0, 0.0, 0.0]), r"^x \(sample 0\) must be 1-D")):
        with pytest.raises(ValueError, match=match):
            mem.observe(*args)
    for cell, match in (([[1.0, 2.0, 3.0]], "^pose_cell must be 1-D"),
                        ([1.0, 2.0], "^pose_cell must have 3 features")):
        with pytest.raises(ValueError, match=match):
            mem.observe([1.0, 2.0], [0.0, 0.0, 0.0], pose_cell=cell)
    ev = mem.observe([1, 2], [1, 2, 0], pose_cell=[3, 4, 5])
    assert ev.pose.dtype == np.float64 and ev.cell_pose_cell.dtype == np.float64
    ev = ViewCellMemory(metric="precomputed").observe([], [1, 2, 0])
    assert ev.pose.dtype == np.float64


def test_memory_defaults_settings_by_name_and_every_field_of_an_event():
    mem = ViewCellMemory()
    assert (mem.threshold, mem.metric, mem.pose_threshold, mem.rot_scale, mem.trans_scale) == \
        (0.3, "correlation", 0.2, 0.3, 1.0)
    zero = ViewCellMemory(threshold=0.0, rot_scale=0.0, trans_scale=0.0)
    assert (zero.threshold, zero.rot_scale, zero.trans_scale) == (0.0, 0.0, 0.0)
    for kw in ("threshold", "pose_threshold", "rot_scale", "trans_scale"):
        with pytest.raises(ValueError, match=f"^{kw} must be"):
            ViewCellMemory(**{kw: -1.0})
    mem = ViewCellMemory(threshold=0.5, metric="euclidean")
    first = mem.observe([0.0, 0.0], [1.0, 2.0, 0.5])
    again = mem.observe([0.1, 0.0], [1.5, 2.0, 0.5], pose_cell=[4.0, 5.0, 6.0])
    assert (first.sample, first.cell, first.is_relocalisation, first.matched_cell) == \
        (0, 0, False, -1)
    assert (again.sample, again.cell, again.is_relocalisation, again.matched_cell) == (1, 0, True, 0)
    for ev in (first, again):
        assert ev.matched_pose.dtype == np.float64 and ev.cell_pose_cell.dtype == np.float64
    assert np.isnan(first.matched_pose).all() and np.isnan(first.cell_pose_cell).all()
    np.testing.assert_array_equal(again.matched_pose, [1.0, 2.0, 0.5])
    assert np.isnan(again.cell_pose_cell).all()  # the matched cell was stored without one
