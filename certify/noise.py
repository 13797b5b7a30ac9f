"""The measurement channel: what the camera gets wrong, as a second input of the certificate.

Let ``n := e~_e - e_e`` be what the observer uses, ``J^+(f - f_bar)`` (32), minus the true
estimation error: calibration errors, pixel noise and the error of the linearisation (29), all
in one signal.  Then ``u = Kd M e + [0; K_e n]`` and, exactly (no linearisation), the storage
of Theorem 2 obeys ``V' = -e^T K e + e^T E0 w + e^T E_n n`` with
``E_n = -M^T [0; K_e] = [R1; -I] K_e``; the weighted storage
``V_alpha' = -e^T sym(W K) e + e^T W E0 w + e^T W E_n n`` (``docs/theory.rst``, *The
measurement channel*).  So the L2-gain from ``(w, n)`` to e is at most ``(gamma_w, gamma_n)``,

``int |e|^2 <= gamma_w^2 int |w|^2 + gamma_n^2 int |n|^2 + 2 V(0)`` for every T  (52'),

whenever ``[[sym(W K) - I/2, -W E0/2, -W E_n/2], [., gamma_w^2/2 I, 0], [., 0, gamma_n^2/2 I]] >= 0``.

For fixed weights the smallest gamma_n at a given gamma_w is a closed form (a Schur complement
twice), verified by the eigenvalues of the 24x24 LMI at the printed pair.  The weighted storage
is an SDP in ``(alpha, gamma_n^2)`` at fixed gamma_w, re-derived in closed form for the
returned alpha.  The joint linear floor ``sigma_max([K^-1 E0 / gamma_w, K^-1 E_n / gamma_n]) <= 1``
bounds every certificate from below; ``K^-1 E_n = -E0``, so the noise channel's floor is 1 for
every gain set, and no design gives ``gamma_n < 1``.

Offered for ``K_e = diag(K_ep, k I3)`` (exact for every rotation estimate, as for Theorem 2);
an anisotropic rotation block is refused: E_n depends on K_e itself, and the isotropic-floor
argument of Theorem 2 does not carry over to the noise channel.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from vfcert.errors import InvalidInputError, NotCertifiableError, SolverError
from vfcert.certify.checks import classify_invariance, lambda_min, round_up_verified, sym
from vfcert.certify.model import E0, K, storage_weights

__all__ = ["E_n", "two_channel_lmi", "noise_gain_for_alpha", "noise_floor", "NoiseGains", "noise_gains",
           "frontier", "FRONTIER_FACTORS", "verify_noise_record", "verified_noise_gain"]

FRONTIER_FACTORS = (1.01, 1.03, 1.1, 1.3, 1.7, 2.5, 4.0, 10.0, 30.0, 1000.0)
"""The frontier's gamma_w, as multiples of the smallest gamma_w of the storage (ten points)."""


def E_n(K_e):
    """``E_n = [R1; -I] K_e`` at ``R_bar = I`` (exact for every R_bar when ``K_e = diag(K_ep, k I3)``)."""
    return np.vstack([K_e, -K_e])


def two_channel_lmi(K_mat, K_e, alpha, gamma_w, gamma_n):
    """The 24x24 matrix that must be PSD for the gains ``(gamma_w, gamma_n)`` with storage weights alpha."""
    W = storage_weights(alpha)
    WE, WN = W @ E0(), W @ E_n(K_e)
    out = np.zeros((24, 24))
    out[:12, :12] = sym(W @ K_mat) - 0.5 * np.eye(12)
    out[:12, 12:18], out[:12, 18:] = -0.5 * WE, -0.5 * WN
    out[12:18, :12], out[18:, :12] = -0.5 * WE.T, -0.5 * WN.T
    out[12:18, 12:18] = 0.5 * gamma_w ** 2 * np.eye(6)
    out[18:, 18:] = 0.5 * gamma_n ** 2 * np.eye(6)
    return out


def noise_gain_for_alpha(K_mat, K_e, alpha, gamma_w):
    """The smallest gamma_n at gamma_w for fixed storage weights (inf when none), by Schur complements.

    With ``S = sym(W K) - I/2 > 0`` and ``G = [W E0, W E_n]^T S^-1 [W E0, W E_n] / 4``, the LMI holds iff
    ``gamma_w^2/2 I > G11`` (strictly, for a finite gamma_n) and
    ``gamma_n^2 / 2 >= lambda_max(G22 + G21 (gamma_w^2/2 I - G11)^-1 G12)``.
    """
    W = storage_weights(alpha)
    S = sym(W @ K_mat) - 0.5 * np.eye(12)
    if not np.linalg.eigvalsh(S)[0] > 0:
        return math.inf
    Z = np.hstack([W @ E0(), W @ E_n(K_e)])
    G = sym(Z.T @ np.linalg.solve(S, Z)) / 4.0
    R = 0.5 * gamma_w ** 2 * np.eye(6) - G[:6, :6]
    if not np.linalg.eigvalsh(R)[0] > 0:
        return math.inf
    T = G[6:, 6:] + G[6:, :6] @ np.linalg.solve(R, G[:6, 6:])
    return float(math.sqrt(2.0 * max(np.linalg.eigvalsh(sym(T))[-1], 0.0)))


def noise_floor(K_mat, K_e, gamma_w):
    """The joint linear floor: the smallest gamma_n with ``sigma_max([K^-1 E0/gamma_w, K^-1 E_n/gamma_n]) <= 1``.

    Exact for the loop linearised at e = 0 (for symmetric K the response is largest at DC), and
    a floor no certificate can beat; inf when ``gamma_w <= gamma_linear``.
    """
    A = np.linalg.solve(K_mat, E0())
    Bn = np.linalg.solve(K_mat, E_n(K_e))
    R = np.eye(12) - A @ A.T / gamma_w ** 2
    w, V = np.linalg.eigh(sym(R))
    if not w[0] > 1e-14:
        return math.inf
    Rinv_half = (V / np.sqrt(w)) @ V.T
    return float(math.sqrt(np.linalg.eigvalsh(sym(Bn.T @ Rinv_half @ Rinv_half @ Bn))[-1]))


class _TightNoiseProblem:
    """min gamma_n^2 over alpha at a gamma_w that is a ``cp.Parameter``: compiled once per gain set (DPP)."""

    def __init__(self, K_mat, K_e):
        import cvxpy as cp
        self.alpha, self.gn2 = cp.Variable(4), cp.Variable()
        self.gw2 = cp.Parameter(nonneg=True, value=1.0)
        W = cp.diag(cp.hstack([self.alpha[i] * np.ones(3) for i in range(4)]))
        WK, WE, WN = W @ K_mat, W @ E0(), W @ E_n(K_e)
        L = cp.bmat([[0.5 * (WK + WK.T) - 0.5 * np.eye(12), -0.5 * WE, -0.5 * WN],
                     [-0.5 * WE.T, 0.5 * self.gw2 * np.eye(6), np.zeros((6, 6))],
                     [-0.5 * WN.T, np.zeros((6, 6)), 0.5 * self.gn2 * np.eye(6)]])
        self.prob = cp.Problem(cp.Minimize(self.gn2), [0.5 * (L + L.T) >> 0, self.alpha >= 0])

    def solve(self, gamma_w):
        """The solver's alpha at gamma_w, or None (any status but OPTIMAL)."""
        import cvxpy as cp
        from vfcert.certify.solver import solve_clarabel
        self.gw2.value = float(gamma_w) ** 2
        info = solve_clarabel(self.prob, "noise channel (weighted storage)")
        if info["status"] != cp.OPTIMAL or self.alpha.value is None:
            return None
        return np.asarray(self.alpha.value, dtype=float)


@dataclass(frozen=True)
class NoiseGains:
    """gamma_n at one gamma_w for every storage, and the joint floor, each verified where it is a certificate.

    ``theorem2`` and ``tight`` are None when that storage certifies no finite gamma_n at gamma_w
    (gamma_w at or below its smallest gamma_w); ``margins`` are the smallest eigenvalues of the
    24x24 LMI at the printed pairs; ``alpha`` the weighted storage's weights.
    """

    gamma_w: float
    theorem2: float | None
    tight: float | None
    linear: float | None
    margins: dict
    alpha: tuple | None

    def to_dict(self) -> dict:
        return {"gamma_w": self.gamma_w, "gamma_n_theorem2": self.theorem2, "gamma_n_tight": self.tight,
                "gamma_n_linear": self.linear, "gamma_n_margins": self.margins,
                "gamma_n_alpha": None if self.alpha is None else list(self.alpha),
                "gamma_n_label": "L2-gain from the measurement error n to e at gamma_w (52'); linear: the joint "
                                 "floor of the linearised loop, not a certificate"}


def _verified_pair(K_mat, K_e, alpha, gamma_w, gamma_n):
    """``(gamma_n rounded up until the 24x24 LMI holds, its smallest eigenvalue)``, or None (no finite gamma_n)."""
    if not math.isfinite(gamma_n):
        return None
    try:
        return round_up_verified(gamma_n, lambda x: two_channel_lmi(K_mat, K_e, alpha, gamma_w, x))
    except SolverError:
        return None


def _check_exact(K_e):
    invariance, _ = classify_invariance(K_e)
    if invariance != "exact":
        raise NotCertifiableError("the measurement channel is certified for K_e = diag(K_ep, k I3) only (exact for "
                                  "every rotation estimate); this K_e has an anisotropic rotation block")


def noise_gains(K_c, K_e, p_d, gamma_w, tight=True, _problem=None) -> NoiseGains:
    """gamma_n at ``gamma_w`` for Theorem 2's storage, the weighted storage, and the joint linear floor.

    Every certified pair is rounded up to a decimal at which the 24x24 LMI passes its eigenvalue check.

    Examples
    --------
    >>> g = noise_gains(24, 2.4, [0, 0, 1], 1.0, tight=False)
    >>> round(g.theorem2, 3), round(g.linear, 3)
    (1.506, 1.178)
    """
    from vfcert.validate import as_gain, as_pose_position, as_positive
    Kc, Ke, p = as_gain(K_c, "K_c"), as_gain(K_e, "K_e"), as_pose_position(p_d)
    gw = as_positive(gamma_w, "gamma_w")
    if gw > 1e6 or gw < 1e-6:
        raise InvalidInputError(f"gamma_w = {gw:g} is outside the numerical range (1e-6 to 1e6); below the linear "
                                "floor no gamma_n is finite, above 1e6 it is that of gamma_w = infinity")
    _check_exact(Ke)
    Km = K(Kc, Ke, p)
    ones = np.ones(4)
    margins = {}
    best_alpha, best = ones, noise_gain_for_alpha(Km, Ke, ones, gw)
    t2 = _verified_pair(Km, Ke, ones, gw, best)
    if t2 is not None:
        margins["theorem2"] = t2[1]
    if tight:
        a = (_problem or _TightNoiseProblem(Km, Ke)).solve(gw)
        if a is not None:
            g = noise_gain_for_alpha(Km, Ke, a, gw)
            if g < best:
                best_alpha, best = a, g
    ti = _verified_pair(Km, Ke, best_alpha, gw, best)
    if ti is not None:
        margins["tight"] = ti[1]
    return NoiseGains(gw, None if t2 is None else t2[0], None if ti is None else ti[0],
                      (lambda f: None if not math.isfinite(f) else f)(noise_floor(Km, Ke, gw)), margins,
                      tuple(float(x) for x in best_alpha) if ti is not None else None)


def verified_noise_gain(K_c, K_e, p_d, alpha, gamma_w, with_margin=False):
    """The smallest gamma_n at ``gamma_w`` with the storage weights ``alpha``, rounded up until the LMI holds.

    None when these weights certify no finite gamma_n at gamma_w; with ``with_margin`` the pair
    ``(gamma_n, smallest eigenvalue of the LMI there)``.

    Raises
    ------
    NotCertifiableError
        For a K_e with an anisotropic rotation block (no measurement channel).
    """
    Ke = np.asarray(K_e, dtype=float)
    _check_exact(Ke)
    Km = K(np.asarray(K_c, dtype=float), Ke, np.asarray(p_d, dtype=float))
    alpha, gw = np.asarray(alpha, dtype=float), float(gamma_w)
    verified = _verified_pair(Km, Ke, alpha, gw, noise_gain_for_alpha(Km, Ke, alpha, gw))
    if verified is None or with_margin:
        return verified
    return verified[0]


def frontier(K_c, K_e, p_d, factors=FRONTIER_FACTORS, tight=True) -> list[NoiseGains]:
    """The gamma_w - gamma_n frontier: :func:`noise_gains` at gamma_w = factor x the smallest gamma_w.

    The smallest gamma_w is the linear floor's (``gamma_linear``): below it no storage certifies.
    """
    from vfcert.validate import as_gain, as_pose_position
    Kc, Ke, p = as_gain(K_c, "K_c"), as_gain(K_e, "K_e"), as_pose_position(p_d)
    Km = K(Kc, Ke, p)
    g0 = float(np.linalg.svd(np.linalg.solve(Km, E0()), compute_uv=False)[0])  # gamma_linear (its kind's closed form)
    problem = _TightNoiseProblem(Km, Ke) if tight else None  # compiled once for the whole curve
    return [noise_gains(Kc, Ke, p, g0 * f, tight, problem) for f in factors]


def lambda_min_lmi(K_mat, K_e, alpha, gamma_w, gamma_n):
    """The 24x24 LMI's smallest eigenvalue (>= 0: the pair is certified)."""
    return lambda_min(two_channel_lmi(K_mat, K_e, alpha, gamma_w, gamma_n))


NOISE_RECORD_KEYS = ("noise_gain_max", "gamma_w", "gamma_n", "margin", "storage", "alpha")
"""The keys of a noise-aware design's record (``design.noise`` of a gain set), no more and no fewer."""


def verify_noise_record(record, K_c, K_e, p_d, where):
    """A stored noise record: the pair passes the 24x24 LMI with its weights, and gamma_n <= G."""
    from vfcert.errors import GainFileError
    if not isinstance(record, dict) or set(record) != set(NOISE_RECORD_KEYS):  # closed, as the design writes it
        found = sorted(record) if isinstance(record, dict) else type(record).__name__
        raise GainFileError(f"{where}: a noise record holds exactly {', '.join(NOISE_RECORD_KEYS)}; found {found}")
    if any(isinstance(record[k], bool) or not isinstance(record[k], (int, float))
           for k in ("noise_gain_max", "gamma_w", "gamma_n", "margin")):
        raise GainFileError(f"{where}: noise_gain_max, gamma_w, gamma_n and margin must be numbers")
    try:
        G, gw, gn = (float(record[k]) for k in ("noise_gain_max", "gamma_w", "gamma_n"))
        alpha = np.array(record["alpha"], dtype=float)
    except (KeyError, TypeError, ValueError) as exc:
        raise GainFileError(f"{where}: malformed noise record ({exc})") from None
    if alpha.shape != (4,) or not np.all(np.isfinite(alpha)) or np.any(alpha < 0) or not all(
            math.isfinite(v) and v > 0 for v in (G, gw, gn)) or gw > 1e8 or gn > 1e8:
        raise GainFileError(f"{where}: malformed noise record")
    if gn > G:
        raise GainFileError(f"{where}: gamma_n = {gn!r} exceeds the noise_gain_max {G!r}")
    if record["storage"] != ("theorem2" if np.array_equal(alpha, np.ones(4)) else "tight"):
        raise GainFileError(f"{where}: storage {record['storage']!r} is not that of the weights alpha "
                            f"{alpha.tolist()} (theorem2 for all ones, else tight)")
    m = lambda_min(two_channel_lmi(K(K_c, K_e, p_d), K_e, alpha, gw, gn))
    if not m >= 0:
        raise GainFileError(f"{where}: the pair (gamma_w, gamma_n) = ({gw!r}, {gn!r}) does not verify "
                            f"(smallest eigenvalue {m:.3g})")
    if not math.isclose(float(record.get("margin", -1)), m, rel_tol=1e-6, abs_tol=1e-9):
        raise GainFileError(f"{where}: stored margin disagrees with the recomputed {m!r}")
