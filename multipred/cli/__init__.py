"""The ``multipred`` command line: ``multipred <command> [options]``.

Every command lives in its own module of this package (``multipred/cli/<command>.py``), a thin
layer over the library; nothing outside this package imports it. Each module offers ``HELP``
(one line), ``DESCRIPTION``, ``add_arguments(parser)`` and ``run(args) -> int``. Modules are imported only when their command
runs (or when ``--help`` is asked for), so a missing optional dependency only affects the command
that needs it. Expected errors (bad paths, bad arguments, missing extras) are printed as one clear
line and give exit status 2; a traceback means a bug. What a command writes follows one policy,
checked before any work (``_output.py``); option values shared by several commands are checked
in ``_options.py``.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

#: command name -> module implementing it
COMMANDS: dict[str, str] = {
    "demo": "multipred.cli.demo",
    "simulate": "multipred.cli.simulate",
    "train": "multipred.cli.train",
    "evaluate": "multipred.cli.evaluate",
    "reproduce": "multipred.cli.reproduce",
    "combine": "multipred.cli.combine",
    "export": "multipred.cli.export",
    "localise": "multipred.cli.localise",
    "import-bag": "multipred.cli.import_bag",
    "slam": "multipred.cli.slam",
}


class CommandError(Exception):
    """An expected failure of a command: printed without a traceback, exit status 2."""


def _load(name: str):
    return importlib.import_module(COMMANDS[name])


def build_parser() -> argparse.ArgumentParser:
    from multipred._version import version_string

    parser = argparse.ArgumentParser(
        prog="multipred",
        description="Multimodal predictive-coding place recognition: simulate WhiskEye data, "
                    "train MultiPredNet and its baselines, and reproduce the paper's analyses.")
    parser.add_argument("--version", action="version", version=version_string())
    parser.add_argument("-v", "--verbose", action="store_true", help="log at DEBUG level")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            mod = _load(name)
        except ImportError as exc:  # command unavailable: still listed, explains itself
            p = sub.add_parser(name, help=f"(unavailable: {exc})")
            p.set_defaults(_unavailable=str(exc))
            continue
        p = sub.add_parser(name, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP),
                           formatter_class=argparse.ArgumentDefaultsHelpFormatter)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``multipred`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    args._argv = list(sys.argv[1:] if argv is None else argv)  # for the report's provenance
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s")
    if args.command is None:
        parser.print_help()
        return 2
    if getattr(args, "_unavailable", None):
        print(f"multipred {args.command}: {args._unavailable}", file=sys.stderr)
        return 2
    try:
        return int(args._run(args) or 0)
    except (CommandError, ValueError, OSError, ImportError) as exc:  # a user's error
        print(f"multipred {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"multipred {args.command}: interrupted", file=sys.stderr)
        return 130


