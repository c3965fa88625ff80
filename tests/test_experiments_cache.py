import json

import pytest

from multipred.experiments.cache import MARKER, StageCache, stable_hash


def test_stable_hash_ignores_key_order():
    assert stable_hash({"a": 1, "b": [1, 2]}) == stable_hash({"b": [1, 2], "a": 1})
    assert stable_hash({"a": 1}) != stable_hash({"a": 2})


def test_reuse_and_invalidation(tmp_path):
    calls = []

    def make(tag):
        def fn(folder):
            calls.append(tag)
            (folder / "out.txt").write_text(tag)
            return {"tag": tag}
        return fn

    cache = StageCache(tmp_path, log=None)
    a = cache.run("a", {"x": 1}, make("a1"))
    b = cache.run("b", {"y": 1}, make("b1"), depends=("a",))
    assert not a.reused and not b.reused and (b.path / "out.txt").read_text() == "b1"

    again = StageCache(tmp_path, log=None)
    assert again.run("a", {"x": 1}, make("a2")).reused
    rb = again.run("b", {"y": 1}, make("b2"), depends=("a",))
    assert rb.reused and rb.summary == {"tag": "b1"} and calls == ["a1", "b1"]

    # a changed setting upstream reruns the stage and everything downstream of it
    third = StageCache(tmp_path, log=None)
    assert not third.run("a", {"x": 2}, make("a3")).reused
    assert not third.run("b", {"y": 1}, make("b3"), depends=("a",)).reused
    assert calls == ["a1", "b1", "a3", "b3"]


def test_half_written_stage_is_not_trusted(tmp_path):
    cache = StageCache(tmp_path, log=None)
    res = cache.run("a", {}, lambda f: {"n": 1})
    (res.path / MARKER).unlink()  # as if the run died before the marker was written
    calls = []
    again = StageCache(tmp_path, log=None)
    res2 = again.run("a", {}, lambda f: calls.append(1) or {"n": 2})
    assert not res2.reused and calls == [1]
    assert json.loads((res2.path / MARKER).read_text())["summary"] == {"n": 2}


def test_failed_stage_leaves_no_finished_folder(tmp_path):
    cache = StageCache(tmp_path, log=None)

    def boom(folder):
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        cache.run("a", {}, boom)
    assert not any((p / MARKER).exists() for p in tmp_path.iterdir())
    with pytest.raises(RuntimeError, match="has not run"):
        cache.run("b", {}, lambda f: {}, depends=("zzz",))


def _stage_writing(calls):
    def fn(folder):
        calls.append(1)
        (folder / "sub").mkdir(exist_ok=True)
        (folder / "sub" / "arrays.bin").write_bytes(b"x" * 100)
        (folder / "model.bin").write_bytes(b"y" * 50)
        return {"n": len(calls)}
    return fn


def test_record_holds_size_and_sha256_of_every_artefact(tmp_path):
    import hashlib

    res = StageCache(tmp_path, log=None).run("a", {}, _stage_writing([]))
    info = json.loads((res.path / MARKER).read_text())
    assert info["artefacts"] == {
        "model.bin": {"size": 50, "sha256": hashlib.sha256(b"y" * 50).hexdigest()},
        "sub/arrays.bin": {"size": 100, "sha256": hashlib.sha256(b"x" * 100).hexdigest()}}


@pytest.mark.parametrize("damage", ["truncate", "flip", "delete"])
def test_damaged_artefact_is_recomputed(tmp_path, damage):
    calls, lines = [], []
    res = StageCache(tmp_path, log=None).run("a", {}, _stage_writing(calls))
    target = res.path / "sub" / "arrays.bin"
    if damage == "truncate":
        target.write_bytes(b"x" * 10)
    elif damage == "flip":  # same size, other bytes: only the checksum notices
        target.write_bytes(b"x" * 99 + b"z")
    else:
        target.unlink()
    again = StageCache(tmp_path, log=lines.append).run("a", {}, _stage_writing(calls))
    assert not again.reused and calls == [1, 1]
    assert target.read_bytes() == b"x" * 100
    assert "sub/arrays.bin" in lines[0] and "computing the stage again" in lines[0]
    # intact now: reused, silently verified
    third = StageCache(tmp_path, log=None).run("a", {}, _stage_writing(calls))
    assert third.reused and calls == [1, 1]


def test_record_without_checksums_is_reused_with_a_note(tmp_path):
    res = StageCache(tmp_path, log=None).run("a", {}, _stage_writing([]))
    info = json.loads((res.path / MARKER).read_text())
    del info["artefacts"]  # as an older multipred wrote it
    (res.path / MARKER).write_text(json.dumps(info))
    lines = []
    again = StageCache(tmp_path, log=lines.append).run("a", {}, _stage_writing([]))
    assert again.reused and "reused unverified" in lines[0]
