"""The frame cache (thesis 7.2 "Usability"): every simulated frame's state on disk, so that any frame can
be revisited without re-simulating, and a restart resumes from the last good frame bit-identically.

A cache folder holds one file per frame plus ``manifest.json``::

    manifest.json        {"version", "param_hash", "n_points", "frames": {"<frame>": <crc32>}}
    frame_000012.state   128-byte header + the float32 layers of core.state.LAYERS (rain … growth)

Frame file header (little-endian): magic ``PAFRAME\\0``, format version (u32), layer count L (u32), frame
(i64), point count (i64), the CRC-32 of each layer (L × u32), the parameter hash (64 ASCII bytes), zero
padding, and a CRC-32 of the first 124 header bytes (u32). The payload is the raw (L, N) float32
array. The frame's checksum in the manifest is the CRC-32 of the L layer CRCs. The layer CRCs are
computed on worker threads (zlib releases the GIL) while the file is written or after it is read, so
writing and reading cost about what ``np.save``/``np.load`` do. A layer read with the same bits as in the frame
read before (its CRC first, then its values) is that frame's array, made read-only: neighbouring frames share the
layers a frame leaves as they were (support, and every layer no step of the scenario writes), in memory and for
whoever compares them.

Guarantees:

- Writes are atomic: the frame goes to a temporary file in the same folder, is optionally fsync'ed, and
  is renamed over the final name (``os.replace``); the manifest is then replaced the same way. A write
  killed at any point leaves the previous file (if any) intact; temporary files are never read.
- A frame is served only when its file exists, has the expected size, a valid header (magic, version,
  frame, point count, parameter hash, header CRC) and a payload whose CRC matches both the header and
  the manifest. Anything else is dropped from the cache and :meth:`FrameCache.read` returns None: the
  caller recomputes it from :meth:`FrameCache.last_good`.
- A manifest written for other parameters (another parameter hash, point count or format version)
  marks the whole cache outdated: :meth:`FrameCache.status` says why, no frame is served and writes
  are refused until :meth:`FrameCache.reset` clears it.
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import zlib
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import numpy as np

from . import cachelock
from .atomic import TMP_SUFFIX, write_atomic
from .cache_key import CACHE_VERSION
from .cache_key import file_digest as file_digest  # the cache's keys, imported from here too
from .cache_key import pipeline_hash as pipeline_hash
from .errors import CacheError
from .state import LAYERS, State

GENERATIONS = ".generations"
"""Subfolder of a cache folder keeping the frames of earlier parameters (see FrameCache.switch_generation)."""
KEEP_GENERATIONS = 3
"""How many earlier parameter sets keep their frames."""
MAGIC = b"PAFRAME\x00"
MANIFEST = "manifest.json"
HEADER_SIZE = 128
_FIELDS = struct.Struct(f"<8sIIqq{len(LAYERS)}I64s")  # magic, version, layers, frame, points, layer CRCs, hash
_PAD = HEADER_SIZE - 4 - _FIELDS.size
assert _PAD >= 0, "the layer CRCs no longer fit the 128-byte frame header"
_SUFFIX = ".state"
_TMP = TMP_SUFFIX
_THREADED_BYTES = 1 << 18  # layers at least this big get their CRCs on worker threads (2.5×10⁵ points: 1 MB)
_POOL: ThreadPoolExecutor | None = None


def _layer_crcs(views: list[memoryview]) -> list:
    """CRC-32 of each buffer, as ints, or as Futures computed on worker threads for big buffers."""
    if sum(v.nbytes for v in views) < _THREADED_BYTES:
        return [zlib.crc32(v) for v in views]
    global _POOL
    if _POOL is None:
        _POOL = ThreadPoolExecutor(max_workers=2, thread_name_prefix="procage-cache-crc")
    return [_POOL.submit(zlib.crc32, v) for v in views]


def _result(crcs: list) -> list[int]:
    """The ints of :func:`_layer_crcs`' result (waits for the worker threads)."""
    return [c.result() if isinstance(c, Future) else c for c in crcs]


def frame_checksum(layer_crcs: list[int]) -> int:
    """The manifest checksum of a frame: CRC-32 of its packed layer CRCs."""
    return zlib.crc32(struct.pack(f"<{len(layer_crcs)}I", *layer_crcs))


def frame_name(frame: int) -> str:
    """File name of a frame: ``frame_000012.state``."""
    return f"frame_{frame:06d}{_SUFFIX}"


class FrameCache:
    """One simulation's frames in one folder.

    Parameters
    ----------
    folder : path of the cache folder (created when missing)
    param_hash : the parameters' hash (see :func:`pipeline_hash`); ASCII, at most 64 characters
    n_points : N, the number of grid points of every cached state
    fsync : also fsync each frame file and the manifest before renaming them (slower, crash-proof
        against power loss, not only against a killed process)
    """

    def __init__(self, folder: str | os.PathLike, param_hash: str, n_points: int, fsync: bool = False) -> None:
        self.folder = os.path.abspath(os.fspath(folder))
        if not isinstance(param_hash, str) or not param_hash or len(param_hash) > 64 or not param_hash.isascii():
            raise CacheError(f"cache parameter hash must be 1-64 ASCII characters, got {param_hash!r}")
        if isinstance(n_points, bool) or not isinstance(n_points, int | np.integer) or n_points < 0:
            raise CacheError(f"cache point count must be a whole number >= 0, got {n_points!r}")
        self.param_hash = param_hash
        self.n_points = int(n_points)
        self.fsync = bool(fsync)
        self._hash_bytes = param_hash.encode("ascii").ljust(64, b"\0")
        self._ensure_folder()
        if cachelock.acquire(self.folder):
            self._remove_leftovers()  # no other writer is alive: temporary files are a killed writer's
        self._reason: str | None = None
        self._frames: dict[int, int] = {}
        self._last_read: tuple[list[int], list[np.ndarray]] | None = None  # layer CRCs and arrays of the last read
        self._load_manifest()

    # ------------------------------------------------------------------ folder and manifest
    def _ensure_folder(self) -> None:
        if os.path.exists(self.folder) and not os.path.isdir(self.folder):
            raise CacheError(f"cache folder {self.folder} is a file, not a folder")
        try:
            os.makedirs(self.folder, exist_ok=True)
        except OSError as exc:
            raise CacheError(f"cannot create the cache folder {self.folder}: {exc.strerror or exc}") from None

    def _remove_leftovers(self) -> None:
        for name in self._listdir():
            if name.endswith(_TMP):
                try:
                    os.unlink(os.path.join(self.folder, name))
                except OSError:
                    pass

    def close(self) -> None:
        """Give the folder's lock back (it is also given back when the process exits)."""
        cachelock.release(self.folder)

    @property
    def manifest_path(self) -> str:
        """Path of ``manifest.json``."""
        return os.path.join(self.folder, MANIFEST)

    def path(self, frame: int) -> str:
        """Path of the file of ``frame``."""
        return os.path.join(self.folder, frame_name(frame))

    def _load_manifest(self) -> None:
        try:
            with open(self.manifest_path, encoding="utf-8") as fh:
                doc = json.load(fh)
        except FileNotFoundError:
            return  # a new cache
        except (OSError, ValueError) as exc:
            self._reason = f"manifest {self.manifest_path} is unreadable ({exc})"
            return
        if not isinstance(doc, dict):
            self._reason = f"manifest {self.manifest_path} is not a JSON object"
            return
        if doc.get("version") != CACHE_VERSION:
            self._reason = f"cache format version {doc.get('version')!r}, this build writes {CACHE_VERSION}"
        elif doc.get("param_hash") != self.param_hash:
            self._reason = (f"parameters changed (cache hash {str(doc.get('param_hash'))[:12]}…, "
                            f"current {self.param_hash[:12]}…)")
        elif doc.get("n_points") != self.n_points:
            self._reason = f"point count changed (cache {doc.get('n_points')!r}, current {self.n_points})"
        if self._reason:
            self._frames = {}
            return
        frames = doc.get("frames", {})
        if isinstance(frames, dict):
            for k, v in frames.items():
                try:
                    f, crc = int(k), int(v)
                except (TypeError, ValueError):
                    continue
                if f >= 0 and 0 <= crc < 2**32:
                    self._frames[f] = crc

    def _save_manifest(self) -> None:
        doc = {"version": CACHE_VERSION, "param_hash": self.param_hash, "n_points": self.n_points,
               "frames": {str(f): self._frames[f] for f in sorted(self._frames)}}
        data = json.dumps(doc, indent=1).encode("utf-8")
        self._atomic_write(self.manifest_path, lambda fh: fh.write(data))

    def _atomic_write(self, final: str, writer: Callable[[Any], None]) -> None:
        """Run ``writer(file)`` on a temporary file beside ``final``, then rename it over ``final``."""
        write_atomic(final, writer, fsync=self.fsync, error=CacheError)

    # ------------------------------------------------------------------ status
    @property
    def outdated(self) -> bool:
        """True when the folder holds a cache made for other parameters (nothing is served)."""
        return self._reason is not None

    def status(self) -> dict:
        """``{"folder", "param_hash", "n_points", "version", "outdated", "reason", "frames", "first",
        "last", "bytes"}`` — ``frames`` the number of frames listed (cheap checks, see :meth:`frames`)."""
        frames = self.frames()
        size = 0
        for f in frames:
            try:
                size += os.path.getsize(self.path(f))
            except OSError:
                pass
        return {"folder": self.folder, "param_hash": self.param_hash, "n_points": self.n_points,
                "version": CACHE_VERSION, "outdated": self.outdated, "reason": self._reason,
                "frames": len(frames), "first": frames[0] if frames else None,
                "last": frames[-1] if frames else None, "bytes": size}

    def frames(self) -> list[int]:
        """Sorted frames that look valid without reading them: listed in the manifest, file present with
        the right size ([] when outdated). :meth:`read` still verifies the checksums."""
        if self.outdated:
            return []
        want = HEADER_SIZE + 4 * len(LAYERS) * self.n_points
        out = []
        for f in sorted(self._frames):
            try:
                if os.path.getsize(self.path(f)) == want:
                    out.append(f)
            except OSError:
                pass
        return out

    # ------------------------------------------------------------------ write / read
    def write(self, frame: int, state: State) -> None:
        """Store ``state`` as frame ``frame`` (atomically; replaces an existing frame)."""
        frame = self._check_frame(frame)
        if self.outdated:
            raise CacheError(f"cache {self.folder} is outdated ({self._reason}); reset it before writing")
        self._ensure_folder()
        cachelock.acquire(self.folder)  # again after a free; raises when another process took the folder
        layers = []
        for name in LAYERS:
            arr = np.ascontiguousarray(state.layer(name), dtype=np.float32)
            if arr.shape != (self.n_points,):
                raise CacheError(f"state layer {name!r} has shape {arr.shape}, the cache {self.folder} holds "
                                 f"{self.n_points} points")
            layers.append(arr)
        views = [memoryview(a).cast("B") for a in layers]
        crcs: list[int] = []

        def writer(fh) -> None:
            pending = _layer_crcs(views)  # checksums on worker threads while the payload is written
            fh.write(b"\0" * HEADER_SIZE)
            for v in views:
                fh.write(v)
            crcs.extend(_result(pending))
            fh.seek(0)
            fh.write(self._header(frame, crcs))

        if not os.path.isdir(self.folder):  # removed behind our back (a user freeing the cache by hand)
            self._ensure_folder()
        self._atomic_write(self.path(frame), writer)
        self._frames[frame] = frame_checksum(crcs)
        self._save_manifest()

    def read(self, frame: int) -> State | None:
        """The state of ``frame``, or None when it is not cached, the cache is outdated, or its file is
        missing, truncated or corrupt (a bad frame is dropped from the cache)."""
        frame = self._check_frame(frame)
        if self.outdated or frame not in self._frames:
            return None
        got = self._load(frame)
        if got is None:
            self._drop([frame])
            return None
        layers, crcs = got
        self._last_read = (list(crcs), layers)
        return State(*layers)

    def _kept(self, i: int, crc: int) -> np.ndarray | None:
        """The array of layer ``i`` of the frame read last when it had the CRC ``crc`` (a candidate to share)."""
        last = self._last_read
        if last is None or last[0][i] != crc or last[1][i].shape != (self.n_points,):
            return None
        return last[1][i]

    def last_good(self, upto: int) -> int | None:
        """The latest frame <= ``upto`` whose file fully verifies (bad ones on the way are dropped)."""
        found = self.load_last_good(upto)
        return None if found is None else found[0]

    def load_last_good(self, upto: int) -> tuple[int, State] | None:
        """``(frame, state)`` of the latest frame <= ``upto`` that verifies, or None (one read per frame
        tried; use it to resume without reading the frame twice)."""
        for f in reversed([f for f in self.frames() if f <= upto]):
            state = self.read(f)
            if state is not None:
                return f, state
        return None

    def invalidate_from(self, frame: int) -> int:
        """Drop every frame >= ``frame`` (e.g. parameters changed from that frame on); returns how many."""
        drop = [f for f in self._frames if f >= frame]
        self._drop(drop)
        return len(drop)

    def free(self) -> None:
        """Remove every frame file, leftover temporary file, the manifest and the kept generations, and give
        the lock back (the folder stays)."""
        shutil.rmtree(os.path.join(self.folder, GENERATIONS), ignore_errors=True)
        self._clear_frames()
        cachelock.release(self.folder)  # an empty folder is nobody's: the next write takes it again

    def _clear_frames(self) -> None:
        for name in self._listdir():
            if (name.startswith("frame_") and name.endswith(_SUFFIX)) or name.endswith(_TMP) or name == MANIFEST:
                try:
                    os.unlink(os.path.join(self.folder, name))
                except FileNotFoundError:
                    pass
                except OSError as exc:
                    raise CacheError(f"cannot remove {os.path.join(self.folder, name)}: {exc.strerror}") from None
        self._frames = {}
        self._last_read = None
        self._reason = None

    def reset(self) -> None:
        """Clear the cache (outdated or not) and start a new one for the current parameters."""
        self.free()
        self._save_manifest()

    def switch_generation(self) -> str:
        """Start the current parameters' generation without losing the old one: the frames of other parameters
        move to ``.generations/<their hash>/`` beside them (at most :data:`KEEP_GENERATIONS`, the oldest go),
        and frames kept there for the current parameters come back. Returns what happened, for the user."""
        old = read_manifest(self.folder)
        old_hash = str(old.get("param_hash", ""))[:64] if old else ""
        said = []
        store = os.path.join(self.folder, GENERATIONS)
        if old_hash and old_hash.isascii() and old_hash.isalnum() and old_hash != self.param_hash:
            keep = os.path.join(store, old_hash[:16])
            shutil.rmtree(keep, ignore_errors=True)
            os.makedirs(keep, exist_ok=True)
            for name in self._listdir():
                if (name.startswith("frame_") and name.endswith(_SUFFIX)) or name == MANIFEST:
                    os.replace(os.path.join(self.folder, name), os.path.join(keep, name))
            said.append(f"the frames of the previous parameters are kept in {keep}")
            self._prune(store)
        self._clear_frames()
        mine = os.path.join(store, self.param_hash[:16])
        if os.path.isfile(os.path.join(mine, MANIFEST)):
            for name in os.listdir(mine):
                os.replace(os.path.join(mine, name), os.path.join(self.folder, name))
            shutil.rmtree(mine, ignore_errors=True)
            self._load_manifest()
            said.append(f"{len(self._frames)} frames of these parameters came back from {mine}")
        if self._reason is not None or not os.path.isfile(self.manifest_path):
            self._frames, self._reason = {}, None
            self._save_manifest()
        return "; ".join(said)

    @staticmethod
    def _prune(store: str) -> None:
        """Keep the newest :data:`KEEP_GENERATIONS` folders of ``store``."""
        try:
            gens = sorted((os.path.join(store, n) for n in os.listdir(store)), key=os.path.getmtime)
        except OSError:
            return
        for path in gens[:-KEEP_GENERATIONS]:
            shutil.rmtree(path, ignore_errors=True)

    # ------------------------------------------------------------------ internals
    def _listdir(self) -> list[str]:
        try:
            return os.listdir(self.folder)
        except FileNotFoundError:
            return []
        except OSError as exc:
            raise CacheError(f"cannot list the cache folder {self.folder}: {exc.strerror}") from None

    @staticmethod
    def _check_frame(frame: int) -> int:
        if isinstance(frame, bool) or not isinstance(frame, int | np.integer) or frame < 0:
            raise CacheError(f"frame numbers are whole numbers >= 0, got {frame!r}")
        return int(frame)

    def _header(self, frame: int, crcs: list[int]) -> bytes:
        head = _FIELDS.pack(MAGIC, CACHE_VERSION, len(LAYERS), frame, self.n_points, *crcs, self._hash_bytes)
        head += b"\0" * _PAD
        return head + struct.pack("<I", zlib.crc32(head))

    def _load(self, frame: int) -> tuple[list[np.ndarray], list[int]] | None:
        """The L (N,) float32 layers of a frame file that verifies completely and their CRCs, else None."""
        path = self.path(frame)
        try:
            with open(path, "rb") as fh:
                head = fh.read(HEADER_SIZE)
                if len(head) != HEADER_SIZE or struct.unpack("<I", head[-4:])[0] != zlib.crc32(head[:-4]):
                    return None
                magic, version, nl, f, n, *crcs, h = _FIELDS.unpack(head[:_FIELDS.size])
                if (magic != MAGIC or version != CACHE_VERSION or nl != len(LAYERS) or f != frame
                        or n != self.n_points or h != self._hash_bytes
                        or frame_checksum(crcs) != self._frames.get(frame)):
                    return None
                arr: list[np.ndarray] = []
                pending: list = []
                scratch = None
                for i in range(len(LAYERS)):  # each layer's CRC runs on a worker while the next is read
                    prev = self._kept(i, crcs[i])
                    if prev is not None and scratch is None:
                        scratch = np.empty(self.n_points, dtype=np.float32)
                    buf = scratch if prev is not None else np.empty(self.n_points, dtype=np.float32)
                    view = memoryview(buf).cast("B")
                    if (fh.readinto(view) if len(view) else 0) != len(view):
                        return None
                    if prev is not None and np.array_equal(prev.view(np.uint32), buf.view(np.uint32)):
                        # the bits of the layer read last, with its CRC: that array is shared by the two states
                        # (read-only: nobody may change it in place). Its CRC needs no new check once it was
                        # read-only when read before (it cannot have changed since it was checked)
                        checked = not prev.flags.writeable and prev.base is None
                        prev.flags.writeable = False
                        arr.append(prev)
                        pending.append(crcs[i] if checked else _layer_crcs([memoryview(prev).cast("B")])[0])
                        continue
                    if buf is scratch:
                        buf = scratch.copy()
                        view = memoryview(buf).cast("B")
                    arr.append(buf)
                    pending.extend(_layer_crcs([view]))
                if fh.read(1):
                    return None
        except OSError:
            return None
        if _result(pending) != crcs:
            return None
        return arr, list(crcs)

    def _drop(self, frames: list[int]) -> None:
        if not frames:
            return
        for f in frames:
            self._frames.pop(f, None)
            try:
                os.unlink(self.path(f))
            except FileNotFoundError:
                pass
            except OSError as exc:
                raise CacheError(f"cannot remove {self.path(f)}: {exc.strerror}") from None
        if not self.outdated:
            self._save_manifest()


def read_manifest(folder: str | os.PathLike) -> dict | None:
    """The parsed ``manifest.json`` (:data:`MANIFEST`) of the cache folder ``folder``: a dict with
    ``version``, ``param_hash``, ``n_points`` and ``frames`` as written by :class:`FrameCache`, or None when
    the file is missing, unreadable or not a JSON object. Only reads: nothing is checked against parameters
    (a :class:`FrameCache` on the folder does that)."""
    try:
        with open(os.path.join(os.fspath(folder), MANIFEST), encoding="utf-8") as fh:
            doc = json.load(fh)
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None
