"""The thick-part search's proofs beyond its own range, derived through a chain of
bases (:meth:`linkcad.collision.joint_ccd.ContactSearch.proof_above`, ``proof_below``),
held to full sweeps of the same rows; and which rows count as moved."""

import numpy as np
import pytest
from conftest import move_sequence

from linkcad.collision import joint_ccd as jc
from linkcad.optimize import problem as samples
from linkcad.presets import load_hardware

HW = load_hardware("m3")


@pytest.fixture(scope="module")
def sphere_chain():
    """A chain of sphere samples at 400 mm with M3, each built on the one before (as an
    annealing chain's length samples are), depth growing to the cap."""
    import linkcad

    d = linkcad.design("sphere", size=400, hardware="m3")
    problem = samples.Problem(d.mesh, d.graph, d.linkage, HW)
    start = samples.initial_sample(problem, "ratio")
    walk = move_sequence(problem, start, 200, seed=11, keep=1.0, node_share=0.5,
                         node_step=0.1, length_step=0.05, until=13)
    chain = [start] + [new for _, new in walk]
    return problem, chain


def _first_from(search, model, start, p1):
    """The earliest contact past ``start`` by the search's own proofs below (chained)."""
    b = start
    while b < p1:
        to, hits = search.proof_below(model, b, p1)
        if len(hits):
            return jc._earliest(hits)
        b = to
    return np.inf, -1, -1


def test_derived_proofs_equal_full_sweeps_along_a_chain(sphere_chain, monkeypatch):
    """Each sample's proofs below its range (from its end to alpha 0) and above it
    (0.05 rad more open) equal a full sweep of its rows: the same first contact below,
    the same pairs meeting above at the same phi. They are derived from the parents'
    proofs (counted), not swept afresh, through chains deeper than one base."""
    problem, chain = sphere_chain
    model = problem.joints
    made = {"derived": 0}
    derive = jc.ContactSearch._derive

    def spy(self, *a, **k):
        got = derive(self, *a, **k)
        made["derived"] += got is not None
        return got

    monkeypatch.setattr(jc.ContactSearch, "_derive", spy)
    assert max(s.contact.depth for s in chain) >= 4
    checked_above = 0
    assert sum(s.contact.parent is not None for s in chain[1:]) >= 0.7 * (len(chain) - 1)
    for s in chain[1:]:
        S = s.contact
        p1 = np.pi / 2
        got = _first_from(S, model, S.end, p1)
        _, full = jc._sweep_range(S.rows, model, S.end, p1, jc.INTERVALS, None)
        want = jc._earliest(full)
        assert np.isfinite(got[0]) == np.isfinite(want[0])
        if np.isfinite(want[0]):
            assert got[0] == pytest.approx(want[0], abs=1e-9) and got[1:] == want[1:]
        hits = S.proof_above(model, S.p0 - 0.05)
        if hits is None:
            continue
        lo = S.above[0]
        end, full = jc._sweep_range(S.rows, model, lo, S.p0, 1, None)
        if end < S.p0:
            continue  # (the full sweep overflowed its buffer: nothing to compare)
        a = {(int(i), int(j)): phi for phi, i, j in hits}
        b = {(int(i), int(j)): phi for phi, i, j in jc._first_of_each(full)}
        assert a.keys() == b.keys()
        assert all(a[k] == pytest.approx(b[k], abs=1e-9) for k in a)
        checked_above += 1
    assert checked_above >= 6
    assert made["derived"] >= len(chain)


def test_a_chain_found_the_full_searchs_contact(sphere_chain):
    """Every sample of the chain (its contact found on its base) has the full search's."""
    problem, chain = sphere_chain
    for s in chain[1:]:
        z = problem.joints.layer_rows(s.linkage)
        floor = s.detector.earliest()[0]
        full = jc.earliest_joint_contact(s.linkage, problem.joints, floor=floor, bar_z=z)
        assert (full[0] is None) == (s.alpha is None or s.alpha == floor)
        if full[0] is not None and (floor is None or full[0] > floor):
            assert s.alpha == pytest.approx(full[0], abs=1e-9)


def test_rounding_is_not_a_move(sphere_chain):
    """Rows that differ by rounding (1e-13 of their reach) are the same rows, so their
    proofs are kept; a row moved by a micrometre (1e-3 mm here) is moved, and its boxes with it; the
    compiled comparison equals its numpy twin."""
    _, chain = sphere_chain
    S = chain[-1].contact
    st = list(S.rows)
    reach = float(np.abs(st[1]).max())
    rng = np.random.default_rng(0)
    st[1] = st[1] + rng.uniform(-1e-13, 1e-13, st[1].shape) * reach
    st[0] = st[0] + rng.uniform(-1e-13, 1e-13, st[0].shape) * reach
    moved, _ = S.moved(tuple(st))
    assert not moved.any()
    k = 7
    st[2] = st[2].copy()
    st[2][k, 1] += 1e-3
    moved, _ = S.moved(tuple(st))
    twin, _ = S.moved(tuple(st), compiled=False)
    assert np.array_equal(moved, twin)
    K, seg = st[8], st[5]
    touching = np.flatnonzero((seg[:, 0] == k) | (seg[:, 1] == k)) + K
    assert moved[k] and moved[touching].all() and moved.sum() == 1 + len(touching)


def test_key_tables_find_what_the_sorted_search_finds():
    """The compiled correspondence looks keys up in a table and inverts the box map by
    a scatter; both equal :func:`joint_ccd._index`'s sort and search, keys gone, new
    and shuffled; with a repeated, negative or far-out key the table steps aside."""
    rng = np.random.default_rng(5)
    for trial in range(40):
        old = rng.permutation(1000)[:rng.integers(1, 400)].astype(np.int64)
        new = old.copy()
        k = rng.integers(0, len(new), max(1, len(new) // 5))
        new[k] = rng.integers(0, 1500, len(k))  # some gone, some new, maybe repeated
        new = rng.permutation(new)
        t = jc.key_table(old)
        assert t is not None
        b = jc.lookup(t, new)
        assert np.array_equal(b, jc._index(old, new))
        now = jc.inverse(b, len(old))
        if len(np.unique(new[b >= 0])) == np.count_nonzero(b >= 0):
            assert np.array_equal(now, jc._index(new, old))
        else:  # a new key twice: the scatter cannot say which is first
            assert now is None
    assert jc.key_table(np.array([3, 5, 3])) is None
    assert jc.key_table(np.array([-1, 2])) is None
    assert jc.key_table(np.array([0, 10 ** 9])) is None
    assert np.array_equal(jc.lookup(jc.key_table(np.array([4, 1])), np.array([1, 9, -3, 4])),
                          [1, -1, -1, 0])
