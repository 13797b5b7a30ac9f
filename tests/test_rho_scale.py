"""rho* of the real loop's decay condition does not depend on the gains' scale (the condition is homogeneous)."""

import numpy as np
import pytest
from vfcert.certify.model import K
from vfcert.certify.noise import E_n
from vfcert.certify.realloop.lmi import decay_matrix, rho_max

P_D = np.array([0.0, 0.0, 1.0])
# rho* of K_c = 24 I, K_e = 2.4 I at p_d = (0, 0, 1), by the bisection at unit scale (where the
# multiplier grid 1e-8..1e8 and the absolute margin of the search are well inside their range)
RHO_24 = 0.9419298171997652


def _decay(scale, kc=24.0, ke=2.4):
    K_e = ke * scale * np.eye(6)
    return K(kc * scale * np.eye(6), K_e, P_D, np.eye(3)), E_n(K_e)


@pytest.mark.parametrize("scale", [1e-9, 1e-6, 1e-3, 1.0, 1e3, 1e6])
def test_rho_star_is_the_same_at_every_scale_and_its_multiplier_checks(scale):
    K_mat, En = _decay(scale)
    rho, tau = rho_max(K_mat, En)
    assert rho == pytest.approx(RHO_24, rel=1e-6)  # before normalising: 0.413 at 1e-9, 0.94184 at 1e-6
    assert np.linalg.eigvalsh(decay_matrix(K_mat, En, rho, tau))[0] > 0  # the returned tau, at these gains
    above = rho * (1 + 1e-3)  # just above rho*: no multiplier of the grid makes the matrix positive
    assert all(np.linalg.eigvalsh(decay_matrix(K_mat, En, above, t * scale))[0] <= 0
               for t in np.logspace(-8, 8, 321))


def test_no_gains_no_rho():
    assert rho_max(np.zeros((12, 12)), np.zeros((12, 6))) == (0.0, None)
