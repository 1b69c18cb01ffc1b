"""The `lvd` command line. Each sub-command is a module of lvdiffusor.commands with
NAME, HELP, add_arguments(parser) and run(args) -> exit code; errors a user can cause
(LvdError) become one line on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys
from typing import Sequence

from lvdiffusor import __version__, commands
from lvdiffusor.errors import LvdError
from lvdiffusor.workers import freeze_at_exit


def _command_modules():
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if not info.name.startswith("_"):
            yield importlib.import_module(f"lvdiffusor.commands.{info.name}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="lvd", description="LVDiffusor pipeline tools")
    parser.add_argument("--version", action="version", version=f"lvd {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in _command_modules():
        p = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if argv is None:  # the `lvd` process itself, not a call from Python
        freeze_at_exit()
    try:
        return int(args._run(args) or 0)
    except LvdError as err:
        print(f"lvd {args.command}: error: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # a full disk, a permission, a broken pipe
        if isinstance(err, BrokenPipeError):  # `lvd ... | head`: the reader left; say nothing more
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return 0
        print(f"lvd {args.command}: error: {err.strerror or err}: {err.filename or ''}".rstrip(": "), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"lvd {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
