"""The benchmark figures can be produced (on a tiny scene; no timing is asserted)."""

from tests.bench.sim_figures import bench_grid, measure


def test_measure_reports_every_figure_on_a_small_scene():
    grid = bench_grid(2, 1, cell=0.5)
    out = measure(grid, frames=2, sample=50, loop_points=200)
    assert set(out) == {"rain_cast", "cascade", "frame"}
    for key in ("rain_cast", "cascade", "frame"):
        assert out[key]["points"] == grid.n
    assert out["rain_cast"]["agreement"] >= 0.98
    assert 0.0 < out["rain_cast"]["lit_fraction"] < 1.0
    assert out["cascade"]["python_loop_measured_points"] == 200
    assert all(v >= 0 for v in (out["frame"]["frame_s"], out["frame"]["copy_s"], out["cascade"]["procage_s"]))
    assert len(out["frame"]["frame_s_each"]) == 2
