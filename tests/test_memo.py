"""Results reused within a process: the memos' keys, and no stale hit.

A memo answers a repeated question from memory; its key must hold everything the answer
depends on. Each test here asks through the memo at two inputs that differ in one thing only
(the pose, the layout, the image, the gains), and checks both answers against fresh ones
computed with every memo emptied: a key that forgot that thing would hand back the first
answer for the second.
"""

import numpy as np
import pytest

from vfcert.camera import grid_features
from vfcert.certify.model import E0, K
from vfcert.certify.noise import E_n
from vfcert.certify.realloop import lmi
from vfcert.certify.checks import sym
from vfcert.memo import Memo, clear_all, key
from vfcert.sim.calibration.search import first_order_directions, growth_rate
from vfcert.sim.roa.analysis import _sampled_visible
from vfcert.sim.roa.sampled import sampled_n_ratio

PD = np.array([0.0, 0.0, 1.0])
PO = grid_features()


def _fresh(fn, *args):
    clear_all()
    return fn(*args)


def test_keys_tell_apart_what_equality_would_merge():
    assert key(0.0) != key(-0.0)  # equal as numbers, different bits
    assert key(np.zeros(3)) != key(np.zeros((3, 1)))  # same bytes, another shape
    assert key(np.zeros(3)) != key(np.zeros(3, dtype=np.float32))
    assert key(1) != key(1.0) and key(True) != key(1)
    assert key(None, (1.0, 2.0)) == key(None, [1.0, 2.0])
    assert key(np.arange(3.0)) == key(np.arange(3.0).copy())
    with pytest.raises(TypeError):
        key(object())


def test_memo_is_bounded_and_counts():
    m = Memo(2)
    assert [m.get(("a",), lambda: 1), m.get(("b",), lambda: 2), m.get(("a",), lambda: 99)] == [1, 2, 1]
    assert (m.hits, m.misses) == (1, 2)
    m.get(("c",), lambda: 3)
    assert len(m) == 2 and m.get(("a",), lambda: 4) == 4  # the oldest went first


def test_sampled_ratio_is_per_pose_and_layout():
    c = 2e-3
    other_pose, other_layout = np.array([0.05, 0.0, 1.2]), PO * 1.5
    clear_all()
    got = [sampled_n_ratio(c, p, np.eye(3), po, samples=300, seed=2) for p, po in
           ((PD, PO), (other_pose, PO), (PD, other_layout), (PD, PO))]
    want = [_fresh(sampled_n_ratio, c, p, np.eye(3), po, 300, 2) for p, po in
            ((PD, PO), (other_pose, PO), (PD, other_layout))]
    for (r, pt), (r0, pt0) in zip(got, want + want[:1]):
        assert r == r0 and all(np.array_equal(a, b) for a, b in zip(pt, pt0))
    assert len({r for r, _ in got}) == 3  # the three inputs answer differently
    # the level, the samples and the seed are in the key too
    clear_all()
    r1 = sampled_n_ratio(c, PD, np.eye(3), PO, samples=300, seed=2)[0]
    assert sampled_n_ratio(1.5 * c, PD, np.eye(3), PO, samples=300, seed=2)[0] == \
        _fresh(sampled_n_ratio, 1.5 * c, PD, np.eye(3), PO, 300, 2)[0] != r1
    assert sampled_n_ratio(c, PD, np.eye(3), PO, samples=300, seed=3)[0] == \
        _fresh(sampled_n_ratio, c, PD, np.eye(3), PO, 300, 3)[0]


def test_a_returned_point_is_the_callers_own():
    clear_all()
    _, pt = sampled_n_ratio(2e-3, PD, np.eye(3), PO, samples=300, seed=2)
    keep = [a.copy() for a in pt]
    for a in pt:
        a[:] = 7.0
    _, again = sampled_n_ratio(2e-3, PD, np.eye(3), PO, samples=300, seed=2)
    assert all(np.array_equal(a, b) for a, b in zip(again, keep))


def test_sampled_visibility_is_per_image_and_depth():
    c = 2e-3  # in view in a VGA image, not in a smaller one
    args = dict(R_d=np.eye(3), po=PO, lam=800.0, z_min=0.1, samples=200, seed=0)
    clear_all()
    big = _sampled_visible(c, PD, image_size=(640.0, 480.0), **args)
    small = _sampled_visible(c, PD, image_size=(300.0, 240.0), **args)
    assert big == (True, None) and small == (False, "image")
    clear_all()
    assert _sampled_visible(c, PD, image_size=(300.0, 240.0), **args) == small
    deep = _sampled_visible(c, PD, image_size=None, **{**args, "z_min": 0.95})
    assert deep == (False, "depth") and _sampled_visible(c, PD, image_size=None, **args)[0]


def test_growth_rate_is_per_gain_set_and_camera():
    lay = np.zeros(PO.shape)
    lay[0] = [0.002, -0.002, 0.002]
    sets = [(24 * np.eye(6), 2.4 * np.eye(6)), (72 * np.eye(6), 24 * np.eye(6))]
    clear_all()
    got = [growth_rate(kc, ke, PD, np.eye(3), PO, 0.02, lay, 30.0, 1)["growth_rate"] for kc, ke in sets]
    got.append(growth_rate(*sets[0], PD, np.eye(3), PO, 0.02, lay, 60.0, 1)["growth_rate"])
    got.append(growth_rate(*sets[0], PD, np.eye(3), PO, -0.02, lay, 30.0, 1)["growth_rate"])
    want = [_fresh(growth_rate, kc, ke, PD, np.eye(3), PO, 0.02, lay, 30.0, 1)["growth_rate"] for kc, ke in sets]
    want.append(_fresh(growth_rate, *sets[0], PD, np.eye(3), PO, 0.02, lay, 60.0, 1)["growth_rate"])
    want.append(_fresh(growth_rate, *sets[0], PD, np.eye(3), PO, -0.02, lay, 30.0, 1)["growth_rate"])
    assert got == want and len(set(got)) == 4
    # a hit hands out its own dict: the caller may change it
    rec = growth_rate(*sets[0], PD, np.eye(3), PO, 0.02, lay, 30.0, 1)
    rec["growth_rate"] = 123.0
    assert growth_rate(*sets[0], PD, np.eye(3), PO, 0.02, lay, 30.0, 1)["growth_rate"] == want[0]


def test_first_order_directions_are_per_pose_and_layout():
    clear_all()
    a = first_order_directions(PD, np.eye(3), PO)
    b = first_order_directions(PD, np.eye(3), PO * np.array([1.0, 2.0, 1.0]))
    c = first_order_directions(np.array([0.3, 0.0, 1.0]), np.eye(3), PO)
    for got, args in ((a, (PD, np.eye(3), PO)), (b, (PD, np.eye(3), PO * np.array([1.0, 2.0, 1.0]))),
                      (c, (np.array([0.3, 0.0, 1.0]), np.eye(3), PO))):
        assert all(np.array_equal(x, y) for x, y in zip(got, _fresh(first_order_directions, *args)))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))


@pytest.mark.parametrize("kc, ke, pd", [(24.0, 2.4, PD), (72.0, 24.0, PD), (10.0, 3.0, np.array([0.1, 0, 1.2]))])
def test_batched_multiplier_grids_equal_the_loops_bit_for_bit(kc, ke, pd):
    """The decay and local-gain conditions evaluate their tau grids in one call: the same numbers as one by one."""
    Km, En = K(kc * np.eye(6), ke * np.eye(6), pd), E_n(ke * np.eye(6))
    for rho in (1e-12, 0.01, 0.3, 2.0):
        for nb in (None, 0.01 * np.eye(6) + 0.001):
            loop = [float(np.linalg.eigvalsh(sym(lmi.decay_matrix(Km, En, rho, t, nb)))[0]) for t in lmi._TAUS]
            batch = np.linalg.eigvalsh(lmi._decay_matrices(Km, En, rho, lmi._TAUS, nb))[:, 0]
            assert loop == batch.tolist()
        assert lmi._gammas_at(Km, E0(), En, rho, lmi._TAUS) == [lmi._gamma_at(Km, E0(), En, rho, t)
                                                              for t in lmi._TAUS]
