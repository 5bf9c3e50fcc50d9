"""core.geom.hashing: the splitmix64 mixer, row hashes and exact grouping of equal rows."""

import numpy as np

from core.geom import hashing


def test_splitmix64_is_the_reference_sequence():
    # the first outputs of splitmix64 seeded with 0 (Vigna's reference implementation)
    state = np.uint64(0) + hashing.GOLDEN * np.arange(1, 4, dtype=np.uint64)
    out = hashing.mix64(state.copy())
    assert out.tolist() == [0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4, 0x06C45D188009454F]
    assert np.array_equal(hashing.splitmix64(state - hashing.GOLDEN), out)


def test_repeated_rows_and_member_agree_with_unique():
    rng = np.random.default_rng(5)
    keys = rng.integers(0, 6, size=(400, 3))
    idx, starts = hashing.repeated_rows(keys)
    _, inv, cnt = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    assert sorted(idx.tolist()) == np.flatnonzero(cnt[inv] >= 2).tolist()
    groups = np.split(idx, starts[1:])
    assert all(len(set(inv[g].tolist())) == 1 for g in groups)
    assert len({int(inv[g[0]]) for g in groups}) == len(groups) == int((cnt >= 2).sum())
    values = rng.integers(0, 1 << 40, 1000)
    members = np.unique(values[::7])
    assert np.array_equal(hashing.member(values, members), np.isin(values, members))


def test_group_rows_survives_hash_collisions(monkeypatch):
    keys = np.array([[1, 2, 3], [1, 2, 3], [4, 5, 6], [7, 8, 9], [4, 5, 6]])
    expected = hashing.group_rows(keys)
    monkeypatch.setattr(hashing, "hash_rows", lambda k: np.zeros(len(k), np.int64))  # every row collides
    inverse, first = hashing.group_rows(keys)
    assert np.array_equal(keys[first][inverse], keys)
    same = inverse[:, None] == inverse[None, :]
    assert len(first) == 3 and np.array_equal(same, expected[0][:, None] == expected[0][None, :])


def test_row_hash_does_not_collide_on_lattice_keys():
    r = np.arange(-40, 40) * 10_000  # structured keys like the weld's lattice indices
    keys = np.stack(np.meshgrid(r, r, r, indexing="ij"), axis=-1).reshape(-1, 3)
    assert len(np.unique(hashing.hash_rows(keys))) == len(keys)
    bits = (np.arange(len(keys))[:, None] * np.array([0.1, 0.25, 3.0]) + 0.0).view(np.int64)  # float bit patterns
    assert len(np.unique(hashing.hash_rows(bits))) == len(keys)
