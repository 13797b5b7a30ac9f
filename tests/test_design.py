"""Design SDPs: agreement with the closed form, limits, objectives, infeasibility reasons."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from vfcert.certify import gamma_theorem2
from vfcert.certify import Limits, design, check_limits
from vfcert.errors import InfeasibleLimitsError, InvalidInputError, NotCertifiableError
from vfcert.certify.model import K
from conftest import PAPER_PD

I6 = np.eye(6)


@pytest.mark.parametrize("structure", ["scalar", "diagonal", "block", "full"])
def test_upper_bounds_only_give_the_bounds(structure):
    # K is monotone in the gains: with upper bounds alone the best gains are the bounds
    d = design(PAPER_PD, structure, Limits(kc_max=24, ke_max=2.4))
    exact = gamma_theorem2(24 * I6, 2.4 * I6, PAPER_PD)
    assert d.gamma == pytest.approx(exact, rel=1e-6)
    assert d.gamma >= exact * (1 - 1e-12)  # never below the best possible
    assert d.certificate.verified


@settings(max_examples=10, deadline=None)
@given(x=st.floats(-0.5, 0.5), z=st.floats(0.4, 2.0), kc=st.floats(5, 100), ke=st.floats(1, 50))
def test_property_scalar_design_matches_closed_form(x, z, kc, ke):
    p = np.array([x, 0.1, z])
    try:
        exact = gamma_theorem2(kc * I6, ke * I6, p)
    except NotCertifiableError:  # then the bounds admit no finite gamma either
        with pytest.raises(InfeasibleLimitsError):
            design(p, "scalar", Limits(kc_max=kc, ke_max=ke))
        return
    d = design(p, "scalar", Limits(kc_max=kc, ke_max=ke))
    assert d.gamma == pytest.approx(exact, rel=1e-5)


def test_rate_limit_trades_gains_and_is_respected():
    lim = Limits(kc_max=100, ke_max=100, rate_max=60)
    d = design([0.1, 0, 1.0], "block", lim)
    assert d.rate <= 60 * (1 + 1e-6)
    assert np.linalg.eigvalsh(K(d.certificate.K_c, d.certificate.K_e, [0.1, 0, 1.0]))[-1] <= 60 * (1 + 1e-6)
    # the full structure can only do better than block, which does better than scalar
    ds = design([0.1, 0, 1.0], "scalar", lim)
    df = design([0.1, 0, 1.0], "full", lim)
    assert df.gamma <= d.gamma * (1 + 1e-6) <= ds.gamma * (1 + 1e-6)


def test_tight_design_never_worse_than_theorem2_tightened():
    lim = Limits(kc_max=100, ke_max=100, rate_max=60)
    d2 = design([0.1, 0, 1.0], "block", lim, certificate="theorem2")
    dt = design([0.1, 0, 1.0], "block", lim, certificate="tight")
    assert dt.gamma <= d2.certificate.gamma_tight * (1 + 1e-9)
    assert dt.certificate.gamma_linear <= dt.gamma


def test_effort_objective_meets_target_and_saves_effort():
    lim = Limits(kc_max=100, ke_max=100)
    d = design(PAPER_PD, "diagonal", lim, objective="effort", target_gamma=0.3)
    assert d.certificate.gamma_theorem2 <= 0.3
    dt = design(PAPER_PD, "diagonal", lim, objective="effort", target_gamma=0.3, certificate="tight")
    assert dt.certificate.gamma_tight <= 0.3
    assert dt.effort < d.effort
    # scalar gains meeting 0.3 need more effort than diagonal ones
    ds = design(PAPER_PD, "scalar", lim, objective="effort", target_gamma=0.3)
    assert ds.effort >= d.effort * (1 - 1e-6)


@pytest.mark.parametrize("limits,reason", [
    (Limits(kc_max=0.3, ke_max=10), "kc_max"),
    (Limits(kc_max=10, ke_max=0.4), "ke_max"),
    (Limits(kc_max=100, ke_max=100, rate_max=0.4), "rate_max"),
    (Limits(kc_max=100, ke_max=100, budget=3), "budget"),
])
def test_infeasible_limits_name_the_limit(limits, reason):
    with pytest.raises(InfeasibleLimitsError, match=reason):
        design(PAPER_PD, "scalar", limits)


def test_target_below_reach_is_infeasible_with_best_gamma():
    with pytest.raises(InfeasibleLimitsError, match="best Theorem 2 gamma"):
        design(PAPER_PD, "scalar", Limits(kc_max=24, ke_max=2.4), objective="effort", target_gamma=0.3)


def test_contradictory_or_bad_limits():
    with pytest.raises(InvalidInputError, match="contradictory"):
        Limits(kc_min=10, kc_max=5)
    with pytest.raises(InvalidInputError, match="positive"):
        Limits(kc_max=-1)
    with pytest.raises(InvalidInputError, match="structure"):
        design(PAPER_PD, "banded", Limits(kc_max=1, ke_max=1))


def test_lower_bounds_hold():
    d = design(PAPER_PD, "diagonal", Limits(kc_min=30, kc_max=100, ke_min=5, ke_max=100, rate_max=100))
    assert np.diag(d.certificate.K_c).min() >= 30 * (1 - 1e-6)
    check_limits(d.certificate.K_c, d.certificate.K_e, PAPER_PD, d.limits)


@pytest.mark.parametrize("status,cls,msg", [
    ("optimal_inaccurate", "SolverError", "not optimal"),
    ("infeasible", "InfeasibleLimitsError", "admit no gain set"),
    ("unbounded", "SolverError", "arbitrarily small"),
    ("solver_error", "SolverError", "not optimal"),
])
def test_every_non_optimal_status_is_a_specific_error(status, cls, msg):
    import vfcert.errors as errors
    from vfcert.certify.solver import status_error
    exc = status_error(status, "theorem2 design")
    assert type(exc).__name__ == cls and isinstance(exc, errors.SolverError)
    assert msg in str(exc) and exc.status == status


def test_tight_design_where_the_limits_exclude_theorem2(tmp_path, capsys):
    # a far target on a slow camera with two frames of latency: lambda_max(K) <= 14.83 leaves
    # Theorem 2's storage without a finite gamma, but not the weighted storage
    from vfcert.commands import main
    from vfcert.certify.files.gainset import load_gainset
    out = str(tmp_path / "g.json")
    argv = ["design", "--pd", "0", "0", "2", "--structure", "diagonal", "--kc-max", "100", "--ke-max", "100",
            "--frame-rate", "30", "--delay", "2", "--out", out, "--json"]
    assert main([*argv[:-3], "--certificate", "theorem2", "--out", out]) == 2
    assert "no gains with a finite gamma" in capsys.readouterr().err
    assert main([*argv, "--certificate", "tight"]) == 0
    res = __import__("json").loads(capsys.readouterr().out)
    assert res["gamma_theorem2"] is None and res["gamma_tight"] > 0 and res["rate"] <= 0.8 * 0.6180339887498949 * 30 * (1 + 1e-6)
    _, cert = load_gainset(out)
    assert cert.gamma_tight == res["gamma_tight"] and cert.bounds["sampled"].available
    assert main(["check", out]) == 0
    capsys.readouterr()
    assert main(["simulate", "--gains", out, "--frame-rate", "30", "--delay", "2", "--quiet", "--json"]) == 0
    run = __import__("json").loads(capsys.readouterr().out)
    assert run["stopped"] is None and run["l2_max_budget_used_tight"] < 1


def test_small_gains_get_a_finite_tight_gamma_on_the_command_line(capsys):
    from vfcert.commands import main
    assert main(["gamma", "--pd", "0", "0", "2", "--kc", "2", "--ke", "2", "--json"]) == 0
    res = __import__("json").loads(capsys.readouterr().out)
    assert res["gamma_theorem2"] is None and res["bounds"]["theorem2"]["status"].startswith("unavailable")
    Km = K(2 * I6, 2 * I6, [0, 0, 2])
    from vfcert.certify.certificate import tight_lmi
    assert np.linalg.eigvalsh(tight_lmi(Km, np.array(res["alpha"]), res["gamma_tight"]))[0] >= 0
