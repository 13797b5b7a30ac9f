"""vfcert with its neighbours: python-control, cvxpy, scipy.io, pyplot in a notebook."""

import numpy as np
import pytest

import vfcert
from conftest import PAPER_PD


def test_to_statespace_is_the_linearised_loop_and_the_lifted_sampled_loop():
    control = pytest.importorskip("control")
    cert = vfcert.certify_gains(24, 2.4, PAPER_PD, tight=False)
    sys_c = cert.to_statespace()
    assert sys_c.nstates == 12 and sys_c.dt == 0
    assert control.norm(sys_c, "inf") == pytest.approx(cert.gamma_linear, rel=1e-9)
    from vfcert.certify.sampled.bracket import Camera, gamma_sampled
    sys_d = cert.to_statespace(Camera(60))
    assert sys_d.dt == pytest.approx(1 / 60, rel=1e-15)
    g = gamma_sampled(vfcert.certify.K(cert.K_c, cert.K_e, cert.p_d), 60)
    # the lifted system's gain is the attained lower end, never above the proven upper end
    assert g.lower * (1 - 1e-9) <= control.norm(sys_d, "inf") <= g.upper


def test_design_honours_user_constraints():
    limits = vfcert.Limits(kc_max=24, ke_max=2.4)
    free = vfcert.design(PAPER_PD, "diagonal", limits)
    for certificate in ("theorem2", "tight"):
        d = vfcert.design(PAPER_PD, "diagonal", limits, certificate=certificate,
                          constraints=lambda v: [v["K_c"][0, 0] <= 10, v["K_e"][0, 0] >= 1.5])
        assert d.certificate.K_c[0, 0] <= 10 * (1 + 1e-6) and d.certificate.K_e[0, 0] >= 1.5 * (1 - 1e-6)
        assert d.certificate.verified and d.gamma > free.gamma * (1 - 1e-9)  # a constraint cannot help
    from vfcert.errors import InfeasibleLimitsError, InvalidInputError
    with pytest.raises(InfeasibleLimitsError):
        vfcert.design(PAPER_PD, "scalar", limits, constraints=lambda v: [v["K_c"][0, 0] <= 0.1])
    with pytest.raises(InvalidInputError, match="cvxpy constraints"):
        vfcert.design(PAPER_PD, "scalar", limits, constraints=lambda v: ["not a constraint"])


def test_a_position_loaded_from_a_mat_file_is_accepted(tmp_path):
    from scipy.io import loadmat, savemat
    savemat(tmp_path / "pd.mat", {"p_d": np.array([0.0, 0.0, 1.0])})
    p_d = loadmat(tmp_path / "pd.mat")["p_d"]
    assert p_d.shape == (1, 3)
    cert = vfcert.certify_gains(24, 2.4, p_d, tight=False)
    assert cert.p_d.shape == (3,) and cert.gamma_theorem2 == pytest.approx(0.6020290852, rel=1e-9)
    with pytest.raises(vfcert.errors.InvalidInputError, match="shape"):
        vfcert.certify_gains(24, 2.4, np.zeros((2, 3)))


def test_plot_draws_on_the_current_pyplot_axes():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig = plt.figure()
    cert = vfcert.certify_gains(24, 2.4, PAPER_PD, tight=False)
    ax = cert.plot_sigma()
    assert ax.figure is plt.gcf() is fig and ax.lines
    plt.close(fig)
