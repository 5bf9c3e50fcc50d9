"""One writer per cache folder: a lock file holding the owner's process id and host.

A second process that opens a locked folder gets a :class:`~core.errors.CacheError` naming the owner, so
two runs never reset each other's frames. A lock whose owner is gone (killed, crashed) is stale and is
broken by the next opener; locks of this process are released when it exits. A folder where no lock can
be written (read-only) is opened without one: its frames can still be read.
"""

from __future__ import annotations

import atexit
import json
import os
import socket

from .errors import CacheError

LOCK = ".procage.lock"
"""Name of the lock file inside a cache folder."""

_HELD: set[str] = set()


def process_alive(pid: int) -> bool:
    """True when a process with id ``pid`` runs on this machine."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    except OSError:
        return False
    return True


def _owner(path: str) -> dict | None:
    try:
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def acquire(folder: str) -> bool:
    """Take the lock of ``folder`` for this process (again, if it holds it already); True when held, False
    when the folder cannot hold a lock file. Raises CacheError when another live process holds it."""
    path = os.path.join(folder, LOCK)
    me = {"pid": os.getpid(), "host": socket.gethostname()}
    for _ in range(3):
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            owner = _owner(path)
            if owner is not None and owner.get("pid") == me["pid"] and owner.get("host") == me["host"]:
                _HELD.add(path)
                return True
            if owner is not None and owner.get("host") == me["host"] and isinstance(owner.get("pid"), int) \
                    and process_alive(owner["pid"]):
                raise CacheError(f"cache folder {folder} is in use by process {owner['pid']} (lock {path}); "
                                 "use another folder or wait for it to finish") from None
            try:  # stale: its owner is gone (or the file is unreadable)
                os.unlink(path)
            except FileNotFoundError:
                pass
            except OSError:
                return False
            continue
        except OSError:
            return False  # a read-only folder: no lock, frames can still be read
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(me, fh)
        _HELD.add(path)
        return True
    raise CacheError(f"cannot take the lock {path}: it keeps changing")


def release(folder: str) -> None:
    """Give the lock of ``folder`` back when this process holds it."""
    path = os.path.join(folder, LOCK)
    if path in _HELD:
        _HELD.discard(path)
        owner = _owner(path)
        if owner is not None and owner.get("pid") == os.getpid():
            try:
                os.unlink(path)
            except OSError:
                pass


@atexit.register
def _release_all() -> None:
    for path in list(_HELD):
        release(os.path.dirname(path))
