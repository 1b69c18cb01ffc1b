"""Importing a module whose C code prints on stderr at import (pybullet's "pybullet build time:
line"), so that a command's error stays the one line on stderr."""

from __future__ import annotations


def import_quietly(module: str) -> None:
    """Imports `module` with the line pybullet's C code prints on stderr at import ("pybullet
    build time: ...") dropped: it would be a second line beside the one of an error."""
    import importlib
    import os
    import sys
    import tempfile

    if module in sys.modules:
        return
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as caught:
        os.dup2(caught.fileno(), 2)
        try:
            importlib.import_module(module)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            caught.seek(0)
            rest = [line for line in caught.read().decode("utf-8", "replace").splitlines(keepends=True)
                    if not line.startswith("pybullet build time:")]
            sys.stderr.write("".join(rest))
