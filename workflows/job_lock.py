"""A per-job claim file, so that two drivers on one campaign folder never run the same job.

``claim(job)`` creates ``job/claim.json`` atomically (O_CREAT | O_EXCL) with the host, the pid
of the claiming process and a heartbeat time; it fails when a live claim exists. A claim is
stale, and is taken over, when its process is gone (same host: the pid no longer exists) or
its heartbeat is older than ``STALE_AFTER`` (another host: a driver that died there cannot say
so). The holder refreshes the heartbeat while the job runs and removes the claim at the end.
"""
from __future__ import annotations

import json
import os
import socket
import time
from pathlib import Path

CLAIM = "claim.json"
STALE_AFTER = 600.0      # s without a heartbeat before another host's claim counts as dead
HEARTBEAT = 30.0         # s between heartbeats of a running job


def _host() -> str:
    return socket.gethostname()


def read_claim(job: Path) -> dict | None:
    try:
        return json.loads((Path(job) / CLAIM).read_text())
    except (OSError, ValueError):
        return None


def _alive(pid) -> bool:
    """A process of this host that exists and is not a zombie."""
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except (PermissionError, ValueError, TypeError):
        return True
    try:
        stat = Path(f"/proc/{int(pid)}/stat").read_text()
        return stat.rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return True


def is_stale(claim: dict, now: float | None = None) -> bool:
    """A claim whose holder is gone: on this host, neither the claiming process nor the job's
    process it started is alive; on another, no heartbeat for ``STALE_AFTER``."""
    now = time.time() if now is None else now
    if claim.get("host") == _host():
        return not any(_alive(claim[k]) for k in ("pid", "worker_pid") if claim.get(k))
    return now - float(claim.get("heartbeat", 0.0)) > STALE_AFTER


def claim(job: Path) -> dict | None:
    """Take the job; returns the claim, or None when a live claim of another process holds it."""
    path = Path(job) / CLAIM
    mine = {"host": _host(), "pid": os.getpid(), "start": time.time(), "heartbeat": time.time()}
    for _ in range(2):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            held = read_claim(job)
            if held is not None and not is_stale(held):
                return None
            # stale (or unreadable: half-written by a process killed mid-write): take it over
            try:
                path.unlink()
            except FileNotFoundError:
                pass
            continue
        with os.fdopen(fd, "w") as fh:
            json.dump(mine, fh)
        return mine
    return None


def heartbeat(job: Path, **extra) -> None:
    """Refresh the heartbeat (and record e.g. the child pid running the job)."""
    held = read_claim(job)
    if held is None or held.get("pid") != os.getpid() or held.get("host") != _host():
        return
    held.update(extra, heartbeat=time.time())
    tmp = Path(job) / f".{CLAIM}.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(held))
    os.replace(tmp, Path(job) / CLAIM)


def release(job: Path) -> None:
    held = read_claim(job)
    if held is not None and held.get("pid") == os.getpid() and held.get("host") == _host():
        (Path(job) / CLAIM).unlink(missing_ok=True)
