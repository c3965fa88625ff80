"""``multipred combine``: refusals on runs that are not the same experiment (no simulation).

The numbers of a combination against a run over the same seeds are checked in
tests/test_experiments_dask.py, on its serial two-seed run.
"""

import copy
import json

import pytest

from multipred.cli import main
from multipred.experiments.combine import check_compatible, combine_runs, seeds_of


def _metrics(seed, **changes):
    m = {"run": {"suite": "physical", "profile": "paper", "data": "simulated", "seed": seed,
                 "commit": "abc", "command": f"multipred reproduce --seed {seed}"},
         "settings": {"name": "paper", "scale": 1.0, "pcn": {"epochs": 200}},
         "test_sets": ["test1", "test2"], "models": {"multipred": {}, "random": {}}}
    for dotted, v in changes.items():
        d = m
        *path, last = dotted.split("__")
        for k in path:
            d = d[k]
        if v is None:
            del d[last]
        else:
            d[last] = v
    return m


def _run(folder, m):
    folder.mkdir(parents=True)
    (folder / "metrics.json").write_text(json.dumps(m))
    return folder


def test_a_one_seed_run_and_a_run_over_seeds_are_read(tmp_path):
    one = _run(tmp_path / "one", _metrics(3))
    assert list(seeds_of(one)) == [3] and seeds_of(one)[3][0] == one
    many = _run(tmp_path / "many", {"seeds": [0, 1], "per_seed": {}})
    for s in (0, 1):
        _run(many / f"seed-{s}", _metrics(s))
    got = seeds_of(many)
    assert sorted(got) == [0, 1] and got[1][0] == many / "seed-1"
    assert got[1][1]["run"]["seed"] == 1


@pytest.mark.parametrize("change, named", [
    ({"settings__pcn__epochs": 20}, "settings.pcn.epochs"),
    ({"run__suite": "sim"}, "run.suite"),
    ({"run__data": "/some/folder"}, "run.data"),
    ({"test_sets": ["test1"]}, "test_sets"),
    ({"models": {"multipred": {}}}, "models"),
    ({"settings__scale": None}, "settings.scale"),
])
def test_a_different_experiment_is_refused_naming_the_difference(change, named):
    seeds = {0: ("a", _metrics(0)), 1: ("b", _metrics(1, **change))}
    with pytest.raises(ValueError, match=rf"seed 1 \(b\) is not the same experiment as seed 0 "
                                         rf"\(a\): {named} is"):
        check_compatible(seeds)


def test_provenance_may_differ():
    check_compatible({0: ("a", _metrics(0)),
                      1: ("b", _metrics(1, run__commit="def", run__command="other",
                                        run__machine="arm64"))})


def test_bad_runs_are_refused(tmp_path):
    a = _run(tmp_path / "a", _metrics(0))
    b = _run(tmp_path / "b", _metrics(0))
    with pytest.raises(ValueError, match="seed 0 is in two of the runs"):
        combine_runs(tmp_path / "out", [a, b])
    with pytest.raises(ValueError, match="runs hold 1 seed; a report over seeds needs at least"):
        combine_runs(tmp_path / "out", [a])
    with pytest.raises(ValueError, match="at least one run folder"):
        combine_runs(tmp_path / "out", [])
    with pytest.raises(FileNotFoundError, match="no metrics.json"):
        combine_runs(tmp_path / "out", [a, tmp_path / "missing"])
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "metrics.json").write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        seeds_of(tmp_path / "bad")
    no_seed = copy.deepcopy(_metrics(0))
    del no_seed["run"]["seed"]
    with pytest.raises(ValueError, match="no run.seed"):
        seeds_of(_run(tmp_path / "noseed", no_seed))
    assert not (tmp_path / "out").exists()  # nothing written before the checks pass


def test_a_seed_folder_with_its_own_stages_is_not_overwritten(tmp_path):
    a = _run(tmp_path / "a", _metrics(0))
    b = _run(tmp_path / "b", _metrics(1))
    (tmp_path / "out" / "seed-1" / "stages").mkdir(parents=True)
    with pytest.raises(ValueError, match="seed-1 is a run folder with its own stages; not "
                                         "overwriting it"):
        combine_runs(tmp_path / "out", [a, b])
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["seed-1"]  # seed-0 not placed
    assert (tmp_path / "out" / "seed-1" / "stages").is_dir()


def test_a_copied_seed_says_where_its_arrays_are(tmp_path):
    """A seed folder as combine copies it (report, metrics, figures; no stage cache): reading
    its arrays names the reason and the run it came from, not a bare 'no finished stage'."""
    from multipred.experiments.results import RunResults
    both = _run(tmp_path / "both", {"seeds": [0, 1], "per_seed": {}})
    _run(both / "seed-1", _metrics(1))
    seed = RunResults(both).seed(1)
    with pytest.raises(FileNotFoundError, match=r"no stage cache here.*--seed 1.*--link"):
        seed.arrays("multipred")
    (both / "seed-1" / "stages").mkdir()  # a run with a cache but without that stage
    with pytest.raises(FileNotFoundError, match="no finished stage 'eval-multipred'"):
        seed.arrays("multipred")


def test_cli_names_the_error_in_one_line(tmp_path, capsys):
    a = _run(tmp_path / "a", _metrics(0))
    b = _run(tmp_path / "b", _metrics(1, settings__pcn__epochs=10))
    assert main(["combine", str(a), str(b), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("multipred combine: error: seed 1") and "settings.pcn.epochs" in err
    assert "\n" not in err


def test_the_report_over_seeds_names_the_code_that_wrote_it():
    # seeds computed at other commits keep theirs in per_seed; the header names this process's
    import multipred
    from multipred._version import code_commit
    from multipred.experiments.seeds import run_over_seeds

    first = _metrics(1, run__commit="old", run__multipred_version="0.0.1")["run"]
    run = run_over_seeds(first, "multipred combine a b")
    assert run["commit"] == code_commit() and run["commit"] != "old"
    assert run["multipred_version"] == multipred.__version__
    assert run["command"] == "multipred combine a b" and "seed" not in run
    assert run["suite"] == "physical" and first["commit"] == "old"  # the seed's own unchanged
