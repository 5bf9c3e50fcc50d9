"""The frame cache: round trips, faults (truncated, corrupted, missing, killed writes), parameter changes."""

import errno
import json
import os

import numpy as np
import pytest

import core.cache as cache_mod
from core.cache import HEADER_SIZE, MANIFEST, FrameCache, pipeline_hash, read_manifest
from core.cachelock import LOCK
from core.errors import CacheError
from core.schema import Node, Pipeline, get_node_type
from core.simulation.state import LAYERS, State

N = 1000


def make_state(seed, n=N):
    rng = np.random.default_rng(seed)
    s = State(*(rng.random(n, dtype=np.float32) for _ in range(len(LAYERS))))
    s.rain[:4] = [np.inf, -0.0, np.float32(1e-45), np.nan]  # odd values survive bit for bit
    return s


def same_bits(a, b):
    return all(np.array_equal(getattr(a, k).view(np.uint32), getattr(b, k).view(np.uint32))
               for k in ("rain", "shield", "support", "composite"))


@pytest.fixture
def cache(tmp_path):
    c = FrameCache(tmp_path / "c", "hash-a", N)
    for f in range(6):
        c.write(f, make_state(f))
    return c


def test_round_trip_is_bit_exact_and_survives_a_new_instance(tmp_path, cache):
    for f in range(6):
        got = cache.read(f)
        assert got is not None and got.composite.dtype == np.float32 and same_bits(got, make_state(f))
    assert cache.frames() == list(range(6))
    again = FrameCache(tmp_path / "c", "hash-a", N)
    assert again.frames() == list(range(6)) and same_bits(again.read(3), make_state(3))
    assert again.read(99) is None
    st = again.status()
    assert st["frames"] == 6 and st["first"] == 0 and st["last"] == 5 and not st["outdated"]
    assert st["bytes"] == 6 * (HEADER_SIZE + 4 * len(LAYERS) * N)
    man = json.loads((tmp_path / "c" / "manifest.json").read_text())
    assert man["param_hash"] == "hash-a" and man["n_points"] == N and sorted(man["frames"], key=int) == \
        [str(f) for f in range(6)]


def test_big_frames_checksum_on_threads_and_still_catch_a_flipped_byte(tmp_path):
    n = 300_000  # 4.8 MB: layer checksums run on worker threads
    c = FrameCache(tmp_path / "big", "h", n)
    c.write(7, make_state(1, n))
    assert same_bits(c.read(7), make_state(1, n))
    with open(c.path(7), "r+b") as fh:
        fh.seek(HEADER_SIZE + (len(LAYERS) - 1) * 4 * n + 12345)  # in the last layer
        b = fh.read(1)
        fh.seek(-1, 1)
        fh.write(bytes([b[0] ^ 1]))
    assert c.read(7) is None and c.frames() == []


def test_rewriting_a_frame_replaces_it(cache):
    cache.write(2, make_state(42))
    assert same_bits(cache.read(2), make_state(42))


def test_truncated_frame_is_never_loaded_and_last_good_skips_it(cache):
    p = cache.path(5)
    with open(p, "r+b") as fh:
        fh.truncate(os.path.getsize(p) - 7)
    assert cache.frames() == [0, 1, 2, 3, 4]  # wrong size: not even listed
    assert cache.read(5) is None
    assert cache.last_good(10) == 4
    assert 5 not in FrameCache(cache.folder, "hash-a", N).frames()


@pytest.mark.parametrize("offset", [HEADER_SIZE + 4 * N + 3, 20, 110])  # payload, header field, header padding
def test_a_flipped_byte_anywhere_is_detected(cache, offset):
    with open(cache.path(4), "r+b") as fh:
        fh.seek(offset)
        b = fh.read(1)
        fh.seek(offset)
        fh.write(bytes([b[0] ^ 0x10]))
    assert cache.frames() == list(range(6))  # same size: looks fine without reading
    assert cache.last_good(4) == 3  # verification drops it
    assert cache.read(4) is None and 4 not in cache.frames()
    assert not os.path.exists(cache.path(4))
    found = cache.load_last_good(5)
    assert found[0] == 5 and same_bits(found[1], make_state(5))


def test_missing_frame_file(cache):
    os.unlink(cache.path(3))
    assert cache.read(3) is None
    assert cache.last_good(3) == 2
    assert cache.frames() == [0, 1, 2, 4, 5]


def test_a_file_from_another_frame_is_not_served(cache):
    os.replace(cache.path(1), cache.path(2))  # frame 1's bytes under frame 2's name
    assert cache.read(2) is None and cache.read(1) is None


def test_killed_write_keeps_the_previous_frame_and_leaves_no_partial_file(cache, monkeypatch):
    def boom(src, dst):
        raise KeyboardInterrupt  # the process is stopped between writing the temp file and the rename

    monkeypatch.setattr(cache_mod.os, "replace", boom)
    with pytest.raises(KeyboardInterrupt):
        cache.write(2, make_state(77))
    monkeypatch.undo()
    assert same_bits(cache.read(2), make_state(2))
    assert [n for n in os.listdir(cache.folder) if n.endswith(".tmp")] == []
    assert same_bits(FrameCache(cache.folder, "hash-a", N).read(2), make_state(2))


def test_a_write_failing_in_the_middle_raises_cache_error_and_keeps_the_old_frame(cache, monkeypatch):
    real = cache_mod.os.fdopen

    class Half:
        def __init__(self, fh):
            self.fh, self.n = fh, 0

        def write(self, b):
            self.n += 1
            if self.n == 3:
                raise OSError(28, "No space left on device")
            return self.fh.write(b)

        def __getattr__(self, k):
            return getattr(self.fh, k)

        def __enter__(self):
            return self

        def __exit__(self, *a):
            return self.fh.__exit__(*a)

    monkeypatch.setattr(cache_mod.os, "fdopen", lambda fd, mode: Half(real(fd, mode)))
    with pytest.raises(CacheError, match="No space left") as e:
        cache.write(1, make_state(9))
    assert cache.folder in str(e.value)
    monkeypatch.undo()
    assert same_bits(cache.read(1), make_state(1))
    assert [n for n in os.listdir(cache.folder) if n.endswith(".tmp")] == []


def test_leftover_temp_files_are_ignored_and_freed(cache):
    tmp = os.path.join(cache.folder, ".frame_000006.state.0123456789ab.tmp")
    with open(tmp, "wb") as fh:
        fh.write(b"PAFRAME\0 partial")
    assert cache.frames() == list(range(6)) and cache.read(6) is None
    cache.free()
    assert os.listdir(cache.folder) == [] and cache.frames() == []


def test_killed_between_frame_and_manifest_never_serves_the_unlisted_version(cache, monkeypatch):
    def boom():
        raise KeyboardInterrupt

    monkeypatch.setattr(cache, "_save_manifest", boom)
    with pytest.raises(KeyboardInterrupt):
        cache.write(3, make_state(55))  # the file is replaced, the manifest still has the old checksum
    fresh = FrameCache(cache.folder, "hash-a", N)
    assert fresh.read(3) is None and fresh.last_good(3) == 2
    with pytest.raises(KeyboardInterrupt):
        cache.write(8, make_state(8))  # a frame the manifest never listed
    assert FrameCache(cache.folder, "hash-a", N).read(8) is None


def test_changed_parameters_mark_the_cache_outdated(cache):
    other = FrameCache(cache.folder, "hash-b", N)
    st = other.status()
    assert st["outdated"] and "parameters changed" in st["reason"] and st["frames"] == 0
    assert other.read(0) is None and other.frames() == [] and other.last_good(10) is None
    with pytest.raises(CacheError, match="outdated"):
        other.write(0, make_state(0))
    assert FrameCache(cache.folder, "hash-a", 2 * N).outdated  # another grid
    other.reset()
    assert not other.outdated and other.frames() == []
    other.write(0, make_state(100))
    assert same_bits(other.read(0), make_state(100))
    assert FrameCache(cache.folder, "hash-a", N).outdated  # now the old parameters are the outdated ones


def test_invalidate_from_drops_that_frame_and_later_ones(cache):
    assert cache.invalidate_from(3) == 3
    assert cache.frames() == [0, 1, 2] and cache.read(4) is None
    assert FrameCache(cache.folder, "hash-a", N).frames() == [0, 1, 2]
    assert not os.path.exists(cache.path(5))


def test_a_folder_removed_by_hand_is_recreated_on_write(cache):
    cache.free()
    os.rmdir(cache.folder)
    cache.write(0, make_state(3))
    assert same_bits(cache.read(0), make_state(3))


def test_unreadable_manifest_is_outdated_not_a_crash(cache):
    with open(cache.manifest_path, "w") as fh:
        fh.write("{not json")
    c = FrameCache(cache.folder, "hash-a", N)
    assert c.outdated and "unreadable" in c.status()["reason"] and c.read(0) is None


def test_folder_errors_name_the_path(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(CacheError, match="is a file") as e:
        FrameCache(f, "h", 10)
    assert str(f) in str(e.value)
    with pytest.raises(CacheError) as e:
        FrameCache(f / "sub", "h", 10)
    assert str(f / "sub") in str(e.value)
    c = FrameCache(tmp_path / "ok", "h", 10)
    with pytest.raises(CacheError, match="10 points"):
        c.write(0, make_state(0, n=11))
    with pytest.raises(CacheError, match="frame"):
        c.read(-1)


@pytest.mark.parametrize("call", ["open", "replace"])
def test_read_only_folder_raises_cache_error(tmp_path, monkeypatch, call):
    # the file system refuses writes in the folder (EROFS), whoever runs the test: root ignores folder
    # permissions, so the refusal comes from os.open (the temporary file) or os.replace (the rename)
    c = FrameCache(tmp_path / "ro", "h", 10)
    kept = make_state(0, n=10)
    c.write(0, kept)
    real = getattr(os, call)

    def read_only(path, *args, **kwargs):
        if os.path.abspath(os.fspath(path)).startswith(c.folder + os.sep):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), os.fspath(path))
        return real(path, *args, **kwargs)

    monkeypatch.setattr(os, call, read_only)
    with pytest.raises(CacheError, match="cannot write"):
        c.write(0, make_state(1, n=10))
    with pytest.raises(CacheError, match="cannot write"):
        c.write(1, make_state(1, n=10))
    monkeypatch.undo()
    # nothing lost: frame 0 is still served bit for bit, by this cache and by a new one; no temporary file left
    assert same_bits(c.read(0), kept) and c.read(1) is None
    assert same_bits(FrameCache(tmp_path / "ro", "h", 10).read(0), kept)
    assert sorted(n for n in os.listdir(c.folder) if n != LOCK) == ["frame_000000.state", "manifest.json"]


def _pipeline(cell=0.1, depth=0.1, seed=0, grid_enabled=True):
    grid = get_node_type("subdivide_grid").schema.make(cell_size=cell)
    deep = get_node_type("deepening").schema.make(depth=depth)
    return Pipeline((Node("subdivide_grid", grid, grid_enabled), Node("deepening", deep)), "p", seed)


def test_pipeline_hash_is_stable_and_follows_what_the_state_depends_on():
    h = pipeline_hash(_pipeline(), 1)
    assert h == pipeline_hash(_pipeline(), 1) and len(h) == 64
    assert h != pipeline_hash(_pipeline(), 2)  # seed
    assert h != pipeline_hash(_pipeline(cell=0.2), 1)  # a simulation input
    assert h != pipeline_hash(_pipeline(grid_enabled=False), 1)
    assert h == pipeline_hash(_pipeline(depth=0.5), 1)  # aging is recomputed from the state
    assert h != pipeline_hash(_pipeline(), 1, extra={"occluders": "abc"})


def test_read_manifest_returns_the_manifest_or_none(tmp_path, cache):
    doc = read_manifest(cache.folder)
    assert doc == json.loads((tmp_path / "c" / MANIFEST).read_text())
    assert doc["param_hash"] == "hash-a" and doc["n_points"] == N and set(doc["frames"]) == {str(f) for f in range(6)}
    assert read_manifest(tmp_path / "nowhere") is None  # missing
    (tmp_path / "c" / MANIFEST).write_text("{not json")
    assert read_manifest(cache.folder) is None  # unreadable
    (tmp_path / "c" / MANIFEST).write_bytes(b"\xff\xfe")
    assert read_manifest(cache.folder) is None  # not UTF-8
    (tmp_path / "c" / MANIFEST).write_text("[1, 2]")
    assert read_manifest(cache.folder) is None  # not an object
    (tmp_path / "f").write_text("a file")
    assert read_manifest(tmp_path / "f") is None  # a file, not a folder


def test_a_layer_read_with_the_bits_of_the_frame_read_before_is_that_frames_array_and_read_only(tmp_path):
    c = FrameCache(tmp_path / "share", "hash-a", N)
    a, b = make_state(1), make_state(2)
    b.support = a.support.copy()
    b.growth = a.growth.copy()
    b.stain = a.stain.copy()
    b.stain[7] = -b.stain[7] if b.stain[7] else np.float32(-0.0)  # other bits at one point
    c.write(1, a)
    c.write(2, b)
    c.write(3, b)
    s1, s2 = c.read(1), c.read(2)
    assert s2.support is s1.support and s2.growth is s1.growth and not s2.support.flags.writeable
    assert s2.stain is not s1.stain and s2.rain is not s1.rain and s2.rain.flags.writeable
    s3 = c.read(3)
    assert all(getattr(s3, k) is getattr(s2, k) for k in LAYERS)  # every layer as the frame read before
    for k in LAYERS:
        np.testing.assert_array_equal(getattr(s1, k).view(np.uint32), getattr(a, k).view(np.uint32), err_msg=k)
        np.testing.assert_array_equal(getattr(s2, k).view(np.uint32), getattr(b, k).view(np.uint32), err_msg=k)
    with pytest.raises(ValueError):
        s2.support[0] = 1.0  # shared by two states: changing it in place would change both


def test_a_shared_layer_is_still_checked_a_corrupt_one_is_caught_and_an_array_changed_in_place_is_not_trusted(
        tmp_path):
    c = FrameCache(tmp_path / "check", "hash-a", N)
    a = make_state(1)
    for f in (1, 2, 3):
        c.write(f, a)
    s1 = c.read(1)
    s1.rain[10] += 1.0  # the caller changes a layer it got (writeable) in place
    s2 = c.read(2)  # rain: not the changed array (other bits); every other layer shared with frame 1
    assert s2.rain is not s1.rain and s2.shield is s1.shield
    np.testing.assert_array_equal(s2.rain.view(np.uint32), a.rain.view(np.uint32))
    # frame 3's support layer corrupted on disk: its header still holds the CRC of frame 2's support layer
    at = HEADER_SIZE + 4 * N * LAYERS.index("support") + 5
    path = c.path(3)
    with open(path, "r+b") as fh:
        fh.seek(at)
        byte = fh.read(1)
        fh.seek(at)
        fh.write(bytes([byte[0] ^ 0x10]))
    assert c.read(3) is None and 3 not in c.frames()
