"""Certificates of the L2-gain of the visual feedback loop for given gains.

Three numbers per gain set, always ordered ``gamma_linear <= gamma_tight <=
gamma_theorem2``:

* ``gamma_theorem2``: the smallest gamma with ``P(gamma) >= 0`` (48), in closed
  form (a Schur complement, docs/theory.rst *Theorem 2 in closed form*), no solver involved;
* ``gamma_tight``: the weighted-storage certificate (docs/theory.rst *Weighted storage*), an SDP in
  ``(alpha, gamma^2)`` whose answer is re-derived in closed form for the returned
  ``alpha`` and verified by the eigenvalues of the full LMI;
* ``gamma_linear``: the H-infinity norm of the linearised loop
  ``e' = -K e + E0 w`` (python-control), a floor no certificate can beat.

References
----------
.. [1] The paper, Theorem 2 and equations (47), (48), (52).
"""

from dataclasses import dataclass, field
from decimal import ROUND_CEILING, Decimal
import math

import numpy as np

from vfcert.errors import NotCertifiableError, SolverError
from .lmi import tight_lmi_constraints
from .solver import solve_clarabel, status_error
from .model import B, E0, K, P, gamma_from_s, storage_weights
from vfcert.validate import as_gain, as_pose_position, as_rotation

__all__ = [
    "Certificate",
    "classify_invariance",
    "gamma_theorem2",
    "gamma_tight_for_alpha",
    "tight_lmi",
    "solve_tight",
    "gamma_linear",
    "linearised_system",
    "sigma_response",
    "round_up_verified",
    "certify_gains",
]

_INVARIANCE_TOL = 1e-9


def _sym(A):
    return 0.5 * (A + A.T)


def _lambda_min(A):
    return float(np.linalg.eigvalsh(_sym(A))[0])


def _ceil_sig(x, digits=10):
    """Round ``x > 0`` up to ``digits`` significant digits (the float nearest that decimal)."""
    if not math.isfinite(x) or x <= 0:
        return x
    q = Decimal(10) ** (math.floor(math.log10(x)) - digits + 1)
    # float() of a decimal >= x is >= x, since x is itself a float
    return float((Decimal(x) / q).to_integral_value(ROUND_CEILING) * q)


def round_up_verified(gamma, lmi_at):
    """Smallest of a few upward roundings of ``gamma`` at which ``lmi_at(g)`` is PSD.

    Parameters
    ----------
    gamma : float
        Candidate value from a closed form or a solver.
    lmi_at : callable
        ``lmi_at(g)`` returns the symmetric matrix that must be PSD at ``g``.

    Returns
    -------
    (gamma_verified, margin) : (float, float)
        ``margin`` is the smallest eigenvalue of ``lmi_at(gamma_verified)``, >= 0.
    """
    for rel in (0.0, 1e-12, 1e-10, 1e-9, 1e-8, 1e-7, 1e-6):
        g = _ceil_sig(gamma * (1.0 + rel))
        margin = _lambda_min(lmi_at(g))
        if margin >= 0.0:
            return g, margin
    raise SolverError(
        f"gamma = {gamma:.12g} does not verify: the LMI stays indefinite up to "
        f"1e-6 above it (smallest eigenvalue {margin:.3g})")


def classify_invariance(K_e, tol=_INVARIANCE_TOL):
    """How the certificate is made independent of the rotation estimate R_bar.

    Returns
    -------
    (kind, K_e_certified) : (str, ndarray)
        ``"exact"`` when ``K_e = diag(K_ep, k I3)`` (the spectrum of P is the same
        for every R_bar); ``"isotropic-floor"`` for a block-diagonal K_e with an
        anisotropic rotation block, certified with that block replaced by
        ``lambda_min I3`` (sound for every R_bar: docs/theory.rst *Invariance in the estimate*).

    Raises
    ------
    NotCertifiableError
        For a K_e that couples translation and rotation.
    """
    scale = max(1.0, np.abs(K_e).max())
    if np.abs(K_e[:3, 3:]).max() > tol * scale:
        raise NotCertifiableError(
            "K_e couples translation and rotation: no R_bar-independent certificate "
            "is offered; use K_e = diag(K_ep, K_er) (block diagonal)")
    Ker = K_e[3:, 3:]
    k = float(np.trace(Ker)) / 3.0
    out = K_e.copy()
    out[:3, 3:] = out[3:, :3] = 0.0
    if np.abs(Ker - k * np.eye(3)).max() <= tol * scale:
        out[3:, 3:] = k * np.eye(3)
        return "exact", out
    out[3:, 3:] = np.linalg.eigvalsh(Ker)[0] * np.eye(3)
    return "isotropic-floor", out


def gamma_theorem2(K_c, K_e, p_d):
    """Smallest gamma with ``P(gamma) >= 0`` for R_bar-invariant gains, no solver.

    With ``A = B^T K_c B``, ``C = A - I/2`` and ``X = K_e`` (docs/theory.rst *Theorem 2 in closed form*),
    ``P(gamma) >= 0`` iff ``C > 0`` and ``s = 1 + 1/gamma^2 <= 2 / lambda_max(X^-1 + C^-1)``.

    Parameters
    ----------
    K_c, K_e : ndarray, shape (6, 6)
        Validated gains, K_e of the form ``diag(K_ep, k I3)``.
    p_d : ndarray, shape (3,)

    Returns
    -------
    float
        The exact (unrounded) minimum gamma.

    Raises
    ------
    NotCertifiableError
        When no finite gamma exists, with the reason.

    References
    ----------
    Theorem 2 and eq. (48) of the paper.
    """
    Bd = B(p_d)
    C = _sym(Bd.T @ K_c @ Bd) - 0.5 * np.eye(6)
    lam_A = np.linalg.eigvalsh(C)[0] + 0.5
    if lam_A <= 0.5:
        raise NotCertifiableError(
            f"no finite gamma: lambda_min(B^T K_c B) = {lam_A:.6g} <= 1/2; raise K_c")
    lam = np.linalg.eigvalsh(_sym(np.linalg.inv(K_e) + np.linalg.inv(C)))[-1]
    s = 2.0 / lam
    if s <= 1.0:
        raise NotCertifiableError(
            f"no finite gamma: lambda_max(K_e^-1 + (B^T K_c B - I/2)^-1) = {lam:.6g} >= 2; "
            "raise K_e or K_c")
    return gamma_from_s(s)


def tight_lmi(K_mat, alpha, gamma):
    """The weighted-storage LMI (docs/theory.rst *Weighted storage*) as a numeric 18x18 matrix.

    ``[[sym(W K) - I/2, -W E0/2], [-E0^T W/2, gamma^2/2 I6]]``; PSD implies L2-gain
    <= gamma with storage ``V_alpha``.
    """
    W = storage_weights(alpha)
    WE = W @ E0()
    out = np.zeros((18, 18))
    out[:12, :12] = _sym(W @ K_mat) - 0.5 * np.eye(12)
    out[:12, 12:] = -0.5 * WE
    out[12:, :12] = -0.5 * WE.T
    out[12:, 12:] = 0.5 * gamma ** 2 * np.eye(6)
    return out


def gamma_tight_for_alpha(K_mat, alpha):
    """Exact minimum gamma of the weighted LMI for fixed ``alpha`` (Schur complement).

    Returns ``inf`` when ``sym(W K) - I/2`` is not positive definite.
    """
    W = storage_weights(alpha)
    S = _sym(W @ K_mat) - 0.5 * np.eye(12)
    if np.linalg.eigvalsh(S)[0] <= 0:
        return float("inf")
    WE = W @ E0()
    g2 = 0.5 * np.linalg.eigvalsh(_sym(WE.T @ np.linalg.solve(S, WE)))[-1]
    return float(np.sqrt(g2))


def solve_tight(K_mat, tie_rotation=False):
    """Minimise gamma^2 over the storage weights alpha for fixed gains (Clarabel).

    Returns
    -------
    (alpha, solver_info) : (ndarray, dict)

    Raises
    ------
    SolverError
        On any status but OPTIMAL.
    """
    import cvxpy as cp
    alpha = cp.Variable(4)
    g2 = cp.Variable()
    prob = cp.Problem(cp.Minimize(g2), tight_lmi_constraints(K_mat, alpha, g2, tie_rotation))
    info = solve_clarabel(prob, "tight certificate")
    if info["status"] != cp.OPTIMAL:
        raise status_error(info["status"], "tight certificate")
    return np.asarray(alpha.value, dtype=float), info


def linearised_system(K_mat):
    """The loop linearised at e = 0, ``e' = -K e + E0 w``, output e, as a python-control system."""
    import control
    return control.ss(-K_mat, E0(), np.eye(12), np.zeros((12, 6)))


def sigma_response(K_mat, omegas):
    """Singular values (descending) of the linearised loop's frequency response, (len(omegas), 6)."""
    sys_ = linearised_system(K_mat)
    return np.array([np.linalg.svd(sys_(1j * w), compute_uv=False) for w in np.asarray(omegas)])


def gamma_linear(K_mat):
    """H-infinity norm of the linearised loop ``e' = -K e + E0 w``, output e.

    For symmetric positive definite K the norm is reached at omega = 0 and equals
    ``sigma_max(K^-1 E0)`` (proof in ``docs/theory.rst``, *The linear floor*), so no
    Hamiltonian bisection is needed; the tests cross-check it against
    python-control's ``norm(sys, "inf")`` where slycot is installed.

    Raises
    ------
    NotCertifiableError
        When K is not positive definite (the linearised loop is not stable).
    """
    lam = np.linalg.eigvalsh(_sym(K_mat))
    if not lam[0] > 0:
        raise NotCertifiableError(
            f"the linearised loop is not stable (lambda_min(K) = {lam[0]:.3g}); no finite gain")
    return float(np.linalg.svd(np.linalg.solve(K_mat, E0()), compute_uv=False)[0])


@dataclass(frozen=True, eq=False)
class Certificate:
    """Verified L2-gain certificate of one gain set at one reference pose.

    Attributes
    ----------
    gamma_theorem2, gamma_tight, gamma_linear : float
        Verified values (rounded up to 10 significant digits so that the LMI
        eigenvalue check passes at exactly the printed number).
    alpha : ndarray, shape (4,)
        Storage weights of ``gamma_tight`` (ones when Theorem 2 is already tightest).
    invariance : str
        ``"exact"`` or ``"isotropic-floor"``; see :func:`classify_invariance`.
    margin_theorem2, margin_tight : float
        Smallest eigenvalue of ``P(gamma_theorem2)`` and of the tight LMI at the
        reported values (both >= 0).
    """

    p_d: np.ndarray
    R_d: np.ndarray
    K_c: np.ndarray
    K_e: np.ndarray
    K_e_certified: np.ndarray
    invariance: str
    gamma_theorem2: float
    gamma_tight: float
    alpha: np.ndarray
    gamma_linear: float
    margin_theorem2: float
    margin_tight: float
    gamma_theorem2_exact: float
    tight_solver: dict = field(default_factory=dict)

    @property
    def verified(self):
        """True: a Certificate is only ever constructed after its checks passed."""
        return bool(self.margin_theorem2 >= 0 and self.margin_tight >= 0
                    and self.gamma_linear <= self.gamma_tight * (1 + 1e-9)
                    and self.gamma_tight <= self.gamma_theorem2 * (1 + 1e-9))

    def to_dict(self):
        """Plain JSON-ready dictionary (lists, floats, strings)."""
        return {
            "p_d": self.p_d.tolist(), "R_d": self.R_d.tolist(),
            "K_c": self.K_c.tolist(), "K_e": self.K_e.tolist(),
            "invariance": self.invariance,
            "gamma_theorem2": self.gamma_theorem2, "gamma_tight": self.gamma_tight,
            "gamma_linear": self.gamma_linear, "alpha": self.alpha.tolist(),
            "margins": {"theorem2": self.margin_theorem2, "tight": self.margin_tight},
            "gamma_theorem2_exact": self.gamma_theorem2_exact,
            "verified": self.verified,
        }

    def summary_rows(self):
        """``[(quantity, value)]`` as the command line and the notebook show them."""
        return [
            ("gamma_theorem2", f"{self.gamma_theorem2:.10g}"),
            ("gamma_tight", f"{self.gamma_tight:.10g}"),
            ("gamma_linear", f"{self.gamma_linear:.10g}"),
            ("alpha", ", ".join(f"{a:.6g}" for a in self.alpha)),
            ("R_bar invariance", self.invariance),
            ("margin lambda_min P(gamma_theorem2)", f"{self.margin_theorem2:.3g}"),
            ("margin lambda_min tight LMI", f"{self.margin_tight:.3g}"),
            ("verified", "yes" if self.verified else "NO"),
        ]

    def __repr__(self):
        return (f"Certificate(p_d={self.p_d.tolist()}, gamma_theorem2={self.gamma_theorem2:.10g}, "
                f"gamma_tight={self.gamma_tight:.10g}, gamma_linear={self.gamma_linear:.10g}, "
                f"alpha=[{', '.join(f'{a:.4g}' for a in self.alpha)}], "
                f"margins=({self.margin_theorem2:.2g}, {self.margin_tight:.2g}), "
                f"invariance={self.invariance!r}, verified={self.verified})")

    def _repr_html_(self):
        from html import escape
        rows = "".join(f"<tr><td>{escape(k)}</td><td>{escape(v)}</td></tr>"
                       for k, v in self.summary_rows())
        return (f"<table><caption>L2-gain certificate at p_d = {escape(str(self.p_d.tolist()))}"
                f"</caption>{rows}</table>")

    def plot_sigma(self, ax=None, omegas=None):
        """Singular values of the linearised loop over frequency, with the three gammas.

        Draws on ``ax`` (a new figure's axes when None) and returns the axes; the
        user's matplotlib backend is never changed.
        """
        if ax is None:
            from matplotlib.figure import Figure
            ax = Figure(figsize=(6.4, 3.6), layout="constrained").subplots()
        omegas = np.logspace(-1, 3, 200) if omegas is None else np.asarray(omegas, dtype=float)
        sig = sigma_response(K(self.K_c, self.K_e_certified, self.p_d), omegas)
        ax.loglog(omegas, sig[:, 0], lw=1.4, label="σ_max")
        ax.loglog(omegas, sig[:, 1:6], lw=0.5, alpha=0.5, color="gray")
        for g, ls, lab in ((self.gamma_theorem2, "--", "γ Theorem 2"),
                           (self.gamma_tight, "-.", "γ tight"), (self.gamma_linear, ":", "γ linear")):
            ax.axhline(g, ls=ls, lw=0.8, color="k", label=lab)
        ax.set_xlabel("ω [rad/s]"), ax.set_ylabel("σ(G(jω))"), ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize="small")
        return ax


def certify_gains(K_c, K_e, p_d, R_d=None, tight=True):
    """Certify the L2-gain of the loop with gains ``(K_c, K_e)`` at reference ``p_d``.

    Parameters
    ----------
    K_c, K_e : array_like, shape (6, 6)
        Symmetric positive definite gains of the control law (46).
    p_d : array_like, shape (3,)
        Reference position, z > 0.
    R_d : array_like, shape (3, 3), optional
        Reference rotation (gamma does not depend on it; it is recorded and used
        for the linearisation when K_e's rotation block is anisotropic).
    tight : bool
        Also solve the weighted-storage SDP (otherwise ``gamma_tight`` is the
        Theorem 2 value with ``alpha = 1``).

    Returns
    -------
    Certificate

    Raises
    ------
    InvalidInputError, NotCertifiableError, SolverError

    References
    ----------
    Theorem 2, eqs. (47), (48); docs/theory.rst.
    """
    p_d = as_pose_position(p_d)
    R_d = np.eye(3) if R_d is None else as_rotation(R_d)
    K_c = as_gain(K_c, "K_c")
    K_e = as_gain(K_e, "K_e")
    kind, K_e_cert = classify_invariance(K_e)

    g2_exact = gamma_theorem2(K_c, K_e_cert, p_d)
    g2, m2 = round_up_verified(g2_exact, lambda g: P(K_c, K_e_cert, p_d, g))

    K_cert = K(K_c, K_e_cert, p_d)
    ones = np.ones(4)
    alpha, gt_exact, info = ones, g2_exact, {}
    if tight:
        alpha_sdp, info = solve_tight(K_cert, tie_rotation=(kind != "exact"))
        S1 = _lambda_min(K_cert - 0.5 * np.eye(12))
        Sa = _lambda_min(_sym(storage_weights(alpha_sdp) @ K_cert) - 0.5 * np.eye(12))
        if Sa <= 0 < S1:
            # The solver's alpha sits a hair outside the cone: move it towards
            # alpha = 1 (strictly feasible); lambda_min is concave along the segment.
            t = min(1.0, 1.01 * (1e-12 - Sa) / (S1 - Sa))
            alpha_sdp = (1 - t) * alpha_sdp + t * ones
        g_sdp = gamma_tight_for_alpha(K_cert, alpha_sdp)
        if g_sdp < g2_exact:
            alpha, gt_exact = alpha_sdp, g_sdp
    gt, mt = round_up_verified(gt_exact, lambda g: tight_lmi(K_cert, alpha, g))
    if gt > g2:
        # only reachable through rounding at alpha = 1, where both LMIs coincide
        gt, mt = g2, _lambda_min(tight_lmi(K_cert, alpha, g2))

    R_bar = R_d if kind != "exact" else None
    gl = gamma_linear(K(K_c, K_e, p_d, R_bar))
    cert = Certificate(p_d=p_d, R_d=R_d, K_c=K_c, K_e=K_e, K_e_certified=K_e_cert,
                       invariance=kind, gamma_theorem2=g2, gamma_tight=gt,
                       alpha=np.asarray(alpha, dtype=float), gamma_linear=gl,
                       margin_theorem2=m2, margin_tight=mt,
                       gamma_theorem2_exact=g2_exact, tight_solver=info)
    if not cert.verified:
        raise SolverError(
            f"certificate failed its own checks: gamma_linear={gl:.9g}, "
            f"gamma_tight={gt:.9g}, gamma_theorem2={g2:.9g}")
    return cert
