"""One writer per cache folder: another live process is refused with its pid, a killed writer's lock and
temporary files are cleaned up by the next opener, and this process may open its own folder again."""

import json
import os
import signal
import subprocess
import sys

import pytest

from core.cache import FrameCache
from core.cachelock import LOCK
from core.errors import CacheError

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
HOLDER = """
import sys, time
sys.path.insert(0, {root!r})
from core.cache import FrameCache
FrameCache({folder!r}, "h", 10)
print("held", flush=True)
time.sleep(60)
"""


def test_a_folder_held_by_another_process_is_refused_until_it_dies(tmp_path):
    folder = str(tmp_path / "cache")
    proc = subprocess.Popen([sys.executable, "-c", HOLDER.format(root=ROOT, folder=folder)], stdout=subprocess.PIPE,
                            text=True)
    try:
        assert proc.stdout.readline().strip() == "held"
        with pytest.raises(CacheError, match=f"in use by process {proc.pid}"):
            FrameCache(folder, "h", 10)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    leftover = os.path.join(folder, ".frame_000003.state.0123456789ab.tmp")
    with open(leftover, "wb") as fh:
        fh.write(b"partial")
    cache = FrameCache(folder, "h", 10)  # the killed owner's lock is stale: broken, and its leftovers go
    assert not os.path.exists(leftover)
    with open(os.path.join(folder, LOCK), encoding="utf-8") as fh:
        assert json.load(fh)["pid"] == os.getpid()
    cache.close()
    assert not os.path.exists(os.path.join(folder, LOCK))


def test_this_process_opens_its_own_folder_again(tmp_path):
    a = FrameCache(tmp_path / "c", "h", 10)
    b = FrameCache(tmp_path / "c", "h", 10)  # the same process: not a second writer
    assert a.folder == b.folder
    a.free()
    assert not os.path.exists(os.path.join(a.folder, LOCK))  # an emptied folder is nobody's


def test_an_unreadable_lock_is_broken(tmp_path):
    folder = tmp_path / "c"
    folder.mkdir()
    (folder / LOCK).write_text("not json")
    FrameCache(folder, "h", 10)
    assert json.loads((folder / LOCK).read_text())["pid"] == os.getpid()


def test_held_until_exit(tmp_path):
    folder = str(tmp_path / "cache")
    code = (f"import sys; sys.path.insert(0, {ROOT!r}); from core.cache import FrameCache; "
            f"FrameCache({folder!r}, 'h', 1)")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)
    assert not os.path.exists(os.path.join(folder, LOCK))  # released when the process exits
