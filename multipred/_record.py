"""The record of what wrote a folder: ``.multipred-record.json``.

A command that writes a folder (``multipred train``, ``simulate``, ``combine``,
``reproduce``) leaves beside its files a small JSON record: the command, what it made (e.g. the
model kind), a digest of the data it was made from (``train``), and the SHA-256 of every file it
wrote. Readers compare the folder with its record before trusting it, so a file replaced or left
over from an earlier command is named instead of being used.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from multipred._io import FileFormatError, atomic_write

RECORD = ".multipred-record.json"
FORMAT = "multipred.OutputRecord"
FORMAT_VERSION = 1


def sha256_of(path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(1 << 20):
            h.update(block)
    return h.hexdigest()


def read_json(path, what: str = "file") -> object:
    """Parse the JSON file ``path``; a missing, unreadable or truncated file names itself."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such {what}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise FileFormatError(f"{path}: cannot be read as a {what} ({exc})") from exc
    try:
        return json.loads(text)
    except ValueError as exc:
        raise FileFormatError(f"{path}: not valid JSON (truncated or damaged?): {exc}") from exc


def write_json(path, obj) -> Path:
    """Write ``obj`` as indented JSON to ``path`` atomically."""
    text = json.dumps(obj, indent=1)
    return atomic_write(path, lambda tmp: Path(tmp).write_text(text))


def write_record(folder, command: str, files, **fields) -> Path:
    """Record that ``command`` wrote ``files`` (names inside ``folder``) and ``fields``."""
    folder = Path(folder)
    rec = {"format": FORMAT, "format_version": FORMAT_VERSION, "command": command, **fields,
           "files": {str(f): sha256_of(folder / f) for f in sorted(files)}}
    return write_json(folder / RECORD, rec)


def read_record(folder) -> dict | None:
    """The record of ``folder``, or ``None`` when it has none."""
    path = Path(folder) / RECORD
    if not path.is_file():
        return None
    rec = read_json(path, "output record")
    if not isinstance(rec, dict) or rec.get("format") != FORMAT or \
            not isinstance(rec.get("files"), dict) or not isinstance(rec.get("command"), str):
        raise FileFormatError(f"{path}: not a multipred output record")
    if rec.get("format_version") not in range(1, FORMAT_VERSION + 1):
        raise FileFormatError(f"{path}: format_version {rec.get('format_version')!r} is not "
                              f"supported (this multipred reads versions 1 to {FORMAT_VERSION})")
    return rec


def verify_folder(folder, *, command: str, remedy: str) -> dict | None:
    """Check that every file recorded in ``folder``'s record is there, unchanged.

    Returns the record (``None`` for a folder without one, written by an older multipred).

    Raises
    ------
    FileFormatError
        The record names another command, or a recorded file is missing or differs; the
        message names the file.
    """
    folder = Path(folder)
    rec = read_record(folder)
    if rec is None:
        return None
    if rec["command"] != command:
        raise FileFormatError(f"{folder / RECORD}: this folder was written by 'multipred "
                              f"{rec['command']}', not by 'multipred {command}'; {remedy}")
    for name, digest in rec["files"].items():
        path = folder / name
        if not path.is_file():
            raise FileFormatError(f"{path}: missing, though the folder's record ({RECORD}) "
                                  f"lists it; {remedy}")
        if sha256_of(path) != digest:
            raise FileFormatError(f"{path}: differs from the file 'multipred {command}' wrote "
                                  f"(its record {RECORD} holds another SHA-256); the folder "
                                  f"mixes files of different runs; {remedy}")
    return rec


def read_trained_folder(model_dir, *, model: str | None = None):
    """``(entry.json contents, Preprocessor)`` of a folder from ``multipred train``, checked.

    The folder's files must agree with its record (``.multipred-record.json``: the command,
    model kind and SHA-256 of every file written), and with ``model`` when given; a file that
    disagrees is named. Folders without a record (older multipred) are checked for the model
    kind only.
    """
    from multipred.data import Preprocessor

    model_dir = Path(model_dir)
    info_path = model_dir / "entry.json"
    if model_dir.is_file():
        raise ValueError(f"{model_dir} is a file; give the folder 'multipred train' wrote")
    if not model_dir.is_dir():
        raise FileNotFoundError(f"{model_dir}: no such trained-model folder")
    if not info_path.exists():
        raise FileNotFoundError(f"{model_dir}: not a trained-model folder (no entry.json); "
                                "make one with 'multipred train'")
    remedy = "train the model again into an empty folder"
    rec = verify_folder(model_dir, command="train", remedy=remedy)
    info = read_json(info_path, "trained-model description")
    if not isinstance(info, dict) or "model" not in info:
        raise FileFormatError(f"{info_path}: not a trained-model description (no 'model')")
    if rec is not None and rec.get("model") != info["model"]:
        raise FileFormatError(f"{info_path}: describes a {info['model']!r} model but the "
                              f"folder's record says {rec.get('model')!r}; {remedy}")
    if model is not None and info["model"] != model:
        raise FileFormatError(f"{info_path}: the folder holds a {info['model']!r} model, "
                              f"not {model!r}")
    pre_path = model_dir / "preprocessor.json"
    try:
        pre = Preprocessor.from_dict(read_json(pre_path, "preprocessing description"))
    except FileFormatError:
        raise
    except (KeyError, TypeError, ValueError) as exc:
        raise FileFormatError(f"{pre_path}: {exc}") from exc
    return info, pre
