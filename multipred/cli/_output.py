"""The output policy every command follows, checked before any work starts.

* An output path that is empty, lies inside a file, or is a folder where a file is wanted
  (or the reverse) is refused by the option's name.
* A command never writes over a file it did not make (a data set, another command's output,
  one of its own inputs) nor into a data folder; overwriting its own earlier output is allowed
  and said in one line.
* A folder written by a command carries the record of :mod:`multipred._record`; concurrent
  writers to one folder are refused (an exclusive, non-blocking ``flock``).
* A refused or failed command leaves no folder behind that it created and left empty.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from multipred._record import RECORD, read_record
from multipred.cli import CommandError

LOCK = ".multipred.lock"

#: the ``format`` in an .npz header -> the command whose output it is (None: nobody's output)
NPZ_OWNERS = {"multipred.Runtime": "export", "multipred.MultiPredNet": "demo",
              "multipred.Dataset": None}
#: the key that marks a JSON file as written by a command
JSON_MARK = "written_by"


def _npz_format(path: Path) -> str | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            if "__header__" not in z.files:
                return None
            return json.loads(str(z["__header__"][()])).get("format")
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile):
        return None


def file_owner(path: Path) -> str | None:
    """The command whose output the file ``path`` is, or ``None``."""
    path = Path(path)
    if path.suffix == ".npz":
        return NPZ_OWNERS.get(_npz_format(path))
    if path.suffix == ".json":
        try:
            mark = json.loads(path.read_text()).get(JSON_MARK, "")
        except (OSError, ValueError, AttributeError, UnicodeDecodeError):
            return None
        return mark.removeprefix("multipred ") if isinstance(mark, str) else None
    return None


def _describe(path: Path) -> str:
    if path.suffix == ".npz":
        kind = _npz_format(path)
        return "a data set" if kind == "multipred.Dataset" else \
            (f"a {kind!r} file" if kind else "an .npz file of unknown kind")
    return f"a {path.suffix or 'suffix-less'} file of another kind"


def is_data_folder(folder: Path) -> bool:
    """True when ``folder`` holds data sets (``<set>.npz`` Dataset files or ``.mat`` sets)."""
    from multipred.data.matlab import is_matlab_set

    folder = Path(folder)
    if not folder.is_dir():
        return False
    if any(_npz_format(p) == "multipred.Dataset" for p in folder.glob("*.npz")):
        return True
    return is_matlab_set(folder) or any(is_matlab_set(p) for p in folder.iterdir() if p.is_dir())


def _inside(a: Path, b: Path) -> bool:
    """``a`` is ``b`` or lies inside it."""
    return a == b or b in a.parents


def _usable(path, option: str) -> Path:
    if path is None or not str(path).strip():
        raise CommandError(f"{option} is empty; give a path")
    p = Path(str(path)).expanduser()
    for parent in p.absolute().parents:
        if parent.exists() and not parent.is_dir():
            raise CommandError(f"{option} {p}: {parent} is a file, not a folder")
    home = next(q for q in [p.absolute(), *p.absolute().parents] if q.exists()) \
        if not p.exists() or p.is_dir() else p.absolute().parent
    if home.is_dir():
        try:  # a probe file, removed at once: refuse now what would fail after the work
            fd, probe = tempfile.mkstemp(prefix=".multipred-probe.", dir=home)
            os.close(fd)
            os.unlink(probe)
        except OSError as exc:
            raise CommandError(f"{option} {p}: cannot write into {home} "
                               f"({exc.strerror or exc})") from None
    return p


def check_file_output(path, *, option: str = "--out", command: str, inputs=(),
                      suffix: str | None = None) -> Path:
    """Check an output file before any work; return the path that will be written.

    ``suffix`` is appended when the path has none other (as :func:`multipred._io.save_npz`
    does). An existing file is overwritten only if ``command`` wrote it (said in one line).
    """
    p = _usable(path, option)
    if p.is_dir():
        raise CommandError(f"{option} {p} is a folder; give a file name")
    if suffix and p.suffix != suffix:
        p = p.with_name(p.name + suffix)
    full = p.resolve()
    for src in inputs:
        if src is not None and full == Path(src).resolve():
            raise CommandError(f"{option} {p} is one of this command's inputs; choose another "
                               "path")
    if p.is_dir():
        raise CommandError(f"{option} {p} is a folder; give a file name")
    if is_data_folder(p.parent):
        raise CommandError(f"{option} {p} lies in the data folder {p.parent}; write outputs "
                           "elsewhere")
    rec = read_record(p.parent) if p.parent.is_dir() else None
    if rec is not None and p.name in rec["files"]:
        raise CommandError(f"{option} {p} was written by 'multipred {rec['command']}' "
                           f"(listed in {p.parent / RECORD}); choose another path")
    if p.exists():
        if file_owner(p) != command:
            raise CommandError(f"{option} {p} exists and is {_describe(p)}, not an output of "
                               f"'multipred {command}'; choose another path")
        print(f"overwriting {p} (an earlier output of 'multipred {command}')")
    return p


def check_folder_output(path, *, option: str = "--out", command: str, inputs=(),
                        model: str | None = None, data_output: bool = False,
                        owned=lambda folder, record: False) -> Path:
    """Check an output folder before any work; return it.

    The folder may be new, empty, or an earlier output of ``command`` (of the same ``model``
    kind, when given) as its record says; ``owned(folder, record)`` may accept more (a folder
    without a record written by an older multipred, or another command's output that this
    command extends). ``data_output``: the command writes data sets (``multipred simulate``).
    """
    p = _usable(path, option)
    full = p.resolve()
    for src in inputs:
        if src is None:
            continue
        s = Path(src).resolve()
        if _inside(full, s) or _inside(s, full):
            raise CommandError(f"{option} {p} is, holds or lies inside this command's input "
                               f"{src}; choose another folder")
    if p.exists() and not p.is_dir():
        raise CommandError(f"{option} {p} exists and is a file, not a folder")
    if not p.is_dir() or not any(p.iterdir()):
        return p
    rec = read_record(p)
    if rec is not None and owned(p, rec):
        pass
    elif rec is not None:
        if rec["command"] != command:
            raise CommandError(f"{option} {p} holds the output of 'multipred {rec['command']}'; "
                               f"choose another folder")
        if model is not None and rec.get("model") != model:
            raise CommandError(f"{option} {p} holds a {rec.get('model')!r} model; train "
                               f"{model!r} into another folder")
    elif is_data_folder(p):
        raise CommandError(f"{option} {p} is a data folder" + (
            " without a record of 'multipred simulate' (its sets are kept); choose a new folder"
            if data_output else "; write outputs elsewhere"))
    elif not owned(p, None):
        raise CommandError(f"{option} {p} holds files that 'multipred {command}' did not "
                           "write; choose a new or empty folder")
    print(f"writing into {p} over an earlier output of 'multipred {command}'")
    return p


@contextlib.contextmanager
def writing(folder, *, option: str = "--out", lock: bool = True):
    """Work that writes ``folder``: hold its lock, and on failure remove what was created empty.

    A second command writing into the same folder at the same time is refused in one line.
    """
    folder = Path(folder)
    new = [q for q in [folder, *folder.absolute().parents] if not q.exists()]
    had_lock = (folder / LOCK).exists()
    fh = None
    try:
        if lock:
            folder.mkdir(parents=True, exist_ok=True)
            fh = _lock(folder, option)
        yield folder
    except BaseException:
        if fh is not None:
            fh.close()
            fh = None
            if not had_lock:
                with contextlib.suppress(OSError):
                    (folder / LOCK).unlink()
        _remove_empty(new)
        raise
    finally:
        if fh is not None:
            fh.close()


def _lock(folder: Path, option: str):
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: no lock
        return None
    fh = open(folder / LOCK, "a+")  # noqa: SIM115 - held for the command's lifetime
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        raise CommandError(f"{option} {folder}: another multipred command is writing into this "
                           "folder now; wait for it to finish or choose another folder") from None
    return fh


def _remove_empty(created: list[Path]) -> None:
    """Remove the folders in ``created`` (deepest first) that hold nothing but empty folders."""
    for q in created:  # deepest first
        if q.is_dir() and not any(f.is_file() or f.is_symlink() for f in q.rglob("*")):
            shutil.rmtree(q, ignore_errors=True)
