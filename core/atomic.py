"""Atomic file writing: a temporary file beside the target, then a rename over it.

A reader sees either the old file or the complete new one, never a partial write; a failed write leaves
no temporary file behind.
"""

from __future__ import annotations

import json
import os
import uuid
from collections.abc import Callable
from typing import Any

from .errors import ProcAgeError

TMP_SUFFIX = ".tmp"
"""Ending of the temporary files (``.<name>.<random>.tmp`` beside the target)."""


def _fsync_folder(folder: str) -> None:
    """Flush the folder's entry of a renamed file to disk (where the platform can open folders)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_atomic(path: str, writer: Callable[[Any], None], *, fsync: bool = False,
                 error: type[ProcAgeError] = ProcAgeError) -> None:
    """Run ``writer(file)`` on a new binary temporary file beside ``path``, then rename it over ``path``.

    ``fsync`` flushes the data to disk before the rename. Raises ``error`` naming the path when the file
    cannot be written (an OSError); any other exception from ``writer`` propagates. The temporary file is
    removed on every failure."""
    folder = os.path.dirname(os.path.abspath(path))
    tmp = os.path.join(folder, f".{os.path.basename(path)}.{uuid.uuid4().hex[:12]}{TMP_SUFFIX}")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o644)
        with os.fdopen(fd, "wb") as fh:
            writer(fh)
            if fsync:
                fh.flush()
                os.fsync(fh.fileno())
        os.replace(tmp, path)
        if fsync:
            _fsync_folder(folder)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise error(f"cannot write {path}: {exc.strerror or exc}") from None
        raise


def write_json_atomic(path: str, doc: Any, *, indent: int | None = 1, fsync: bool = False,
                      error: type[ProcAgeError] = ProcAgeError) -> None:
    """Write ``doc`` as UTF-8 JSON to ``path`` atomically (:func:`write_atomic`), creating its folder.

    Raises ``error`` naming the path when it cannot be written."""
    try:
        data = json.dumps(doc, indent=indent, allow_nan=False).encode("utf-8")
    except ValueError as exc:  # NaN or infinity: not JSON, and never a result
        raise error(f"cannot write {path}: a value is not finite ({exc})") from None
    try:
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    except OSError as exc:
        raise error(f"cannot write {path}: {exc.strerror or exc}") from None
    write_atomic(path, lambda fh: fh.write(data), fsync=fsync, error=error)
