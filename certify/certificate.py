"""Certificates of the L2-gain of the visual feedback loop for given gains.

A :class:`Certificate` holds one :class:`vfcert.certify.kinds.Bound` per registered
certificate kind (:data:`vfcert.certify.kinds.KINDS`), always ordered with the
floors below the certificates; the three of the continuous-time loop are

* ``theorem2``: the smallest gamma with ``P(gamma) >= 0`` (48), in closed form;
* ``tight``: the weighted-storage certificate, an SDP in ``(alpha, gamma^2)``
  re-derived in closed form and verified by eigenvalues (``unavailable`` with the
  reason when its solver fails: the others stand);
* ``linear``: the H-infinity norm of the linearised loop, a floor no certificate
  can beat;

and with a camera, ``sampled``: the gain of the linearised sampled loop.

References
----------
.. [1] The paper, Theorem 2 and equations (47), (48), (52).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from vfcert.errors import InvalidInputError, NotCertifiableError, SolverError
from vfcert.validate import as_gain, as_pose_position, as_rotation
from vfcert.certify.checks import classify_invariance, round_up_verified
from vfcert.certify.kinds import KINDS, Bound, Context
from vfcert.certify.kinds.linear import gamma_linear, linearised_system, sigma_response
from vfcert.certify.kinds.theorem2 import gamma_theorem2
from vfcert.certify.kinds.tight import gamma_tight_for_alpha, solve_tight, tight_lmi
from vfcert.certify.model import K

if TYPE_CHECKING:
    from vfcert.certify.sampled.bracket import Camera

__all__ = [
    "Certificate",
    "certify_gains",
    "with_camera",
    "context_of",
    "classify_invariance",
    "gamma_theorem2",
    "gamma_tight_for_alpha",
    "tight_lmi",
    "solve_tight",
    "gamma_linear",
    "linearised_system",
    "sigma_response",
    "round_up_verified",
]


def context_of(K_c: ArrayLike, K_e: ArrayLike, p_d: ArrayLike, R_d: ArrayLike | None = None,
               camera: Camera | None = None, solve_sdp: bool = True) -> Context:
    """Validate gains and pose and build the :class:`vfcert.certify.kinds.Context` of every kind."""
    p = as_pose_position(p_d)
    R = np.eye(3) if R_d is None else as_rotation(R_d)
    Kc = as_gain(K_c, "K_c")
    Ke = as_gain(K_e, "K_e")
    invariance, Ke_cert = classify_invariance(Ke)
    R_bar = R if invariance != "exact" else None
    return Context(K_c=Kc, K_e=Ke, K_e_certified=Ke_cert, p_d=p, R_d=R, invariance=invariance,
                   K_cert=K(Kc, Ke_cert, p), K_lin=K(Kc, Ke, p, R_bar), camera=camera,
                   solve_sdp=solve_sdp)


def _to_statespace(cert, camera=None, degree=None):
    from vfcert.certify.kinds.linear import linearised_system
    if camera is None:
        return linearised_system(K(cert.K_c, cert.K_e, cert.p_d, cert.R_d if cert.invariance != "exact" else None))
    import control
    from vfcert.certify.sampled.bracket import Camera
    from vfcert.certify.sampled.lifting import LIFT_DEGREE, lifted_system
    if not isinstance(camera, Camera):
        from vfcert.errors import InvalidInputError
        raise InvalidInputError(f"camera must be a vfcert.certify.sampled.bracket.Camera, got {type(camera).__name__}")
    Km = K(cert.K_c, cert.K_e, cert.p_d, cert.R_d if cert.invariance != "exact" else None)
    Ad, Bd, Cd, Dd = lifted_system(Km, camera.frame_rate, camera.delay, LIFT_DEGREE if degree is None else degree)
    return control.ss(Ad, Bd, Cd, Dd, 1.0 / camera.frame_rate)


@dataclass(frozen=True, eq=False)
class Certificate:
    """Verified L2-gain bounds of one gain set at one reference pose, one per kind.

    Attributes
    ----------
    p_d, R_d, K_c, K_e : ndarray
    K_e_certified : ndarray
        K_e as certified (its isotropic floor when the rotation block is anisotropic).
    invariance : str
        ``"exact"`` or ``"isotropic-floor"``; see :func:`classify_invariance`.
    bounds : dict
        kind name -> :class:`vfcert.certify.kinds.Bound`.
    camera : Camera | None
    """

    p_d: np.ndarray
    R_d: np.ndarray
    K_c: np.ndarray
    K_e: np.ndarray
    K_e_certified: np.ndarray
    invariance: str
    bounds: dict
    camera: object = None

    def gamma(self, kind: str) -> float | None:
        """The verified gamma of a kind, or None when the kind has none.

        Parameters
        ----------
        kind : str
            A name of :data:`vfcert.certify.kinds.KINDS` (``"theorem2"``, ``"tight"``, ...).
        """
        b = self.bounds.get(kind)
        return None if b is None else b.gamma

    @property
    def gamma_theorem2(self) -> float | None:
        return self.gamma("theorem2")

    @property
    def gamma_tight(self) -> float | None:
        """The tight certificate's gamma; Theorem 2's when the tight SDP was not solved."""
        return self.gamma("tight")

    @property
    def gamma_linear(self) -> float | None:
        return self.gamma("linear")

    @property
    def gamma_theorem2_exact(self) -> float | None:
        """Theorem 2's unrounded minimum, None when the paper's storage certifies no finite gamma."""
        return self.bounds["theorem2"].data.get("exact")

    @property
    def alpha(self) -> np.ndarray:
        b = self.bounds.get("tight")
        return np.asarray(b.data["alpha"], dtype=float) if b is not None and b.available else np.ones(4)

    @property
    def margin_theorem2(self) -> float | None:
        return self.bounds["theorem2"].margin

    @property
    def margin_tight(self) -> float | None:
        b = self.bounds.get("tight")
        return None if b is None else b.margin

    @property
    def best_gamma(self) -> float:
        """The smallest verified certificate gamma of the continuous-time loop."""
        return min(b.gamma for n, b in self.bounds.items()
                   if b.available and not KINDS[n].floor and not KINDS[n].needs_camera and KINDS[n].channel == "w")

    def storage_kinds(self) -> list[str]:
        """Names of the kinds whose storage certified a gamma here (for the L2 check of a run)."""
        return [n for n, b in self.bounds.items() if b.available and KINDS[n].storage]

    @property
    def verified(self) -> bool:
        """True: a Certificate is only ever constructed after its checks passed."""
        floors = [b.gamma for n, b in self.bounds.items() if KINDS[n].floor and b.available]
        for n, b in self.bounds.items():
            kind = KINDS[n]
            if not b.available or kind.floor:
                continue
            if b.margin is not None and not b.margin >= 0:
                return False
            if kind.channel == "w" and any(f > b.gamma * (1 + 1e-9) for f in floors):
                return False
        certificates = [n for n, b in self.bounds.items() if b.available and not KINDS[n].floor
                        and not KINDS[n].needs_camera and KINDS[n].channel == "w"]
        t, t2 = self.gamma("tight"), self.gamma("theorem2")
        return bool(certificates and (t is None or t2 is None or t <= t2 * (1 + 1e-9)))

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dictionary: the matrices, every bound, and the headline numbers."""
        out = {"p_d": self.p_d.tolist(), "R_d": self.R_d.tolist(),
               "K_c": self.K_c.tolist(), "K_e": self.K_e.tolist(), "invariance": self.invariance,
               "bounds": {n: b.to_dict() for n, b in self.bounds.items()},
               "alpha": self.alpha.tolist(),
               "margins": {n: b.margin for n, b in self.bounds.items() if b.margin is not None},
               "gamma_theorem2_exact": self.gamma_theorem2_exact, "verified": self.verified}
        for n, b in self.bounds.items():
            out[f"gamma_{n}"] = b.gamma
        return out

    def summary_rows(self) -> list[tuple[str, str]]:
        """``[(quantity, value)]`` as the command line and the notebook show them."""
        rows = []
        for n, b in self.bounds.items():
            rows += KINDS[n].summary_rows(b)
        rows += [("alpha", ", ".join(f"{a:.6g}" for a in self.alpha)),
                 ("R_bar invariance", self.invariance),
                 ("verified", "yes" if self.verified else "NO")]
        return rows

    def __repr__(self):
        parts = ", ".join(f"gamma_{n}={'n/a' if b.gamma is None else f'{b.gamma:.10g}'}"
                          for n, b in self.bounds.items())
        margins = ", ".join(f"{b.margin:.2g}" for b in self.bounds.values() if b.margin is not None)
        return (f"Certificate(p_d={self.p_d.tolist()}, {parts}, "
                f"alpha=[{', '.join(f'{a:.4g}' for a in self.alpha)}], margins=({margins}), "
                f"invariance={self.invariance!r}, verified={self.verified})")

    def _repr_html_(self):
        from html import escape
        rows = "".join(f"<tr><td>{escape(k)}</td><td>{escape(v)}</td></tr>"
                       for k, v in self.summary_rows())
        return (f"<table><caption>L2-gain certificate at p_d = {escape(str(self.p_d.tolist()))}"
                f"</caption>{rows}</table>")

    def noise_gain(self, gamma_w: float, tight: bool = True) -> Any:
        """gamma_n, the L2-gain from the measurement error n to e, at ``gamma_w`` (52').

        For Theorem 2's storage, the weighted storage and the joint linear floor
        (:func:`vfcert.certify.noise.noise_gains`); each certified pair is verified by eigenvalues.

        Parameters
        ----------
        gamma_w : float
            The gain granted to the target's motion w, above the kind's own gamma.
        tight : bool
            Also the weighted storage (an SDP); False keeps the closed forms only.
        """
        from vfcert.certify.noise import noise_gains
        return noise_gains(self.K_c, self.K_e, self.p_d, gamma_w, tight)

    def frontier(self, tight: bool = True) -> list:
        """The gamma_w - gamma_n frontier at ten gamma_w (:func:`vfcert.certify.noise.frontier`).

        Parameters
        ----------
        tight : bool
            Also the weighted storage's curve.
        """
        from vfcert.certify.noise import frontier
        return frontier(self.K_c, self.K_e, self.p_d, tight=tight)

    def plot_frontier(self, ax: Any = None, tight: bool = True) -> Any:
        """gamma_n against gamma_w for every storage and the floor, on ``ax`` or pyplot's current axes.

        Parameters
        ----------
        ax : matplotlib Axes | None
            Where to draw; None draws on ``plt.gca()``.
        tight : bool
            Also the weighted storage's curve.

        Returns
        -------
        matplotlib Axes
        """
        if ax is None:
            import matplotlib.pyplot as plt
            ax = plt.gca()
        points = self.frontier(tight)
        gw = [p.gamma_w for p in points]
        for key, style, label in (("theorem2", "--", "Theorem 2's storage"), ("tight", "-.", "weighted storage"),
                                  ("linear", ":", "joint linear floor")):
            ys = [getattr(p, key) for p in points]
            ax.loglog([g for g, y in zip(gw, ys) if y is not None], [y for y in ys if y is not None], style,
                      marker="o", ms=3, label=label)
        ax.axhline(1.0, color="k", lw=0.6)
        ax.set_xlabel("γ_w (target motion)"), ax.set_ylabel("γ_n (measurement error)")
        ax.grid(alpha=0.3, which="both"), ax.legend(fontsize="small")
        return ax

    def to_statespace(self, camera: Camera | None = None, degree: int | None = None) -> Any:
        """The loop as a python-control :class:`control.StateSpace`.

    Without a camera: the loop linearised at ``e = 0``, ``e' = -K e + E0 w`` with output e
    (its H-infinity norm is ``gamma_linear``).  With a :class:`vfcert.certify.sampled.bracket.Camera`:
    the lifted sampled loop as a discrete system of period ``1/F`` whose input is w within
    a frame as a polynomial of ``degree`` (coordinates in an orthonormal basis) and whose
    output's squared norm is the energy of e over the frame; its H-infinity norm is a lower
    bound of the sampled loop's gain (the lower end of ``gamma_sampled``).

    Parameters
    ----------
    camera : Camera | None
        None for the continuous linearised loop.
    degree : int | None
        The polynomial degree of w within a frame (default 3) for the lifted loop.

    Examples
    --------
    >>> import control, vfcert
    >>> cert = vfcert.certify_gains(24, 2.4, [0, 0, 1], tight=False)
    >>> bool(abs(control.norm(cert.to_statespace(), "inf") / cert.gamma_linear - 1) < 1e-9)
    True
    """
        return _to_statespace(self, camera, degree)

    def plot_sigma(self, ax: Any = None, omegas: ArrayLike | None = None, channel: str = "w") -> Any:
        """Singular values of the linearised loop over frequency from one input channel, with its kinds' gammas.

        ``channel="w"`` (the target's motion, ``(sI + K)^-1 E0``) draws the gains from w;
        ``channel="n"`` (the measurement error, ``(sI + K)^-1 E_n``) the gains from n. A gain
        from one input is never drawn on the other's plot; each kind has the line style of
        the registry (:data:`vfcert.certify.kinds.KINDS`). Draws on ``ax``, or, when None, on pyplot's
        current axes while they are empty and else on a new figure's (:func:`vfcert.axes.axes_to_draw_on`:
        it never draws over a plot made before), and returns the axes; the backend is not changed.

        Parameters
        ----------
        ax : matplotlib Axes | None
            Where to draw.
        omegas : array_like | None
            Frequencies [rad/s]; default a log grid around the loop's bandwidth.
        channel : str
            ``"w"`` or ``"n"``.
        """
        if channel not in ("w", "n"):
            raise InvalidInputError(f"channel must be 'w' (target motion) or 'n' (measurement error), got {channel!r}")
        if ax is None:
            from vfcert.axes import axes_to_draw_on
            ax = axes_to_draw_on()
        omegas = np.logspace(-1, 3, 200) if omegas is None else np.asarray(omegas, dtype=float)
        Km = K(self.K_c, self.K_e_certified, self.p_d)
        if channel == "w":
            sig = sigma_response(Km, omegas)
        else:
            from vfcert.certify.noise import E_n
            En = E_n(self.K_e_certified)
            sig = np.array([np.linalg.svd(np.linalg.solve(1j * w * np.eye(12) + Km, En), compute_uv=False)
                            for w in omegas])
        ax.loglog(omegas, sig[:, 0], lw=1.4, label=f"σ_max from {channel}")
        ax.loglog(omegas, sig[:, 1:6], lw=0.5, alpha=0.5, color="gray")
        for n, b in self.bounds.items():
            if b.available and KINDS[n].channel == channel:
                ax.axhline(b.gamma, ls=KINDS[n].line_style, lw=0.9, color="k", label=KINDS[n].label)
        ax.set_xlabel("ω [rad/s]"), ax.set_ylabel(f"σ(G_{channel}(jω))"), ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize="small")
        return ax


def certify_gains(K_c: ArrayLike, K_e: ArrayLike, p_d: ArrayLike, R_d: ArrayLike | None = None,
                  tight: bool = True, camera: Camera | None = None) -> Certificate:
    """Certify the L2-gain of the loop with gains ``(K_c, K_e)`` at reference ``p_d``.

    Parameters
    ----------
    K_c, K_e : float, six numbers or array_like (6, 6)
        Symmetric positive definite gains of the control law (46); ``k`` is ``k I6``.
    p_d : array_like, shape (3,)
        Reference position [m], z > 0.
    R_d : array_like, shape (3, 3), optional
        Reference rotation (gamma does not depend on it; it is recorded and used
        for the linearisation when K_e's rotation block is anisotropic).
    tight : bool
        Also solve the weighted-storage SDP (otherwise the ``tight`` bound is
        Theorem 2's with ``alpha = 1``).
    camera : vfcert.certify.sampled.bracket.Camera | None
        Also bound the linearised sampled loop on this camera (kind ``sampled``).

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
    ctx = context_of(K_c, K_e, p_d, R_d, camera, solve_sdp=tight)
    bounds: dict[str, Bound] = {}
    for name, kind in KINDS.items():
        if kind.needs_camera and camera is None:
            continue
        bounds[name] = kind.compute(ctx, bounds)
    cert = Certificate(p_d=ctx.p_d, R_d=ctx.R_d, K_c=ctx.K_c, K_e=ctx.K_e,
                       K_e_certified=ctx.K_e_certified, invariance=ctx.invariance, bounds=bounds,
                       camera=camera)
    certificates = {n: b for n, b in bounds.items()
                    if not KINDS[n].floor and not KINDS[n].needs_camera and KINDS[n].channel == "w"}
    if not any(b.available for b in certificates.values()):
        raise NotCertifiableError("no certificate holds: " + "; ".join(
            f"{n}: {b.status.removeprefix('unavailable: ')}" for n, b in certificates.items()))
    if not cert.verified:
        raise SolverError("certificate failed its own checks: "
                          + ", ".join(f"{n} = {b.gamma!r}" for n, b in bounds.items()))
    return cert


def with_camera(cert: Certificate, camera: Camera) -> Certificate:
    """``cert`` with the ``sampled`` bound of the linearised sampled loop on ``camera`` added."""
    ctx = context_of(cert.K_c, cert.K_e, cert.p_d, cert.R_d, camera)
    sampled = KINDS["sampled"].compute(ctx, cert.bounds)
    return Certificate(**{**cert.__dict__, "bounds": {**cert.bounds, "sampled": sampled}, "camera": camera})
