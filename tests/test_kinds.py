"""The generic suite every registered certificate kind passes (one instance per kind).

A new kind is one module in ``certify/kinds/``, one entry in ``KINDS`` and, through
the parametrisation below, this suite: the linear floor lies below it, its test holds
at its gamma and fails just below (its resolution), and its stored form re-verifies.
"""

import json

import numpy as np
import pytest

from vfcert.certify.certificate import certify_gains, context_of
from vfcert.certify.kinds import KINDS, CertificateKind
from vfcert.certify.sampled.bracket import Camera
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
    if kind.channel == "n" and cert.invariance != "exact":  # the measurement channel needs an exact K_e
        assert not bound.available and "diag(K_ep, k I3)" in bound.status
        return
    assert bound.available, bound.status
    # the linear floor lies below every kind of its channel (and is the floor itself)
    if kind.channel == "w":
        assert cert.gamma_linear <= bound.gamma * (1 + 1e-12)
    else:
        assert bound.data["gamma_n_linear"] <= bound.gamma * (1 + 1e-12) and bound.gamma >= 1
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
    assert {k.channel for k in KINDS.values()} == {"w", "n"}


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


class Dummy(CertificateKind):
    """A fifth kind, registered as the README says: Theorem 2's storage at twice its gamma."""

    name = "dummy"
    label = "γ dummy"
    storage = True
    line_style = "--"

    def _P(self, ctx, gamma):
        from vfcert.certify.model import P
        return P(ctx.K_c, ctx.K_e_certified, ctx.p_d, gamma)

    def compute(self, ctx, bounds):
        from vfcert.certify.checks import lambda_min
        from vfcert.certify.kinds import Bound
        t2 = bounds["theorem2"]
        if t2.gamma is None:
            return Bound(self.name, None, None, "unavailable: no Theorem 2 gamma", {})
        g = 2.0 * t2.gamma
        return Bound(self.name, g, lambda_min(self._P(ctx, g)), "verified", {})

    def holds(self, ctx, gamma, data):
        from vfcert.certify.checks import lambda_min
        return lambda_min(self._P(ctx, gamma)) >= 0

    def margin_at(self, ctx, gamma, data):
        from vfcert.certify.checks import lambda_min
        return lambda_min(self._P(ctx, gamma))

    def storage_weights(self, bound):
        return np.ones(4)


def test_a_new_kind_reaches_every_consumer(monkeypatch, tmp_path, capsys):
    from vfcert.commands import main
    import vfcert
    monkeypatch.setitem(KINDS, "dummy", Dummy())
    # the gamma table and JSON
    assert main(["gamma", "--pd", "0", "0", "1", "--kc", "24", "--ke", "2.4", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["gamma_dummy"] == pytest.approx(2 * out["gamma_theorem2"])
    assert main(["gamma", "--pd", "0", "0", "1", "--kc", "24", "--ke", "2.4"]) == 0
    assert "gamma_dummy" in capsys.readouterr().out
    # gain files in every format, and check
    d = vfcert.design(PD, "scalar", vfcert.Limits(kc_max=24, ke_max=2.4))
    for ext in (".json", ".yaml", ".mat", ".npz", ".csv"):
        path = d.save(tmp_path / f"g{ext}")
        assert vfcert.GainSet.load(path).certificate.gamma("dummy") == d.certificate.gamma("dummy")
        assert main(["check", str(path), "--json"]) == 0
        assert "gamma_dummy" in json.loads(capsys.readouterr().out)
    assert "gamma_dummy" in (tmp_path / "g.yaml").read_text() and "gamma_dummy" in (tmp_path / "g.csv").read_text()
    # simulate's L2 slack
    assert main(["simulate", "--kc", "24", "--ke", "2.4", "--duration", "0.3", "--quiet", "--json"]) == 0
    assert "l2_min_slack_dummy" in json.loads(capsys.readouterr().out)
    # the report's table and figures
    from vfcert.reports.fmt import continuous_kinds, summary_headers
    assert "dummy" in continuous_kinds() and "γ dummy" in summary_headers()
    # the Monte-Carlo summary
    from vfcert.sim.montecarlo import montecarlo_spec, run_montecarlo, summarise_montecarlo
    content = json.loads((tmp_path / "g.json").read_text())
    pytest.importorskip("pyarrow")
    ds, _ = run_montecarlo(str(tmp_path / "mc"), montecarlo_spec(content, 2, duration=0.2), 2, workers=1,
                           progress=False)
    assert "l2_held_dummy" in summarise_montecarlo(ds)


def test_sigma_response_is_the_singular_values_of_the_frequency_response_at_each_frequency():
    # one batched evaluation against the definition, point by point, and the DC value against K^-1 E0
    from vfcert.certify.kinds.linear import linearised_system, sigma_response
    from vfcert.certify.model import E0, K
    Km = K(np.diag([24, 20, 30, 24, 24, 18.0]), np.diag([2.4, 3, 2, 2.4, 5, 2.4]), [0.05, -0.02, 0.9])
    w = np.logspace(-2, 3, 9)
    sys_ = linearised_system(Km)
    loop = np.array([np.linalg.svd(sys_(1j * x), compute_uv=False) for x in w])
    assert np.abs(sigma_response(Km, w) - loop).max() <= 1e-12 * loop.max()
    dc = np.linalg.svd(np.linalg.solve(Km, E0()), compute_uv=False)
    assert sigma_response(Km, [0.0])[0] == pytest.approx(dc, rel=1e-10)
