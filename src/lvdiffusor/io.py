"""Atomic writes: a temp file beside the target, then a rename, so nothing half-written lands.

An OSError while writing (a full disk, a permission) leaves with the target's name, never the
temp file's: the temp file is gone by then, and the target is what the user asked for.

What is written is the file a path names, never the name itself: a symlink's target is written
(the link stays a link), and a target that exists and is not a regular file (a character device
such as /dev/null, a FIFO, a terminal, /dev/stdout) is opened and written in place, since a
rename would put a regular file where the device node or the link was. "-" (STDOUT) is
standard output: the block writes a temp file, which is copied to the already open stdout once
the block succeeds, so a failure sends nothing and `>> log` keeps what the log held.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import stat
import sys
import tempfile
import textwrap
from pathlib import Path
from typing import Any, Iterable, Iterator


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


# Errors of writing a file; one that names no file is about the file being written.
_WRITE_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EACCES, errno.EPERM, errno.EIO}


def _naming_target(err: OSError, tmp: Path | None, target: Path) -> OSError:
    """Returns `err` naming `target` where it names the temp file (or a file in a temp folder)."""
    name = err.filename
    if err.errno is None:
        return err
    if name is None:
        if err.errno not in _WRITE_ERRNOS:
            return err
        name = target
    elif Path(name).name.startswith(f".{target.name}."):  # the temp file or folder itself
        name = target
    elif tmp is not None and Path(name).is_relative_to(tmp):
        name = target / Path(name).relative_to(tmp)
    else:
        return err  # about another file (an input, say): it names that one already
    return OSError(err.errno, os.strerror(err.errno), str(name))


STDOUT = "-"  # the path that means standard output (the commands' `--output -`)

# Links followed before a chain counts as a loop (the kernel's own limit).
_MAX_LINKS = 40


def is_stdout(path: str | Path | None) -> bool:
    """Returns whether `path` is "-", standard output."""
    return path is not None and str(path) == STDOUT


def _names_descriptor(path: Path) -> bool:
    """Returns whether `path` is an open descriptor's entry (/proc/PID/fd/N, /dev/fd/N), which
    names whatever the descriptor holds (a pipe, a terminal, a shell's redirection) in place."""
    parts = path.parts
    return (len(parts) > 3 and parts[1] == "proc" and "fd" in parts[2:]) or (len(parts) > 3 and parts[1:3] == ("dev", "fd"))


def _link_target(path: Path) -> Path | None:
    """Returns the file a symlink finally names (which need not exist yet), or None where the
    chain goes through an open descriptor's entry (/dev/stdout -> /proc/self/fd/1): such a link
    is written through, in place, since its target is no file that a rename could replace."""
    p = Path(os.path.abspath(path))
    for _ in range(_MAX_LINKS):
        if _names_descriptor(p):
            return None
        if not p.is_symlink():
            return p
        link = Path(os.readlink(p))
        p = link if link.is_absolute() else p.parent / link
        p = Path(os.path.realpath(p.parent)) / p.name if p.name not in ("", ".", "..") else Path(os.path.realpath(p))
    raise OSError(errno.ELOOP, os.strerror(errno.ELOOP), str(path))


def _in_place(path: Path) -> bool:
    """Returns whether `path` exists and is neither a regular file nor a folder."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return False
    return not (stat.S_ISREG(mode) or stat.S_ISDIR(mode))


def write_target(path: str | Path) -> tuple[Path, bool]:
    """Returns (the file that writing `path` writes, whether it is written in place).

    A symlink gives its final target; a device, FIFO, socket or descriptor entry is written in
    place; a regular file (or a new one) is replaced by a rename.
    """
    path = Path(path)
    target = _link_target(path) if path.is_symlink() else path
    if target is None:
        return path, True
    return target, _in_place(target)


def same_file(a: str | Path, b: str | Path) -> bool:
    """Returns whether `a` and `b` name one file (through links, `..` or another spelling).

    For refusing `--output` equal to an input before any work: the atomic rename would put the
    output where the input was, and a device read and written at once gives neither.
    """
    if is_stdout(a) or is_stdout(b):
        return False
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist (yet): compare what they resolve to
        return os.path.realpath(a) == os.path.realpath(b)


def _copy_to_stdout(tmp: Path) -> None:
    sys.stdout.flush()
    out = getattr(sys.stdout, "buffer", None)
    with open(tmp, "rb") as f:
        if out is None:  # a text-only stream (a test's capture): what was written is text
            sys.stdout.write(f.read().decode("utf-8"))
        else:
            shutil.copyfileobj(f, out)
            out.flush()


@contextlib.contextmanager
def atomic_path(path: str | Path, suffix: str | None = None) -> Iterator[Path]:
    """Yields a temporary path beside `path`; renames it onto `path` if the block succeeds.

    For a symlink the temp file lies beside, and is renamed onto, the link's target. A target
    that is not a regular file (a device, a FIFO, /dev/stdout) is yielded itself, to be opened
    and written in place. "-" yields a temp file copied to standard output on success.
    """
    if is_stdout(path):
        tmp_path = None
        try:
            fd, tmp = tempfile.mkstemp(prefix=f".{STDOUT}.", suffix=suffix or "")
            os.close(fd)
            tmp_path = Path(tmp)
            yield tmp_path
            _copy_to_stdout(tmp_path)
        except OSError as err:
            raise _naming_target(err, tmp_path, Path("<stdout>")) from None
        finally:
            if tmp_path is not None and tmp_path.exists():
                tmp_path.unlink()
        return
    path = Path(path)
    try:
        target, in_place = write_target(path)
    except OSError as err:
        raise _naming_target(err, None, path) from None
    if in_place:
        try:
            yield target
        except OSError as err:
            raise _naming_target(err, None, target) from None
        return
    path = target
    tmp_path = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix or path.suffix, dir=path.parent)
        os.close(fd)
        tmp_path = Path(tmp)
        # mkstemp makes the file 0600; give it the mode a plain open() would (0666 less the umask).
        os.chmod(tmp_path, 0o666 & ~_umask())
        yield tmp_path
        os.replace(tmp_path, path)
    except OSError as err:
        raise _naming_target(err, tmp_path, path) from None
    finally:
        if tmp_path is not None and tmp_path.exists():
            tmp_path.unlink()


def write_bytes(path: str | Path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_text(path: str | Path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def _dumps(obj: Any) -> str:
    return json.dumps(obj, indent=2, sort_keys=True, allow_nan=False)


def write_json(path: str | Path, obj: Any) -> None:
    write_text(path, _dumps(obj) + "\n")


def write_json_items(path: str | Path, key: str, items: Iterable[Any]) -> None:
    """Writes `{key: [items...]}` byte for byte as write_json would, holding one item at a time."""
    with atomic_path(path) as tmp, tmp.open("w", encoding="utf-8") as f:
        f.write("{\n  " + json.dumps(key) + ": [")
        empty = True
        for item in items:
            f.write(("\n" if empty else ",\n") + textwrap.indent(_dumps(item), "    "))
            empty = False
        f.write("]\n}\n" if empty else "\n  ]\n}\n")


@contextlib.contextmanager
def atomic_dir(path: str | Path) -> Iterator[Path]:
    """Yields a temporary folder beside `path`; swaps it in for `path` if the block succeeds."""
    import shutil

    path = Path(path)
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
        os.chmod(tmp, 0o777 & ~_umask())
        yield tmp
        old = None
        if path.exists():
            old = path.with_name(f".{path.name}.old")
            if old.exists():
                shutil.rmtree(old)
            os.replace(path, old)
        os.replace(tmp, path)
        if old is not None:
            shutil.rmtree(old)
    except OSError as err:
        raise _naming_target(err, tmp, path) from None
    finally:
        if tmp is not None and tmp.exists():
            shutil.rmtree(tmp)
