import subprocess
import sys

import pytest

from multipred.cli import main


def run_cli(*args):
    """Run the CLI in a subprocess, as a user would; returns (code, stdout, stderr)."""
    p = subprocess.run([sys.executable, "-m", "multipred.cli", *args], check=False,
                       capture_output=True,
                       text=True, timeout=300)
    return p.returncode, p.stdout, p.stderr


def test_help_lists_every_command():
    code, out, _ = run_cli("--help")
    assert code == 0
    for cmd in ("demo", "simulate", "train", "evaluate", "reproduce"):
        assert cmd in out


@pytest.mark.parametrize("cmd", ["reproduce", "train", "evaluate", "simulate"])
def test_each_command_explains_its_options(cmd, capsys):
    with pytest.raises(SystemExit) as e:
        main([cmd, "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert out.count("--") >= 3


@pytest.mark.parametrize("args, needle", [
    (["reproduce", "--suite", "moon"], "invalid choice: 'moon'"),
    (["reproduce", "--models", "bert"], "invalid choice: 'bert'"),
    (["train", "--model", "bert", "--data", "x", "--out", "y"], "invalid choice: 'bert'"),
    (["reproduce", "--scale", "3"], "--scale must be in (0, 1]"),
    (["reproduce", "--data", "/no/such/folder", "--out", "OUTDIR"], "no such folder"),
    (["train", "--model", "multipred", "--data", "/no/such.npz", "--out", "OUTDIR"],
     "no such data file or folder"),
    (["evaluate", "--model-dir", "MODELDIR", "--data", "MODELDIR"], "not a trained-model folder"),
])
def test_bad_arguments_give_a_message_not_a_traceback(args, needle, tmp_path):
    args = [a.replace("OUTDIR", str(tmp_path / "o")).replace("MODELDIR", str(tmp_path))
            for a in args]
    code, _, err = run_cli(*args)
    assert code == 2
    assert needle in err
    assert "Traceback" not in err


def test_no_command_prints_help(capsys):
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out


def test_reproduce_records_its_command_line(monkeypatch, tmp_path):
    from multipred.experiments import runner

    seen = {}
    monkeypatch.setattr(runner, "reproduce", lambda *a, **k: seen.update(k))
    out = tmp_path / "a b"
    assert main(["reproduce", "--profile", "quick", "--out", str(out), "--quiet"]) == 0
    assert seen["command"] == f"multipred reproduce --profile quick --out '{out}' --quiet"


def test_every_command_lives_in_the_cli_package_and_nothing_below_imports_it():
    """The CLI is the top layer: its commands are ``multipred/cli/<name>.py`` (dashes become
    underscores) and no module of
    the library or the simulator imports ``multipred.cli``."""
    import ast
    from pathlib import Path

    from multipred.cli import COMMANDS

    root = Path(__file__).resolve().parents[1]
    for name, module in COMMANDS.items():
        stem = name.replace("-", "_")  # a command "import-bag" lives in import_bag.py
        assert module == f"multipred.cli.{stem}", (name, module)
        assert (root / "multipred" / "cli" / f"{stem}.py").is_file(), name
    offenders = []
    sources = [*(root / "multipred").rglob("*.py"), *(root / "simulation").rglob("*.py")]
    for path in sources:
        if "cli" in path.relative_to(root).parts[:2]:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            if any(n == "multipred.cli" or n.startswith("multipred.cli.") for n in names):
                offenders.append(str(path.relative_to(root)))
    assert offenders == []
