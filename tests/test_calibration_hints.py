"""The calibration proof's shortcuts change its time, never its verdict.

A search over the box's scale hands each proof the D-scalings of the box before it: they are a guide,
and whatever scalings a proof uses, its certificate is the eigenvalue check at them. The guide's
frequency-grid norm is one batched computation, the same numbers as the per-point loop it replaced.
"""

import math

import numpy as np
import pytest
from vfcert.certify.realloop.calibration import (
    _blocks,
    _brl_check,
    _hinf_estimate,
    nominal_jacobian,
    perturbation_bound,
    proof_scalings,
    prove_box,
)

from vfcert.camera import grid_features

PO = grid_features()
PD = np.array([0.0, 0.0, 1.0])
I6, I3 = np.eye(6), np.eye(3)


@pytest.mark.parametrize("discrete", [False, True])
def test_the_batched_grid_norm_is_the_per_point_loop(discrete):
    rng = np.random.default_rng(3)
    M = rng.normal(size=(12, 12))
    M = M - (np.abs(np.linalg.eigvals(M)).max() + 1) * np.eye(12) if not discrete else \
        0.9 * M / np.abs(np.linalg.eigvals(M)).max()
    E, F = rng.normal(size=(12, 5)), rng.normal(size=(4, 12))
    pts = (np.exp(1j * np.linspace(0.0, math.pi, 300)) if discrete else
           1j * np.concatenate([[0.0], np.logspace(-3, 4, 300)]))
    loop = max(np.linalg.norm(F @ np.linalg.solve(z * np.eye(12) - M, E), 2) for z in pts)
    assert _hinf_estimate(M, E, F, discrete) == pytest.approx(loop, rel=1e-12)


def test_scalings_from_multipliers_are_their_normalised_square_roots():
    rec = {"small_gain": {"continuous": {"multipliers": [4.0, 16.0, 1.0]}, "camera": {"scalings": [1.0, 3.0, 0.5]}}}
    assert proof_scalings(rec) == {"continuous": [1.0, 2.0, 0.5], "camera": [1.0, 3.0, 0.5]}
    assert proof_scalings({"proven": False, "reason": "x"}) == {}


@pytest.mark.parametrize("frame_rate", [None, 100.0])
def test_a_hint_changes_the_route_never_the_verdict(frame_rate):
    Kc, Ke = 24 * I6, 2.4 * I6
    box = (0.02 * 0.02, 0.002 * 0.02)  # x0.02 of the default box: proven, by the blocks scaled against each other
    plain = prove_box(Kc, Ke, PD, I3, PO, *box, frame_rate, 1)
    assert plain["proven"]
    hint = proof_scalings(plain)
    hinted = prove_box(Kc, Ke, PD, I3, PO, *box, frame_rate, 1, hint)
    assert hinted["proven"]
    # the hinted certificate re-derived here from its printed scalings, by its own eigenvalue check
    cont = hinted["small_gain"]["continuous"]
    if "scalings" in cont:
        A0, G0, L0 = nominal_jacobian(Kc, Ke, PD, I3)
        blocks = _blocks(Ke, G0, L0, perturbation_bound(Ke, PD, I3, PO, *box)["W_inv"])
        d = cont["scalings"]
        E = np.hstack([hinted["bounds"][k] * blocks[k][0] / dk for k, dk in zip(blocks, d)])
        F = np.vstack([blocks[k][1] * dk for k, dk in zip(blocks, d)])
        assert _brl_check(A0, E, F, False)["verified"]
    # absurd hints: the proof falls back to its own search and still closes
    bad = {"continuous": [1.0, 1e6, 1e-6], "camera": [1.0, 1e-6, 1e6]}
    assert prove_box(Kc, Ke, PD, I3, PO, *box, frame_rate, 1, bad)["proven"]
    # and a box the small gain does not close (x0.038: the bounds hold, the S-procedure has no solution) stays
    # unproven with the proven box's hint: the hint is checked, never trusted
    big = (0.02 * 0.038, 0.002 * 0.038)
    rec = prove_box(Kc, Ke, PD, I3, PO, *big, frame_rate, 1, hint)
    assert not rec["proven"] and rec["reason"].startswith("continuous"), rec.get("reason")
