"""Memory budgets of the grammar and of the aged model: refused from an estimate, before allocating, with the
estimate and a size that fits; the shipped presets fit with room to spare."""

import dataclasses
import os
import re
import tracemalloc

import pytest

from core.__main__ import main
from core.aging import AgingPlan, age_model
from core.aging import budget as aging_budget
from core.aging.budget import check_aging_budget
from core.budget import memory_limit
from core.errors import BudgetError, ProblemList
from core.grammar import build
from core.presets import load_building, preset_path
from core.scenario import open_scenario

BOX = '[building]\nname = "b"\n[[nodes]]\ntype = "box"\nsize = [40.0, 30.0, 20.0]\nsymbol = "wall"\n'
SMALL = 0.05  # GiB: a budget the tests can meet (51 MiB)


def _building(tmp_path, text: str):
    path = tmp_path / "b.toml"
    path.write_text(BOX + text)
    return load_building(str(path))


def _refused(pipeline, pattern: str) -> tuple[str, int]:
    """The message of the ProblemList ``build`` raises (matching ``pattern``) and the peak of traced memory."""
    tracemalloc.start()
    try:
        with pytest.raises(ProblemList, match=pattern) as err:
            build(pipeline, 1)
        return str(err.value), tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def _built_peak(pipeline) -> int:
    tracemalloc.start()
    try:
        build(pipeline, 1)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_a_huge_repeat_is_refused_with_its_estimate_and_a_size_that_fits(tmp_path):
    text, peak = _refused(_building(tmp_path, '[[nodes]]\ntype = "repeat"\ninput = "wall"\nsize = 1e-6\n'),
                          r"nodes\[1\]\.size = '1e-06': expected a size whose pieces fit: about [0-9,]+ pieces")
    assert peak < 20e6 and "(node 'repeat')" in text  # counted, not cut: 2.2×10⁸ pieces would need 500 GiB
    assert re.search(r"a size of [0-9.e-]+ m or more would fit", text), text


def test_the_size_a_refused_repeat_names_fits_its_budget(tmp_path):
    rep = f'[[nodes]]\ntype = "repeat"\ninput = "wall"\naxis = "Y"\nsize = 0.002\nmax_memory = {SMALL}\n'
    text, _ = _refused(_building(tmp_path, rep), r"over the memory budget of 51 MiB \(max_memory\)")
    fit = re.search(r"a size of ([0-9.e-]+) m or more would fit", text).group(1)
    peak = _built_peak(_building(tmp_path, rep.replace("size = 0.002", f"size = {fit}")))
    assert peak < memory_limit(SMALL)  # the estimate is honest: the fitting size stays within the budget


def test_a_repeat_count_over_the_budget_names_a_count_that_fits(tmp_path):
    rep = f'[[nodes]]\ntype = "repeat"\ninput = "wall"\ncount = 100000\nmax_memory = {SMALL}\n'
    text, peak = _refused(_building(tmp_path, rep), r"nodes\[1\]\.count = 100000: expected a count whose pieces fit")
    fit = int(re.search(r"a count of at most ([0-9,]+) would fit \(6 faces selected\)", text).group(1).replace(",", ""))
    assert peak < 20e6
    assert build(_building(tmp_path, rep.replace("100000", str(fit))), 1).mesh.n_faces == 6 * fit


def test_a_split_into_many_sections_of_many_faces_is_refused_before_its_table_of_lengths(tmp_path):
    sections = ", ".join(['{ size = "1r" }'] * 1000)
    nodes = ('[[nodes]]\ntype = "repeat"\ninput = "wall"\nsize = 0.01\n'  # 22 000 faces × 1 000 sections
             f'[[nodes]]\ntype = "subdivide_facade"\ninput = "wall"\naxis = "Y"\nsections = [{sections}]\n'
             'max_memory = 1.0\n')
    text, peak = _refused(_building(tmp_path, nodes), r"nodes\[2\]\.sections = \['1r', .*: expected sections whose "
                          r"pieces fit: about 22,000,000 pieces need about 52\.5 GiB, "
                          r"over the memory budget of 1\.0 GiB")
    assert "pieces per face would fit (22,000 faces selected)" in text and "(node 'subdivide_facade')" in text
    assert peak < 100e6  # the (S, k) lengths alone would be 176 MB
    assert len(text) < 600


def test_absolute_sections_past_a_scope_are_not_counted():
    import numpy as np

    from core.grammar.budget import section_pieces
    from core.schema import Size

    sizes = [Size(3.0)] * 100  # a story split written for a tower, on 10 m and 3 m scopes: 4 + 1 pieces
    assert section_pieces(np.array([10.0, 3.0]), sizes) == 5
    assert section_pieces(np.array([10.0, 3.0]), [Size(1.0, True), Size(2.0)]) == 4


def test_inserts_whose_realized_model_is_over_the_budget_are_refused(tmp_path):
    nodes = ('[[nodes]]\ntype = "repeat"\ninput = "wall"\nsize = 0.5\n[[nodes]]\ntype = "repeat"\ninput = "wall"\n'
             'axis = "Y"\nsize = 0.5\n[[nodes]]\ntype = "insert"\ninput = "wall"\nasset = "tile"\n'
             f'occlusion = "off"\nmax_memory = {SMALL}\n')
    text, _ = _refused(_building(tmp_path, nodes), r"nodes\[3\]\.asset = 'tile': expected an asset whose 20,800 "
                       r"instances fit: each has 26 faces and about [0-9,]+ realized faces need")
    fit = int(re.search(r"at most ([0-9,]+) instances of it would fit", text).group(1).replace(",", ""))
    assert 0 < fit < 20_800
    assert build(_building(tmp_path, nodes.replace(f"max_memory = {SMALL}", "")), 1).inserts.n == 20_800


def test_the_build_command_reports_a_refused_repeat_with_exit_code_2(tmp_path, capsys):
    path = tmp_path / "b.toml"
    path.write_text(BOX + '[[nodes]]\ntype = "repeat"\ninput = "wall"\nsize = 1e-7\n')
    assert main(["build", str(path), "-o", str(tmp_path / "b.ply")]) == 2
    err = capsys.readouterr().err
    assert "nodes[1].size = '1e-07'" in err and "would fit" in err and not (tmp_path / "b.ply").exists()


@pytest.fixture(scope="module")
def house():
    run = open_scenario(preset_path("scenarios", "general_degradation"))
    return run, run.state(1)


def _with(nodes, node_type: str, **params):
    return [dataclasses.replace(n, params=dataclasses.replace(n.params, **params)) if n.type == node_type else n
            for n in nodes]


@pytest.mark.parametrize("node_type", ["peeling", "deepening"])
def test_a_huge_aging_resolution_is_refused_before_anything_is_allocated(house, node_type):
    run, state = house
    nodes = _with(list(run.pipeline.nodes), node_type, resolution=1e-5, input=("wall",))
    tracemalloc.start()
    try:
        with pytest.raises(BudgetError, match=rf"{node_type}: resolution 1e-05 m: the aged model is estimated at "
                           r"about [0-9,]+ pieces of the 15 faces it selects and [0-9.]+ TiB in all, over the "
                           r"memory budget of .* \(max_memory\); a resolution of [0-9.]+ m or more would fit"):
            age_model(run.model, run.grid, state, nodes, shell=512)
        assert tracemalloc.get_traced_memory()[1] < 5e6
    finally:
        tracemalloc.stop()


def test_the_resolution_a_refused_peeling_names_fits_its_budget(house):
    run, state = house
    nodes = _with(list(run.pipeline.nodes), "peeling", resolution=0.01, max_memory=SMALL)
    with pytest.raises(BudgetError, match="over the memory budget of 51 MiB") as err:
        age_model(run.model, run.grid, state, nodes, shell=512)
    fit = float(re.search(r"a resolution of ([0-9.]+) m or more would fit", str(err.value)).group(1))
    tracemalloc.start()
    try:
        aged = age_model(run.model, run.grid, state, _with(nodes, "peeling", resolution=fit), shell=512)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert aged.shell.mesh.n_faces > 0 and peak < memory_limit(SMALL)


def test_no_resolution_fits_when_the_model_alone_needs_the_budget(house):
    run, state = house
    nodes = _with(list(run.pipeline.nodes), "peeling", max_memory=0.01)  # 10 MiB: the house's 3×10⁴ faces need 30
    with pytest.raises(BudgetError, match="no resolution fits: the aged model needs about 28 MiB before this node"):
        check_aging_budget(run.model, run.grid, nodes)


def test_a_plan_is_checked_once_for_its_nodes(house, monkeypatch):
    run, state = house
    plan = AgingPlan(run.model, run.grid)
    nodes = list(run.pipeline.nodes)
    age_model(run.model, run.grid, state, nodes, plan=plan)

    def counted(*args):
        raise AssertionError("estimated again")

    monkeypatch.setattr(aging_budget, "refined_pieces", counted)
    age_model(run.model, run.grid, state, nodes, frame=2, plan=plan)  # the same nodes: not estimated again
    with pytest.raises(AssertionError, match="estimated again"):  # other parameters: estimated
        age_model(run.model, run.grid, state, _with(nodes, "peeling", resolution=0.3), plan=plan)


def test_simulate_refuses_the_aged_model_before_the_first_frame(tmp_path, capsys):
    src = preset_path("scenarios", "general_degradation")
    scen = tmp_path / "s.toml"
    with open(src, encoding="utf-8") as fh:
        text = fh.read()
    text = text.replace('"../buildings/', f'"{os.path.dirname(src)}/../buildings/')
    scen.write_text(text.replace("resolution = 0.2", "resolution = 0.00001"))
    assert main(["simulate", str(scen), "--frames", "3", "--aged", str(tmp_path / "a.ply")]) == 2
    out = capsys.readouterr()
    assert "peeling: resolution 1e-05 m" in out.err and "frame 1/3" not in out.out


@pytest.mark.parametrize("name", ["general_degradation", "humidity_unprotected", "humidity_wall", "roof_no_beams",
                                  "roof_beams"])
def test_the_shipped_scenarios_fit_a_small_budget(name):
    run = open_scenario(preset_path("scenarios", name))
    nodes = [dataclasses.replace(n, params=dataclasses.replace(n.params, max_memory=0.25))
             if n.type in ("peeling", "deepening") else n for n in run.pipeline.nodes]
    check_aging_budget(run.model, run.grid, nodes)  # a quarter GiB is room enough


@pytest.mark.parametrize("name", ["mudbrick_house", "cga_example", "shed_house", "roof_test"])
def test_the_shipped_buildings_build_within_a_small_budget(name):
    pipeline = load_building(preset_path("buildings", name))
    nodes = [dataclasses.replace(n, params=dataclasses.replace(n.params, max_memory=0.25))
             if hasattr(n.params, "max_memory") else n for n in pipeline.nodes]
    assert build(dataclasses.replace(pipeline, nodes=tuple(nodes)), 1).mesh.n_faces > 0


def test_a_repeat_group_of_tiny_pieces_is_refused_before_it_is_laid_out(tmp_path):
    pipeline = _building(tmp_path, '[[nodes]]\ntype = "subdivide_facade"\ninput = "wall"\n'
                         'sections = [{size = 1.0}, {repeat = [{size = 1e-7}, {size = 1e-7}]}, {size = 1.0}]\n'
                         f'max_memory = {SMALL}\n')
    text, peak = _refused(pipeline, r"nodes\[1\]\.sections")
    assert "memory budget" in text and peak < 64 * 2**20
    # a tiny absolute element beside a floating one repeats about region / (its size + the weight) times: fits
    ok = _building(tmp_path, '[[nodes]]\ntype = "subdivide_facade"\ninput = "wall"\n'
                   'sections = [{repeat = [{size = 1e-7, symbol = "a"}, {size = "~1", symbol = "b"}]}]\n'
                   f'max_memory = {SMALL}\n')
    assert build(ok, 1).mesh.symbol_counts()["b"] == 40 + 40 + 30 + 30 + 40 + 40
