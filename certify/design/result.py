"""The result of a gain design: the verified certificate and how the gains were obtained.

A :class:`Design` is built only by :func:`vfcert.certify.design.verify.verified_design` and the
region and noise-aware designers, after the gains were re-certified from themselves.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import os
from typing import Any

from vfcert.certify.certificate import Certificate
from vfcert.certify.files.gainset import GainSet
from vfcert.certify.limits import Limits

__all__ = ["Design"]


@dataclass(frozen=True, eq=False)
class Design:
    """A designed, verified gain set and how it was obtained.

    Attributes
    ----------
    certificate : Certificate
        Re-derived from the gains alone.
    structure, objective, certificate_kind : str
    limits : Limits
    target_gamma : float | None
    effort : float
        ``w_c tr K_c + w_e tr K_e``.
    rate : float
        ``lambda_max(K)`` [1/s].
    limit_slacks : dict
    solver : dict
        The solver record of the last SDP (status, tolerance, times).
    iterations : int
        SDPs solved (alternating SDPs for the weighted storage).
    history : tuple
        The verified gamma after each iteration.
    camera : dict | None
        The camera the design was made for (frame rate, delay, margin), if any.
    region : RegionCertificate | None
        For a design over a region: Theorem 2's γ over it, verified at every vertex.
    noise : dict | None
        For a noise-aware design: the bound G on gamma_n and the certified pair.
    real_loop : dict | None
        For a real-loop design: the level, the proven bound rho(c) there and the local gamma,
        re-derived from the gains (:func:`vfcert.certify.design.realloop.record.verify_real_loop`).
    """

    certificate: Certificate
    structure: str
    limits: Limits
    objective: str
    certificate_kind: str
    target_gamma: float | None
    effort: float
    rate: float
    limit_slacks: dict
    solver: dict
    iterations: int = 1
    history: tuple = field(default_factory=tuple)
    camera: dict | None = None
    region: Any = None  # a vfcert.certify.region.polytope.RegionCertificate for a region design
    noise: dict | None = None  # the measurement channel's record of a noise-aware design
    real_loop: dict | None = None  # the real loop's record of a real-loop design

    @property
    def gamma(self) -> float | None:
        """The verified gamma of the certificate kind the design optimised (over the region, for one)."""
        if self.region is not None:
            return self.region.gamma_theorem2
        if self.real_loop is not None:
            return self.real_loop["local_gamma"]
        return self.certificate.gamma(self.certificate_kind)

    def record(self) -> dict:
        """The ``design`` record a gain-set file keeps."""
        extra = {"noise": self.noise} if self.noise is not None else {}
        if self.real_loop is not None:
            from vfcert.certify.design.realloop.record import file_record
            extra["real_loop"] = file_record(self.real_loop)  # the SDP's own gamma stays in the solver's record
        return {**extra, "objective": self.objective, "certificate": self.certificate_kind,
                "target_gamma": self.target_gamma, "effort": self.effort, "rate": self.rate,
                "iterations": self.iterations, "limit_slacks": self.limit_slacks}

    def save(self, path: str | os.PathLike) -> str:
        """Write this design as a gain-set file (``.json .yaml .mat .csv .npz``).

        Parameters
        ----------
        path : str or path-like
            The format follows the extension; written atomically.
        """
        return GainSet.from_design(self).save(path)

    def __repr__(self):
        gammas = ", ".join(f"gamma_{n}={'n/a' if b.gamma is None else f'{b.gamma:.10g}'}"
                           for n, b in self.certificate.bounds.items())
        return (f"Design({self.structure}, objective={self.objective}, optimised={self.certificate_kind}, "
                f"{gammas}, effort={self.effort:.4g}, rate={self.rate:.4g} 1/s)")

    def _repr_html_(self):
        return (f"<p><b>Design</b> ({self.structure}, {self.objective}, {self.certificate_kind}): "
                f"effort {self.effort:.4g}, rate {self.rate:.4g} 1/s, solver "
                f"{self.solver.get('status')} (tol {self.solver.get('tolerance')})</p>"
                + self.certificate._repr_html_())
