"""A process pool's workers end when the process that started them is killed alone
(``convnav.executors._watch_parent``), instead of waiting idle, each holding its memory."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

# the parent: two workers, each asleep in a 60 s unit
PARENT = """
import time
from convnav.executors import map_units
for _ in map_units(time.sleep, [60.0, 60.0], jobs=2):
    pass
"""


def _stat(pid: int) -> tuple[str, int] | None:
    """(state, parent pid) of a process from /proc, None when it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return fields[0], int(fields[1])


def _workers(parent: int) -> list[int]:
    """The pool workers among ``parent``'s children (multiprocessing's spawn_main)."""
    out = []
    for name in os.listdir("/proc"):
        if name.isdigit() and (_stat(int(name)) or ("", 0))[1] == parent:
            try:
                with open(f"/proc/{name}/cmdline", "rb") as f:
                    if b"spawn_main" in f.read():
                        out.append(int(name))
            except OSError:
                continue
    return out


def _alive(pid: int) -> bool:
    st = _stat(pid)
    return st is not None and st[0] not in ("Z", "X")  # a zombie has ended


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_pool_workers_end_when_their_parent_is_killed() -> None:
    parent = subprocess.Popen([sys.executable, "-c", PARENT])
    workers: list[int] = []
    try:
        until = time.monotonic() + 60.0
        while len(workers) < 2 and time.monotonic() < until:
            time.sleep(0.2)
            workers = _workers(parent.pid)
        assert len(workers) == 2, "the pool did not start its two workers"
        time.sleep(2.0)  # both are asleep in their unit, their watch started
        assert all(_alive(w) for w in workers)
        parent.kill()
        parent.wait()
        until = time.monotonic() + 20.0  # their units would sleep 60 s
        while any(_alive(w) for w in workers) and time.monotonic() < until:
            time.sleep(0.2)
        assert not any(_alive(w) for w in workers), "a worker outlived its parent"
    finally:
        parent.kill()
        for w in workers:  # a failure leaves none behind
            if _alive(w):
                os.kill(w, 9)
