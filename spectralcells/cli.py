"""Command line: ``spectralcells run | plot | analyze | sweep | bench``.

Each sub-command lives in the module that owns its idea and registers itself through
an ``add_parser(subparsers)`` function listed in ``COMMANDS``; this file only
dispatches and turns user errors into one-line messages with exit status 2.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from .scene import SceneError

# sub-command -> module providing add_parser(subparsers) that sets ``func``
COMMANDS = {
    "run": "spectralcells.runner",
    "plot": "spectralcells.plotting",
    "analyze": "spectralcells.analysis",
    "sweep": "spectralcells.sweep",
    "bench": "spectralcells.bench",
}


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, status 2, like every other user error
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The full parser, or (``only``) one with just that sub-command: ``spectralcells
    run`` then imports nothing of ``bench`` or ``sweep``, so a module being broken or
    missing a dependency only affects its own command."""
    parser = _Parser(prog="spectralcells",
                     description="Multi-phase-field simulations of cell monolayers.")
    from . import __version__
    parser.add_argument("--version", action="version", version=f"spectralcells {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, module in COMMANDS.items():
        if only is not None and name != only:
            continue
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name != module:   # a missing dependency of a present module is a bug
                raise
            continue
        if only is None and not hasattr(mod, "add_parser"):
            continue                 # a module that is not (yet) a command
        mod.add_parser(sub)
    return parser


def _command(argv) -> str | None:
    """The sub-command named on the command line, if it is a known one."""
    for a in argv:
        if not a.startswith("-"):
            return a if a in COMMANDS else None
    return None


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(_command(argv))
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except SceneError as exc:
        sys.stderr.write(f"spectralcells: error: {exc}\n")
        return 2
    except OSError as exc:   # the file system refused (a figure's folder, disk full)
        name = f" {exc.filename!r}" if exc.filename else ""
        sys.stderr.write(f"spectralcells: error: cannot write{name}: {exc.strerror or exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("spectralcells: interrupted\n")
        return 130
