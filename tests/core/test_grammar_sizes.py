"""Split arithmetic: relative sizes, clipping of absolute sizes, repeat remainders, floating repeats."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.errors import GeometryError, ProcAgeError
from core.grammar.sizes import NoRoomError, repeat_counts, repeat_cuts, section_lengths
from core.schema import Size, parse_size


def sizes(*values):
    return [parse_size(v) for v in values]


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


def test_relative_size_without_room_is_an_error():
    with pytest.raises(NoRoomError) as exc:
        section_lengths(sizes(2, "1r", 3), np.array([10.0, 5.0, 4.0]))
    assert exc.value.scopes.tolist() == [1, 2] and exc.value.absolute == 5.0
    assert isinstance(exc.value, ProcAgeError)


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


size_st = st.one_of(st.floats(0.01, 20.0).map(Size), st.floats(0.1, 5.0).map(lambda w: Size(w, True)))


@settings(max_examples=300, deadline=None)
@given(secs=st.lists(size_st, min_size=1, max_size=8), extent=st.lists(st.floats(0.0, 100.0), min_size=1, max_size=5))
def test_split_arithmetic_properties(secs, extent):
    extent = np.array(extent)
    absolute = sum(s.value for s in secs if not s.relative)
    rel = [s for s in secs if s.relative]
    try:
        lengths, rest = section_lengths(secs, extent)
    except NoRoomError as exc:
        assert rel and (extent[exc.scopes] - absolute <= 1e-9 * np.maximum(extent[exc.scopes], 1e-300)).all()
        return
    assert (lengths >= 0).all()
    # the sections and the remainder tile the scope exactly
    np.testing.assert_allclose(lengths.sum(axis=1) + rest, extent, rtol=1e-12, atol=1e-12)
    for i, s in enumerate(secs):
        if rel:
            if s.relative:
                wsum = sum(r.value for r in rel)
                np.testing.assert_allclose(lengths[:, i], (extent - absolute) * s.value / wsum, rtol=1e-12)
            else:
                assert (lengths[:, i] == s.value).all()
        else:
            before = sum(x.value for x in secs[:i])
            np.testing.assert_allclose(lengths[:, i], np.clip(extent - before, 0, s.value), atol=1e-12)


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
