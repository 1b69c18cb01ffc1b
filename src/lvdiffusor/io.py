"""Atomic writes: a temp file beside the target, then a rename, so nothing half-written lands.

An OSError while writing (a full disk, a permission) leaves with the target's name, never the
temp file's: the temp file is gone by then, and the target is what the user asked for.

What is written is the file a path names, never the name itself: a symlink's target is written
(the link stays a link), and a target that exists and is not a regular file (a character device
such as /dev/null, a FIFO, a terminal, /dev/stdout) is opened and written in place, since a
rename would put a regular file where the device node or the link was. "-" (STDOUT) is
standard output: the block writes a temp file, which is copied to the already open stdout once
the block succeeds, so a failure sends nothing and `>> log` keeps what the log held.

A temp file or folder is named `.<target name>.<pid>-<host>.<random><suffix>`, beside the target,
so that the write of a process killed outright (SIGKILL, a crash) leaves a temp whose owner can be
told: the next write of the same target removes the temps of its dead owners (a live writer's are
left alone), and `atomic_dir` refuses to write a folder that another live writer is writing.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import json
import os
import re
import shutil
import stat
import sys
import tempfile
import textwrap
import threading
import time
from pathlib import Path
from typing import Any, Iterable, Iterator

from lvdiffusor.errors import LvdError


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


_FILE_KINDS = ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISDIR, "a directory"), (stat.S_ISCHR, "a character device"),
               (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def file_kind(mode: int) -> str:
    """Returns what a file of stat mode `mode` that is no regular file is ("a FIFO", "a directory", ...)."""
    return next((name for test, name in _FILE_KINDS if test(mode)), "a special file")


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
            _live_writers(Path(tempfile.gettempdir()) / STDOUT)
            fd, tmp = tempfile.mkstemp(prefix=f".{STDOUT}.{temp_tag()}.", suffix=suffix or "")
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
        _live_writers(path)  # the temps of killed writes of it go
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.{temp_tag()}.", suffix=suffix or path.suffix, dir=path.parent)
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


# --- the temps of dead writers -------------------------------------------------------------------

# The folders this process is writing (atomic_dir), for refusing a second writer of one, and the
# dot-names of the folders it has listed (_temp_names).
_WRITING: set[str] = set()
_LISTED: dict[str, list[str]] = {}
_WRITING_LOCK = threading.Lock()


def temp_tag(pid: int | None = None) -> str:
    """Returns the owner part of a temp's name, `<pid>-<host>` (the host as 8 hex digits): a temp
    of another machine (a shared filesystem) is never judged by the pids of this one."""
    return f"{os.getpid() if pid is None else pid}-{_host_tag()}"


@functools.cache
def _host_tag() -> str:
    import hashlib
    import socket

    return hashlib.sha1(socket.gethostname().encode("utf-8", "replace")).hexdigest()[:8]


# tempfile's random part: 8 characters of its alphabet.
_RANDOM = r"[a-z0-9_]{8}"
# A temp whose name holds no owner (written before the pid was in the name) is judged by its age.
STALE_AGE = 3600.0
# A process that started this long after a temp was last changed is not its writer (the slack
# covers a clock set forward since; a pid taken again so soon leaves the temp, which is harmless).
_CLOCK_SLACK = 600.0


def _process_start(pid: int) -> float | None:
    """Returns when process `pid` started (seconds since the epoch, to about a second), None
    where it is gone, a zombie, or /proc cannot say."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
        if fields[0] in ("Z", "X"):
            return None
        boot = next(float(line.split()[1]) for line in Path("/proc/stat").read_text().splitlines() if line.startswith("btime "))
        return boot + int(fields[19]) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, StopIteration):
        return None


def _owner_alive(pid: int, written: float) -> bool:
    """Returns whether process `pid` may still be writing a temp last changed at `written`: it
    lives (not a zombie) and started before that (a later process of the same pid is another,
    this one too: a temp of its pid older than itself is a dead process's)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process: alive
        pass
    except OverflowError:
        return False
    if not Path("/proc/self/stat").exists():
        return True  # no /proc: alive is all that can be said
    started = _process_start(pid)
    return started is not None and started <= written + _CLOCK_SLACK


def _remove(path: Path) -> None:
    try:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink(missing_ok=True)
    except OSError:
        pass  # not ours to fight over: the write goes on


def _temp_names(path: Path, fresh: bool) -> list[str]:
    """Returns the names in `path`'s folder that begin as a temp of `path` does (`.<name>.`).

    `fresh` lists the folder now; otherwise the folder's dot-names are listed once per process,
    and later writes of other files in it look in that list (a folder of 10,000 cache entries is
    read once, not once per entry): the temps of a killed process were there before this one."""
    prefix = f".{path.name}."
    folder = str(path.parent)
    with _WRITING_LOCK:
        names = None if fresh else _LISTED.get(folder)
        if names is None:
            try:
                with os.scandir(folder) as entries:
                    names = [e.name for e in entries if e.name.startswith(".")]
            except OSError:
                names = []
            if not fresh:
                _LISTED[folder] = names
        return [n for n in names if n.startswith(prefix)]


def _live_writers(path: Path, fresh: bool = False, restore: bool = False) -> list[int]:
    """Removes the temps beside `path` of writes of it whose process is gone; returns the pids of
    the live processes (other than this one) with a temp of it (judged on a `fresh` listing).

    A temp named with its owner's pid and this host's tag is stale when that process is gone (or
    the pid now names a process started after the temp was last written); one named without an
    owner (the names of earlier versions) when it was last changed over STALE_AGE ago. The
    `.old` folder of a swap killed between its two renames holds the previous folder: with
    `restore`, it is renamed back where the target is missing (else it is left to that target's
    own write); it is removed where the target exists.
    """
    owned = re.compile(rf"^\.{re.escape(path.name)}\.(\d+)-([0-9a-f]{{8}})\.{_RANDOM}")
    legacy = re.compile(rf"^\.{re.escape(path.name)}\.(?:{_RANDOM}(?:\.[^.]*)?|old)$")
    host = temp_tag().partition("-")[2]
    live: list[int] = []
    now = time.time()
    for name in _temp_names(path, fresh):
        stale = path.parent / name
        try:
            st = stale.lstat()
        except OSError:
            continue
        written = max(st.st_mtime, st.st_ctime)  # ctime: no writer can set it back
        m = owned.match(name)
        if m:
            if m.group(2) != host:
                continue  # another machine's
            pid = int(m.group(1))
            if _owner_alive(pid, written):
                if pid != os.getpid():
                    live.append(pid)
                continue
        elif not legacy.match(name) or now - written < STALE_AGE:
            continue
        if name.endswith(".old") and stale.is_dir() and not os.path.lexists(path):
            if restore:
                with contextlib.suppress(OSError):
                    os.replace(stale, path)  # the previous folder, whole, is the target again
            continue
        _remove(stale)
    return sorted(set(live))


class BusyError(LvdError):
    """Another live writer (process `pid`) is writing the folder `path`."""

    def __init__(self, path: Path, pid: int):
        who = "another write of this process" if pid == os.getpid() else "another process"
        super().__init__(f"{who} (pid {pid}) is writing {path}; wait for it to end or stop it")
        self.path, self.pid = path, pid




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
    """Yields a temporary folder beside `path`; swaps it in for `path` if the block succeeds.

    One writer at a time: while another live process (or another block of this one) writes
    `path`, this raises BusyError before anything is written; the temps of dead writers go.
    """
    path = Path(path)
    key = os.path.abspath(path)
    with _WRITING_LOCK:
        if key in _WRITING:
            raise BusyError(path, os.getpid())
        _WRITING.add(key)
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.{temp_tag()}.", dir=path.parent))
        # Looked for after making ours: of two writers starting at once, one sees the other.
        others = _live_writers(path, fresh=True, restore=True)
        if others:
            raise BusyError(path, others[0])
        os.chmod(tmp, 0o777 & ~_umask())
        yield tmp
        old = None
        if path.exists():
            old = tmp.with_name(f"{tmp.name}.old")  # this write's own: no other swap meets it
            os.replace(path, old)
        os.replace(tmp, path)
        if old is not None:
            shutil.rmtree(old)
    except OSError as err:
        raise _naming_target(err, tmp, path) from None
    finally:
        if tmp is not None and tmp.exists():
            shutil.rmtree(tmp)
        with _WRITING_LOCK:
            _WRITING.discard(key)
