"""Atomic file writing (core.atomic), shared by the frame cache and the stats writer."""

import json
import os

import pytest

from core.atomic import TMP_SUFFIX, write_atomic, write_json_atomic
from core.errors import CacheError, ProcAgeError


def test_write_json_atomic_replaces_the_file_and_creates_its_folder(tmp_path):
    path = tmp_path / "a" / "b" / "stats.json"
    write_json_atomic(str(path), {"x": [1, 2]})
    assert json.loads(path.read_text(encoding="utf-8")) == {"x": [1, 2]}
    write_json_atomic(str(path), {"y": 3.5})
    assert json.loads(path.read_text(encoding="utf-8")) == {"y": 3.5}
    assert os.listdir(path.parent) == ["stats.json"]


def test_a_failing_writer_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "frame.bin"
    write_atomic(str(path), lambda fh: fh.write(b"old"), fsync=True)

    def broken(fh):
        fh.write(b"partial")
        raise ValueError("boom")

    with pytest.raises(ValueError, match="boom"):
        write_atomic(str(path), broken)
    assert path.read_bytes() == b"old"
    assert not [n for n in os.listdir(tmp_path) if n.endswith(TMP_SUFFIX)]


def test_an_unwritable_path_raises_the_given_error_naming_it(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    target = blocker / "x.json"
    with pytest.raises(CacheError, match="cannot write .*x.json"):
        write_atomic(str(target), lambda fh: fh.write(b"1"), error=CacheError)
    with pytest.raises(ProcAgeError, match="cannot write .*x.json"):
        write_json_atomic(str(target), {})
