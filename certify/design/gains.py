"""Gain design: the gains that certify the smallest gamma, or the least effort for a target.

The orchestration over the builders (:mod:`vfcert.certify.lmi`), the Theorem 2
SDP (:mod:`vfcert.certify.design.theorem2`), the weighted-storage co-design
(:mod:`vfcert.certify.design.codesign`) and the verification of every result
(:mod:`vfcert.certify.design.verify`).  Every returned design is re-certified by
:func:`vfcert.certify.certificate.certify_gains` from the gains alone; the solver's
own gamma is never reported.

References
----------
.. [1] The paper, Theorem 2, eqs. (46)-(48).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable

from numpy.typing import ArrayLike

from vfcert.errors import InvalidInputError
from vfcert.validate import as_pose_position
from vfcert.certify.design.codesign import tight_design
from vfcert.certify.design.theorem2 import theorem2_design
from vfcert.certify.limits import Limits
from vfcert.certify.model import check_target_gamma
from vfcert.certify.lmi import STRUCTURES
from vfcert.certify.design.result import Design

if TYPE_CHECKING:
    from vfcert.certify.sampled.bracket import Camera

__all__ = ["STRUCTURES", "OBJECTIVES", "CERTIFICATES", "design"]

OBJECTIVES = ("gamma", "effort")
CERTIFICATES = ("theorem2", "tight")


def design(p_d: ArrayLike, structure: str = "scalar", limits: Limits | None = None, objective: str = "gamma",
           target_gamma: float | None = None, certificate: str = "theorem2", R_d: ArrayLike | None = None,
           camera: Camera | None = None, stability_margin: float = 0.8,
           constraints: Callable[[dict], Any] | None = None, real_loop: Any = None) -> Design:
    """Design gains that certify the smallest gamma, or the least effort for a target gamma.

    Parameters
    ----------
    p_d : array_like, shape (3,)
        Reference position, z > 0.
    structure : {"scalar", "diagonal", "block", "full"}
        ``scalar``: ``k_c I6, k_e I6``; ``diagonal``: six entries each, K_e's rotation
        entries tied; ``block``: ``K_c = diag(SPD3, SPD3)``, ``K_e = diag(SPD3, k I3)``;
        ``full``: K_c SPD 6x6, K_e as in ``block``.
    limits : Limits | None
    objective : {"gamma", "effort"}
        Minimise gamma, or minimise ``w_c tr K_c + w_e tr K_e`` subject to
        ``gamma <= target_gamma``.
    target_gamma : float | None
        The target of the ``effort`` objective.
    certificate : {"theorem2", "tight"}
        Which certificate the design optimises (``tight``: alternating SDPs).
    R_d : array_like, shape (3, 3), optional
    camera : vfcert.certify.sampled.bracket.Camera | None
        Design for this camera: every SDP gets ``lambda_max(K) <= mu c_d F`` (the
        sampled loop's stability with margin ``mu``), and the result records F, d,
        mu, F_min and the sampled-loop gain bracket.
    stability_margin : float
        ``mu`` in (0, 1), default 0.8.
    constraints : callable, optional
        The user's own cvxpy constraints: called with ``{"K_c", "K_e", "K"}`` (cvxpy
        expressions of the gains and of K (47)), it returns a list of constraints that
        every design SDP adds.  The result is re-verified like every design.
    real_loop : vfcert.certify.design.realloop.record.RealLoop or dict, optional
        Design for the real loop instead (:mod:`vfcert.certify.design.realloop.design`): the
        gains with the least proven local L2 gain on a required level (``level`` or ``radius``
        = (mm, deg)), or with the largest proven level on which it is <= ``target_gamma``; the
        camera (``focal_length``, ``image_size``, ``min_depth``, ``features``) is that of
        ``vfcert roa``. Goes with objective ``gamma`` and certificate ``theorem2`` only; the
        result's ``real_loop`` is re-derived from the gains.

    Examples
    --------
    >>> import vfcert
    >>> d = vfcert.design([0, 0, 1], "diagonal", vfcert.Limits(kc_max=24, ke_max=2.4),
    ...                   constraints=lambda v: [v["K_c"][0, 0] <= 10])
    >>> bool(d.certificate.K_c[0, 0] <= 10 * (1 + 1e-6)) and d.certificate.verified
    True

    Returns
    -------
    Design
        With a :class:`vfcert.certify.certificate.Certificate` re-derived from the gains alone.

    Raises
    ------
    InvalidInputError, InfeasibleLimitsError, SolverError

    References
    ----------
    Theorem 2, eq. (48); ``docs/theory.rst``.
    """
    p_d = as_pose_position(p_d)
    limits = Limits() if limits is None else limits
    if not isinstance(limits, Limits):
        raise InvalidInputError(f"limits must be a vfcert.Limits, got {type(limits).__name__}")
    if structure not in STRUCTURES:
        raise InvalidInputError(f"unknown structure {structure!r}; choose one of {', '.join(STRUCTURES)}")
    if objective not in OBJECTIVES:
        raise InvalidInputError(f"unknown objective {objective!r}; choose gamma or effort")
    if certificate not in CERTIFICATES:
        raise InvalidInputError(f"unknown certificate {certificate!r}; choose theorem2 or tight")
    if objective == "effort":
        if target_gamma is None:
            raise InvalidInputError("objective 'effort' needs a finite positive target gamma")
        target_gamma = check_target_gamma(target_gamma)
    elif target_gamma is not None:
        raise InvalidInputError("a target gamma goes with objective 'effort'")
    if real_loop is not None:
        if objective != "gamma" or certificate != "theorem2" or constraints is not None:
            raise InvalidInputError("a real-loop design minimises the local gamma of the real loop: it goes with "
                                    "objective 'gamma', certificate 'theorem2' and no extra constraints")
    if camera is not None:
        return _camera_design(p_d, structure, limits, objective, target_gamma, certificate, R_d,
                              camera, stability_margin, constraints, real_loop)
    if real_loop is not None:
        from vfcert.certify.design.realloop.design import realloop_design
        return realloop_design(p_d, R_d, structure, limits, real_loop)
    if certificate == "tight":
        return tight_design(p_d, R_d, structure, limits, objective, target_gamma, constraints=constraints)
    return theorem2_design(p_d, R_d, structure, limits, objective, target_gamma, constraints)


def _camera_design(p_d, structure, limits, objective, target_gamma, certificate, R_d, camera, mu, constraints=None,
                   real_loop=None):
    from vfcert.certify.certificate import with_camera
    from vfcert.certify.sampled.bracket import Camera
    if not isinstance(camera, Camera):
        raise InvalidInputError(f"camera must be a vfcert.certify.sampled.bracket.Camera, got {type(camera).__name__}")
    if isinstance(mu, bool) or not isinstance(mu, (int, float)) or not 0 < mu < 1:
        raise InvalidInputError(f"stability margin mu must be in (0, 1), got {mu!r}")
    if camera.jitter is not None and camera.delay > 0:
        raise InvalidInputError("with latency (delay >= 1) only periodic frames are certified: "
                                "design without --jitter, or with delay 0")
    record = camera.design_record(mu)
    d = design(p_d, structure, limits.capped_rate(record["rate_bound"]), objective, target_gamma, certificate, R_d,
               constraints=constraints, real_loop=real_loop)
    cert = with_camera(d.certificate, camera)
    return Design(**{**d.__dict__, "certificate": cert, "camera": record})
