"""Build hook: record the commit of the code being built in ``multipred/_build_info.json``.

Everything else about the package is declared in ``setup.cfg``. An installed copy cannot ask
git which commit it is (there is no checkout next to it), so the commit is written into the
package when it is built: from git when building from a checkout, or carried over from an
sdist that recorded it.
"""

import json
import subprocess
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py
from setuptools.command.sdist import sdist

HERE = Path(__file__).resolve().parent
INFO = Path("multipred") / "_build_info.json"


def _version() -> str:
    text = (HERE / "multipred" / "_version.py").read_text()
    return text.split('__version__ = "', 1)[1].split('"', 1)[0]


def _commit() -> str | None:
    """HEAD of the checkout being built (with -dirty), or the one an unpacked sdist recorded."""
    try:
        head = subprocess.run(["git", "-C", str(HERE), "rev-parse", "HEAD"], check=False,
                              capture_output=True, text=True, timeout=10)
        if head.returncode == 0 and (HERE / "setup.cfg").is_file():
            top = subprocess.run(["git", "-C", str(HERE), "rev-parse", "--show-toplevel"],
                                 check=False, capture_output=True, text=True, timeout=10)
            if Path(top.stdout.strip()).resolve() == HERE:
                dirty = subprocess.run(["git", "-C", str(HERE), "status", "--porcelain",
                                        "--untracked-files=no"], check=False,
                                       capture_output=True, text=True, timeout=10).stdout.strip()
                return head.stdout.strip() + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    recorded = HERE / INFO
    if recorded.is_file():
        return json.loads(recorded.read_text()).get("commit")
    return None


def _write(folder: Path) -> None:
    path = folder / INFO
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"version": _version(), "commit": _commit()}) + "\n")


class BuildPy(build_py):
    def run(self):
        super().run()
        if not self.editable_mode:  # an editable install asks its checkout's git directly
            _write(Path(self.build_lib))


class SDist(sdist):
    def make_release_tree(self, base_dir, files):
        super().make_release_tree(base_dir, files)
        _write(Path(base_dir))


setup(cmdclass={"build_py": BuildPy, "sdist": SDist})
