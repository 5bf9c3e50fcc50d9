"""Split arithmetic with CityEngine's CGA semantics (issue 12): absolute, fraction ('x) and floating (~x) sizes,
overflow cut at the scope end, no room for floating sections, sizes of zero or less skipped, repeat patterns."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.errors import GeometryError
from core.grammar.sizes import layout, pattern_counts, repeat_counts, repeat_cuts, section_lengths
from core.schema import Section, Size, parse_size


def sizes(*values):
    return [parse_size(v, positive=False) for v in values]


def test_cga_floating_shares_what_the_absolute_sizes_leave():
    for secs, want in (((2, "~1", 2), [2, 6, 2]), (("~0.5", "~0.1", "~0.2"), [6.25, 1.25, 2.5]),
                       ((3.3, "~3", 5), [3.3, 1.7, 5])):
        lengths, rest = section_lengths(sizes(*secs), np.array([10.0]))
        np.testing.assert_allclose(lengths[0], want, rtol=1e-12)
        assert rest[0] == 0.0


def test_cga_fractions_of_the_scope_leave_the_rest_uncovered():
    lengths, rest = section_lengths(sizes("'0.5", "'0.1", "'0.2"), np.array([10.0]))
    np.testing.assert_allclose(lengths[0], [5, 1, 2])
    np.testing.assert_allclose(rest, [2.0])


def test_nr_is_an_alias_of_tilde():
    assert parse_size("2r") == parse_size("~2") == Size(2.0, True)
    a, _ = section_lengths(sizes("1r", 2, "1r"), np.array([10.0]))
    b, _ = section_lengths(sizes("~1", 2, "~1"), np.array([10.0]))
    assert a.tolist() == b.tolist()


def test_floating_without_room_is_not_created():
    # one facade rule on a 10 m and a 1.5 m wall: 4/2/4, and one cut piece
    lengths, rest = section_lengths(sizes("~1", 2, "~1"), np.array([10.0, 1.5]))
    assert lengths.tolist() == [[4.0, 2.0, 4.0], [0.0, 1.5, 0.0]] and rest.tolist() == [0.0, 0.0]


def test_zero_and_negative_sizes_are_not_generated():
    # CGA reference: {1.5 | -2 | 1.5 | 1.5 | 0 | 1.5} on 5: the yellows are not made, the last green stops at 5
    lengths, rest = section_lengths(sizes(1.5, -2, 1.5, 1.5, 0, 1.5), np.array([5.0]))
    assert lengths.tolist() == [[1.5, 0.0, 1.5, 1.5, 0.0, 0.5]] and rest.tolist() == [0.0]


def test_absolute_repeat_cuts_the_last_chunk():
    n, lengths = pattern_counts(sizes(3), np.array([10.0]), np.array([10.0]))
    offsets, cuts, labels = layout([Section(Size(1.0, True), "", (Section(Size(3.0), "x"),))], np.array([10.0]))
    assert n.tolist() == [4] and cuts.tolist() == [3.0, 6.0, 9.0, 10.0]


def test_floating_repeat_best_count_least_stretching():
    n, lengths = pattern_counts(sizes("~2"), np.array([10.0, 9.0]), np.array([10.0, 9.0]))
    assert n.tolist() == [5, 5]
    np.testing.assert_allclose(lengths[:, 0], [2.0, 1.8])
    n, lengths = pattern_counts(sizes("~2", "~1"), np.array([10.0]), np.array([10.0]))
    assert n.tolist() == [3]
    np.testing.assert_allclose(lengths[0], [20 / 9, 10 / 9])  # 2.222, 1.111: the 2:1 ratio kept


def test_interleaved_repeat_inside_a_split():
    group = Section(Size(1.0, True), "", (Section(Size(1.0, True), "w"), Section(Size(0.2), "p"),
                                          Section(Size(1.0, True), "w")))
    offsets, cuts, labels = layout([Section(Size(1.0), "a"), group, Section(Size(1.0), "a")], np.array([10.0, 3.0]))
    # 10 m: 1 | 4 × (0.9, 0.2, 0.9) | 1
    c0 = cuts[offsets[0]:offsets[1]]
    np.testing.assert_allclose(np.diff(np.r_[0, c0]), [1] + [0.9, 0.2, 0.9] * 4 + [1])
    assert labels[0:offsets[1] + 1].tolist() == [0] + [1, 2, 3] * 4 + [4, 5]
    # 3 m: 1 | (0.4, 0.2, 0.4) | 1
    c1 = cuts[offsets[1]:offsets[2]]
    np.testing.assert_allclose(np.diff(np.r_[0, c1]), [1, 0.4, 0.2, 0.4, 1])


def test_cga_example_2_1r_1r_2_on_10m():
    lengths, rest = section_lengths(sizes(2, "1r", "1r", 2), np.array([10.0]))
    assert lengths.tolist() == [[2.0, 3.0, 3.0, 2.0]] and rest.tolist() == [0.0]


def test_weights_share_the_room_in_proportion():
    # the mudbrick window column: 1r | 0.8 | 2r on a 2.6 m wall
    lengths, _ = section_lengths(sizes("1r", 0.8, "2r"), np.array([2.6]))
    np.testing.assert_allclose(lengths, [[0.6, 0.8, 1.2]])


def test_vectorized_over_scopes():
    lengths, _ = section_lengths(sizes("1r", 0.8, "1r"), np.array([4.0, 5.0, 0.9]))
    np.testing.assert_allclose(lengths, [[1.6, 0.8, 1.6], [2.1, 0.8, 2.1], [0.05, 0.8, 0.05]])


def test_overflowing_absolute_sizes_are_clipped_at_the_scope_end():
    lengths, rest = section_lengths(sizes(2, 3, 4), np.array([6.0, 4.0, 20.0]))
    assert lengths.tolist() == [[2.0, 3.0, 1.0], [2.0, 2.0, 0.0], [2.0, 3.0, 4.0]]
    assert rest.tolist() == [0.0, 0.0, 11.0]


def test_repeat_last_chunk_takes_the_remainder():
    n, step = repeat_counts(np.array([10.0, 6.0, 1.0, 0.0]), Size(3.0))
    assert n.tolist() == [4, 2, 1, 1] and step.tolist() == [3.0] * 4
    offsets, cuts = repeat_cuts(np.array([10.0, 6.0, 1.0, 0.0]), n, step)
    assert offsets.tolist() == [0, 3, 4, 4, 4] and cuts.tolist() == [3.0, 6.0, 9.0, 3.0]


def test_repeat_without_sliver_when_the_size_divides_up_to_rounding():
    n, _ = repeat_counts(np.array([2.6]), Size(0.26))
    assert n.tolist() == [10]


def test_floating_repeat_picks_the_best_count_and_stretches():
    n, step = repeat_counts(np.array([10.0, 9.0, 1.0]), Size(3.0, relative=True))
    assert n.tolist() == [3, 3, 1]
    np.testing.assert_allclose(step, [10 / 3, 3.0, 1.0])
    n, step = repeat_counts(np.array([11.0]), Size(3.0, relative=True))
    assert n.tolist() == [4] and step[0] == pytest.approx(2.75)  # |2.75 - 3| < |3.67 - 3|


def test_repeat_by_count():
    n, step = repeat_counts(np.array([10.0, 4.0]), None, count=4)
    assert n.tolist() == [4, 4] and step.tolist() == [2.5, 1.0]


def test_repeat_budget_guard():
    with pytest.raises(GeometryError, match="pieces"):
        repeat_counts(np.array([1000.0]), Size(1e-6))


size_st = st.one_of(st.floats(0.01, 20.0).map(Size), st.floats(0.1, 5.0).map(lambda w: Size(w, True)),
                    st.floats(-2.0, 0.0).map(Size), st.floats(0.01, 1.0).map(lambda f: Size(f, fraction=True)))


@settings(max_examples=300, deadline=None)
@given(secs=st.lists(size_st, min_size=1, max_size=8),
       extent=st.lists(st.one_of(st.just(0.0), st.floats(1e-6, 100.0)), min_size=1, max_size=5))
def test_split_arithmetic_properties(secs, extent):
    extent = np.array(extent)
    lengths, rest = section_lengths(secs, extent)
    assert (lengths >= 0).all() and (rest >= 0).all()
    # the sections and the remainder tile the scope exactly
    np.testing.assert_allclose(lengths.sum(axis=1) + rest, extent, rtol=1e-12, atol=1e-12)
    for i, s in enumerate(secs):
        if s.value <= 0:
            assert (lengths[:, i] == 0).all()
    nominal = np.array([[0.0 if s.relative or s.value <= 0 else s.value * (e if s.fraction else 1.0)
                         for s in secs] for e in extent])
    room = extent - nominal.sum(axis=1)
    floating = [i for i, s in enumerate(secs) if s.relative and s.value > 0]
    wsum = sum(secs[i].value for i in floating)
    for k in range(len(extent)):
        if floating and room[k] > 1e-9 * max(extent[k], 1e-300):
            # floating sections share the room by weight; nothing is left uncovered
            for i in floating:
                assert lengths[k, i] == pytest.approx(room[k] * secs[i].value / wsum, rel=1e-9, abs=1e-12)
            assert rest[k] == 0.0
        else:
            # no room: floating pieces are not created; the others are cut at the scope end
            for i in floating:
                assert lengths[k, i] == 0.0
            before = np.cumsum(np.r_[0.0, nominal[k]])[:-1]
            np.testing.assert_allclose(lengths[k], np.clip(extent[k] - before, 0, nominal[k]), atol=1e-9)


@settings(max_examples=300, deadline=None)
@given(extent=st.lists(st.floats(0.0, 50.0), min_size=1, max_size=5), size=st.floats(0.05, 10.0),
       floating=st.booleans())
def test_repeat_properties(extent, size, floating):
    extent = np.array(extent)
    n, step = repeat_counts(extent, Size(size, floating))
    offsets, cuts = repeat_cuts(extent, n, step)
    assert (n >= 1).all() and (np.diff(offsets) == n - 1).all()
    for i in range(len(extent)):
        c = cuts[offsets[i]:offsets[i + 1]]
        chunks = np.diff(np.concatenate([[0.0], c, [extent[i]]]))
        assert (chunks > 0).all() or extent[i] == 0
        np.testing.assert_allclose(chunks.sum(), extent[i])
        if floating:
            np.testing.assert_allclose(chunks, extent[i] / n[i])
            # no other count fits the size better
            for m in (n[i] - 1, n[i] + 1):
                if m >= 1:
                    assert abs(extent[i] / m - size) >= abs(extent[i] / n[i] - size) - 1e-12
        else:
            np.testing.assert_allclose(chunks[:-1], size)
            assert chunks[-1] <= size * (1 + 1e-9)


def test_repeat_of_a_fraction_of_the_scope():
    n, step = repeat_counts(np.array([10.0, 4.0]), Size(0.3, fraction=True))
    assert n.tolist() == [4, 4] and step.tolist() == pytest.approx([3.0, 1.2])
    n, _ = repeat_counts(np.array([10.0]), Size(0.25, fraction=True))
    assert n.tolist() == [4]
