"""Stopping a child process together with everything it started (`lvd ui`'s MLflow server, `lvd
bench repro`'s quick start): the child runs as the leader of its own session
(`subprocess.Popen(..., start_new_session=True)`), and its whole process group is ended."""

from __future__ import annotations

import os
import signal
import subprocess
import time


def stop_group(proc: subprocess.Popen, grace: float = 10.0) -> None:
    """Ends the process group that `proc` leads: SIGTERM, then SIGKILL after `grace` seconds."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return  # the whole group is gone already
        try:
            proc.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            continue
        # The leader is gone; its workers (the job consumers, a stage's processes) may not be:
        # give them the grace too.
        deadline = time.monotonic() + grace
        while time.monotonic() < deadline:
            try:
                os.killpg(proc.pid, 0)
            except ProcessLookupError:
                return
            time.sleep(0.1)
