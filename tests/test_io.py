import numpy as np
import pytest

from multipred._io import FileFormatError, load_npz, save_npz


def test_round_trip(tmp_path):
    arrays = {"w": np.arange(6, dtype=np.float32).reshape(2, 3), "i": np.arange(4)}
    path = save_npz(tmp_path / "m.npz", arrays, {"format": "thing", "format_version": 1, "x": [1]})
    header, back = load_npz(path, expected_format="thing", max_version=1)
    assert header["x"] == [1]
    for k, v in arrays.items():
        np.testing.assert_array_equal(back[k], v)
        assert back[k].dtype == v.dtype
    assert [p.name for p in tmp_path.iterdir()] == ["m.npz"]  # no temporary left behind


def test_refusals(tmp_path):
    path = save_npz(tmp_path / "m.npz", {"a": np.ones(2)}, {"format": "thing", "format_version": 2})
    with pytest.raises(FileFormatError, match="expected 'other'"):
        load_npz(path, expected_format="other", max_version=2)
    with pytest.raises(FileFormatError, match="format_version 2 is not supported"):
        load_npz(path, expected_format="thing", max_version=1)
    raw = path.read_bytes()
    bad = tmp_path / "t.npz"
    bad.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(FileFormatError, match="truncated or corrupt"):
        load_npz(bad, expected_format="thing", max_version=2)
    plain = tmp_path / "p.npz"
    np.savez(plain, a=np.ones(2))
    with pytest.raises(FileFormatError, match="not a multipred file"):
        load_npz(plain, expected_format="thing", max_version=2)
    with pytest.raises(FileNotFoundError):
        load_npz(tmp_path / "nope.npz", expected_format="thing", max_version=2)
    with pytest.raises(ValueError, match="dtype object"):
        save_npz(tmp_path / "o.npz", {"a": np.array([{}], dtype=object)}, {"format": "t"})
