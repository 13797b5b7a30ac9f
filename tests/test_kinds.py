"""The generic suite every registered certificate kind passes (one instance per kind).

A new kind is one module in ``certify/kinds/``, one entry in ``KINDS`` and, through
the parametrisation below, this suite: the linear floor lies below it, its test holds
at its gamma and fails just below (its resolution), and its stored form re-verifies.
"""

import json

import numpy as np
import pytest

from vfcert.certify.certificate import certify_gains, context_of
from vfcert.certify.kinds import KINDS
from vfcert.certify.sampled import Camera
from vfcert.errors import GainFileError

PD = [0.0, 0.0, 1.0]
CASES = {
    "paper 24/2.4": (24 * np.eye(6), 2.4 * np.eye(6), [0.0, 0.0, 1.0]),
    "diagonal off-axis": (np.diag([30, 28, 25, 12, 12, 20.0]), np.diag([8, 8, 14, 18, 18, 18.0]), [0.1, -0.2, 1.2]),
    "isotropic floor": (np.diag([30, 30, 30, 15, 15, 15.0]), np.diag([5, 5, 5, 6, 9, 12.0]), [0.0, 0.1, 0.9]),
}
CAMERA = Camera(60, 0)


@pytest.fixture(scope="module")
def certificates():
    return {name: certify_gains(*args, camera=CAMERA) for name, args in CASES.items()}


@pytest.mark.parametrize("kind_name", list(KINDS))
@pytest.mark.parametrize("case", list(CASES))
def test_kind(kind_name, case, certificates):
    kind = KINDS[kind_name]
    cert = certificates[case]
    bound = cert.bounds[kind_name]
    ctx = context_of(*CASES[case], camera=CAMERA)
    assert bound.available, bound.status
    # the linear floor lies below every kind (and is the floor itself)
    assert cert.gamma_linear <= bound.gamma * (1 + 1e-12)
    # the kind's own test holds at its gamma and fails just below it
    assert kind.holds(ctx, bound.gamma, bound.data)
    assert not kind.holds(ctx, bound.gamma * (1 - kind.resolution), bound.data)
    if bound.margin is not None:
        assert bound.margin >= 0 and kind.margin_at(ctx, bound.gamma, bound.data) == pytest.approx(bound.margin)
    # the stored form re-verifies to the same bound, and an edited gamma below it is refused
    stored = json.loads(json.dumps(bound.to_dict(), allow_nan=False))
    again = kind.verify_stored(ctx, stored, "t")
    assert again.gamma == bound.gamma
    stored["gamma"] = bound.gamma * (1 - 10 * kind.resolution)
    with pytest.raises(GainFileError):
        kind.verify_stored(ctx, stored, "t")


def test_registry_shape():
    for name, kind in KINDS.items():
        assert kind.name == name and kind.label and kind.resolution > 0
    assert list(KINDS)[:2] == ["theorem2", "tight"]  # tight uses theorem2's bound


def test_tight_unavailable_leaves_the_others(monkeypatch):
    # graceful degradation: an optional kind whose solver fails is marked, the others stand
    import vfcert.certify.kinds.tight as tight
    from vfcert.errors import SolverError

    def broken(*a, **k):
        raise SolverError("tight certificate: solver status optimal_inaccurate, not optimal")
    monkeypatch.setattr(tight, "solve_tight", broken)
    cert = certify_gains(24, 2.4, PD)
    assert cert.gamma_tight is None and cert.bounds["tight"].status.startswith("unavailable: ")
    assert cert.gamma_theorem2 == pytest.approx(0.6020290852, abs=5e-11) and cert.verified
