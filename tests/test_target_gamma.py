"""A design's target gamma is a number (48)'s s = 1 + 1/gamma^2 can hold: both sides of its range."""

import pytest

from vfcert.certify.model import TARGET_GAMMA_RANGE, check_target_gamma
from vfcert.errors import InvalidInputError


@pytest.mark.parametrize("gamma", [1e-6, 1.0, 0.61, 1e6, 10**6])
def test_a_target_inside_the_range_is_taken(gamma):
    assert check_target_gamma(gamma) == float(gamma)


@pytest.mark.parametrize("gamma", [1e300, 1e-300, float("inf"), float("nan"), -0.0, 0, 10**400, 1e6 * (1 + 1e-9),
                                   1e-6 * (1 - 1e-9), True, "1.0", None])
def test_a_target_outside_is_refused_in_one_line(gamma):
    with pytest.raises(InvalidInputError, match="must be a finite number from 1e-06 to 1e\\+06") as exc:
        check_target_gamma(gamma)
    assert "\n" not in str(exc.value)


def test_the_design_and_the_schedule_refuse_it_before_any_solve(capsys):
    import vfcert
    from vfcert.certify.region.schedule import schedule_spec
    from vfcert.commands import main
    limits = vfcert.Limits(kc_max=24, ke_max=2.4)
    for g in (1e300, 1e-300):
        with pytest.raises(InvalidInputError, match="target gamma must be"):
            vfcert.design([0, 0, 1], "scalar", limits, "effort", g)
        with pytest.raises(InvalidInputError, match="--target-gamma must be"):
            schedule_spec([-0.1, 0.1, -0.1, 0.1, 0.9, 1.1], g, "scalar", limits)
        assert main(["design", "--kc-max", "24", "--ke-max", "2.4", "--target-gamma", repr(g)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "target gamma must be a finite number" in err
    assert TARGET_GAMMA_RANGE == (1e-6, 1e6)
    d = vfcert.design([0, 0, 1], "scalar", limits, "effort", 1e6)  # the range's edge: an honest design
    assert d.certificate.gamma_theorem2 <= 1e6
