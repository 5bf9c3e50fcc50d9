"""``python -m core district``: every building of a CityJSON file aged as its own job (core/district/).

Small scenes only (a hand-made district of LoD1 boxes, three buildings of the shared delft.json), a few frames
at 0.5 m cells: per-building frames equal single-building runs bit for bit (in this process, on one and on two
Dask workers), a second run skips complete buildings and resumes an interrupted one, a killed worker costs a
retry, a broken building is reported by id while the others are aged, and neighbours' shadows change rain.
"""

from __future__ import annotations

import importlib.util
import json
import os
import signal

import numpy as np
import pytest

from core.__main__ import main
from core.cache import FrameCache, read_manifest
from core.district.job import CACHE, open_building
from core.district.plan import plan_district
from core.district.runner import REPORT, run_district
from core.importers.cityjson import building_ids, load_document
from core.presets import preset_path
from core.scenario import open_scenario
from core.state import LAYERS
from tests.cityjson_files import small_district

SCENARIO = preset_path("scenarios", "general_degradation")
CELL = 0.5
FRAMES = 4
DELFT = os.path.join(os.environ.get("PROCAGE_CITYJSON", "/work/shared/data/cityjson"), "delft.json")
KW = {"cell_size": CELL, "dashboard": None}
needs_dask = pytest.mark.skipif(importlib.util.find_spec("distributed") is None,
                                reason="dask.distributed is not installed here (make venv installs it into .venv)")


def _frames(out: str, doc: dict, bid: str, frames: int = FRAMES) -> np.ndarray:
    """(frames, L, N) float32: the cached states 1..frames of building ``bid`` of the district report ``doc``."""
    folder = os.path.join(out, doc["buildings"][bid]["folder"], CACHE)
    man = read_manifest(folder)
    cache = FrameCache(folder, man["param_hash"], man["n_points"])
    try:
        return np.stack([np.stack([cache.read(f).layer(k) for k in LAYERS]) for f in range(1, frames + 1)])
    finally:
        cache.close()


def _alone(scenario: str, ref: str, frames: int = FRAMES) -> np.ndarray:
    """The same frames of ``python -m core simulate --building FILE#ID`` (every other building occludes)."""
    run = open_scenario(scenario, building=ref, cell_size=CELL)
    return np.stack([np.stack([run.state(f).layer(k) for k in LAYERS]) for f in range(1, frames + 1)])


@pytest.fixture(scope="module")
def city(tmp_path_factory):
    return small_district(tmp_path_factory.mktemp("city"))


def _delft_ids(n: int = 3) -> list[str]:
    if not os.path.isfile(DELFT):
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI=true: the shared CityJSON data is missing ({DELFT})")
        pytest.skip("shared CityJSON data not present")
    return building_ids(load_document(DELFT))[:n]


def test_plan_finds_neighbours_within_the_radius(city):
    plan = {b.id: b for b in plan_district(city, radius=3.0).buildings}
    assert plan["low"].neighbours == ["tall", "mid"] and plan["far"].neighbours == []
    assert plan_district(city, radius=0.5).buildings[0].neighbours == []
    every = {b.id: b.neighbours for b in plan_district(city, radius=float("inf")).buildings}
    assert every["far"] == ["low", "tall", "mid"]
    assert plan["tall"].area == pytest.approx(2 * 16 + 4 * 4 * 12)


@needs_dask
def test_district_frames_equal_single_building_runs_in_process_and_on_dask(city, tmp_path):
    loop = run_district(city, SCENARIO, FRAMES, str(tmp_path / "loop"), workers=0, radius=float("inf"), **KW)
    two = run_district(city, SCENARIO, FRAMES, str(tmp_path / "two"), workers=2, radius=float("inf"), **KW)
    one = run_district(city, SCENARIO, FRAMES, str(tmp_path / "one"), workers=1, radius=float("inf"),
                       only=["low", "tall"], **KW)
    assert not loop["failed"] and not two["failed"] and not one["failed"]
    for bid in ("low", "tall", "mid", "far"):
        alone = _alone(SCENARIO, f"{city}#{bid}")
        assert np.array_equal(_frames(str(tmp_path / "loop"), loop, bid), alone), bid
        assert np.array_equal(_frames(str(tmp_path / "two"), two, bid), alone), bid
        if bid in one["buildings"]:
            assert np.array_equal(_frames(str(tmp_path / "one"), one, bid), alone), bid
    assert two["buildings"]["low"]["frames"] == loop["buildings"]["low"]["frames"]
    # the totals add the buildings up per symbol and frame
    tot = two["totals"][-1]
    assert tot["all"]["points"] == sum(b["points"] for b in two["buildings"].values())
    rain = sum(b["frames"][-1]["all"]["rain"] * b["points"] for b in two["buildings"].values())
    assert tot["all"]["rain"] == pytest.approx(rain / tot["all"]["points"])
    assert set(tot["groups"]) == {s for b in two["buildings"].values() for s in b["frames"][-1]["groups"]}
    with open(tmp_path / "two" / REPORT, encoding="utf-8") as fh:
        assert json.load(fh)["totals"] == two["totals"]


def test_a_building_with_a_radius_equals_it_alone_with_the_same_neighbours(city, tmp_path):
    doc = run_district(city, SCENARIO, FRAMES, str(tmp_path / "d"), workers=0, radius=3.0, only=["low"], **KW)
    job = {"city": city, "id": "low", "neighbours": ["tall", "mid"], "scenario": SCENARIO, "seed": None,
           "cell_size": CELL}
    run, _ = open_building(job)
    alone = np.stack([np.stack([run.state(f).layer(k) for k in LAYERS]) for f in range(1, FRAMES + 1)])
    assert np.array_equal(_frames(str(tmp_path / "d"), doc, "low"), alone)
    # a building beyond the shadows' reach (200 m away) changes no byte: the radius only saves time
    run, _ = open_building({**job, "neighbours": ["tall", "mid", "far"]})
    assert np.array_equal(np.stack([np.stack([run.state(f).layer(k) for k in LAYERS])
                                    for f in range(1, FRAMES + 1)]), alone)


def test_neighbours_shadows_change_a_buildings_rain(city, tmp_path):
    near = run_district(city, SCENARIO, 1, str(tmp_path / "near"), workers=0, only=["low", "far"], **KW)
    none = run_district(city, SCENARIO, 1, str(tmp_path / "none"), workers=0, radius=0.5, only=["low", "far"], **KW)
    rain = {k: d["buildings"]["low"]["frames"][0]["all"]["rain"] for k, d in (("near", near), ("none", none))}
    assert rain["near"] < 0.8 * rain["none"]  # the tall tower upwind keeps rain off the low house
    far = [d["buildings"]["far"]["frames"] for d in (near, none)]
    assert far[0] == far[1]  # nothing within 50 m of the far house


@needs_dask
def test_a_second_run_skips_complete_buildings_and_resumes_an_interrupted_one(city, tmp_path):
    out = str(tmp_path / "d")
    seen = []

    def stop(ev):
        seen.append(ev["id"])
        if ev["id"] == "tall" and ev["frame"] == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_district(city, SCENARIO, FRAMES, out, workers=0, only=["low", "tall"], on_event=stop, **KW)
    assert seen[:FRAMES] == ["low"] * FRAMES
    again = run_district(city, SCENARIO, FRAMES, out, workers=1, only=["low", "tall"], **KW)
    assert again["buildings"]["low"]["status"] == "complete"
    assert again["buildings"]["tall"]["status"] == "aged"
    assert again["buildings"]["tall"]["simulated"] == FRAMES - 2  # frames 1 and 2 came from the cache
    straight = run_district(city, SCENARIO, FRAMES, str(tmp_path / "s"), workers=0, only=["low", "tall"], **KW)
    for bid in ("low", "tall"):
        assert np.array_equal(_frames(out, again, bid), _frames(str(tmp_path / "s"), straight, bid))
        assert again["buildings"][bid]["frames"] == straight["buildings"][bid]["frames"]
    third = run_district(city, SCENARIO, FRAMES, out, workers=1, only=["low", "tall"], **KW)
    assert {b["status"] for b in third["buildings"].values()} == {"complete"}
    # other parameters are not complete: the building is aged again
    other = run_district(city, SCENARIO, FRAMES, out, workers=0, only=["low"], seed=7, **KW)
    assert other["buildings"]["low"]["status"] == "aged" and other["buildings"]["low"]["simulated"] == FRAMES


@needs_dask
def test_a_killed_worker_costs_a_retry_not_a_frame(city, tmp_path):
    frames = 20
    kw = {**KW, "cell_size": 0.25, "progress_interval": 0.0}  # ~10 ms a frame for "tall": the kill lands while it
    # runs (every frame's event sent)
    killed = []

    def kill(ev):
        if not killed and ev["id"] == "tall" and ev["frame"] == 2:
            killed.append(ev["pid"])
            os.kill(ev["pid"], signal.SIGKILL)

    doc = run_district(city, SCENARIO, frames, str(tmp_path / "d"), workers=2, only=["tall", "low"],
                       on_event=kill, **kw)
    assert killed and not doc["failed"], doc["failed"]
    tall = doc["buildings"]["tall"]
    assert tall["status"] == "aged" and tall["pid"] != killed[0]
    assert tall["simulated"] <= frames - 2  # the retry resumed from the frames the killed worker had cached
    ref = run_district(city, SCENARIO, frames, str(tmp_path / "ref"), workers=0, only=["tall", "low"], **kw)
    for bid in ("tall", "low"):
        assert np.array_equal(_frames(str(tmp_path / "d"), doc, bid, frames),
                              _frames(str(tmp_path / "ref"), ref, bid, frames))
        assert doc["buildings"][bid]["frames"] == ref["buildings"][bid]["frames"]


@needs_dask
def test_a_broken_building_is_reported_by_id_and_the_others_are_aged(tmp_path, capsys):
    city = small_district(tmp_path, broken=True)
    out = tmp_path / "d"
    code = main(["district", city, "--scenario", SCENARIO, "--frames", "2", "--out", str(out), "--workers", "1",
                 "--cell-size", str(CELL), "--dashboard", ":0", "--aged"])
    got = capsys.readouterr()
    assert code == 2, got.err
    assert "error: building flat:" in got.err and "error: building torn:" in got.err
    assert "vertex index out of range" in got.err
    assert "dashboard http" in got.out and "buildings 6/6, 2 failed" in got.out
    with open(out / REPORT, encoding="utf-8") as fh:
        doc = json.load(fh)
    assert set(doc["failed"]) == {"flat", "torn"}
    assert {b: e["status"] for b, e in doc["buildings"].items() if b not in doc["failed"]} == \
        {b: "aged" for b in ("low", "tall", "mid", "far")}
    assert os.path.isfile(out / "aged_0002.ply") and doc["aged"] == ["aged_0002.ply"]
    assert os.path.isfile(out / doc["buildings"]["low"]["folder"] / "aged_0002.ply")


def test_bad_options_are_user_errors(city, tmp_path, capsys):
    base = ["district", city, "--scenario", SCENARIO, "--frames", "2", "--out", str(tmp_path / "d"), "--workers", "0"]
    assert main(base + ["--only", "nope"]) == 2
    assert "--only" in capsys.readouterr().err
    assert main(base + ["--radius", "-1"]) == 2
    assert main(base + ["--cell-size", "0"]) == 2
    assert main(base + ["--aged", "--aged-frames", "5"]) == 2
    assert main(base[:2] + ["--scenario", "missing.toml"] + base[4:]) == 2


@needs_dask
def test_delft_buildings_in_the_district_equal_their_single_runs(tmp_path):
    ids = _delft_ids(3)
    doc = run_district(DELFT, SCENARIO, 2, str(tmp_path / "d"), workers=2, only=ids, **KW)
    assert not doc["failed"]
    for bid in ids:
        job = {"city": DELFT, "id": bid, "neighbours": [b.neighbours for b in plan_district(DELFT, only=[bid])
                                                        .buildings][0], "scenario": SCENARIO, "seed": None,
               "cell_size": CELL}
        run, _ = open_building(job)
        alone = np.stack([np.stack([run.state(f).layer(k) for k in LAYERS]) for f in (1, 2)])
        assert np.array_equal(_frames(str(tmp_path / "d"), doc, bid, 2), alone), bid


@needs_dask
def test_an_existing_cluster_by_its_scheduler_address(city, tmp_path):
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None) as cluster:
        seen = []
        doc = run_district(city, SCENARIO, 2, str(tmp_path / "d"), scheduler=cluster.scheduler_address,
                           only=["low", "mid"], on_event=seen.append, **KW)
    assert not doc["failed"] and {e["status"] for e in doc["buildings"].values()} == {"aged"}
    assert sorted((e["id"], e["frame"]) for e in seen) == [("low", 1), ("low", 2), ("mid", 1), ("mid", 2)]


def _malloc_env() -> tuple:
    return os.environ.get("MALLOC_TRIM_THRESHOLD_"), os.environ.get("OMP_NUM_THREADS")


@needs_dask
def test_local_workers_keep_glibcs_sliding_mmap_threshold(monkeypatch):
    """Dask's MALLOC_TRIM_THRESHOLD_ would make every large numpy temporary a fresh mmap (cluster.WORKER_CONFIG);
    a worker's BLAS threads are the machine's cores shared out among the workers."""
    import distributed

    from core.district import cluster

    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    client, local = cluster._client(distributed, 1, None, None)
    try:
        got = client.run(_malloc_env)
    finally:
        client.close()
        local.close()
    assert list(got.values()) == [(None, str(cluster.blas_threads(1)))]
    assert cluster.blas_threads(1) == max(1, os.cpu_count() or 1) and cluster.blas_threads(10 ** 6) == 1


@needs_dask
def test_workers_send_the_first_and_last_frame_and_the_others_at_most_every_interval(city, tmp_path):
    seen = []
    doc = run_district(city, SCENARIO, 6, str(tmp_path / "d"), workers=1, only=["low"], on_event=seen.append,
                       progress_interval=3600.0, **KW)
    assert not doc["failed"] and [e["frame"] for e in seen] == [1, 6]
    seen.clear()
    run_district(city, SCENARIO, 6, str(tmp_path / "e"), workers=1, only=["low"], on_event=seen.append,
                 progress_interval=0.0, **KW)
    assert [e["frame"] for e in seen] == [1, 2, 3, 4, 5, 6]
