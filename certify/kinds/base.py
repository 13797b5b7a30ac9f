"""The interface of a certificate kind, the context it is computed in, and its bound.

A kind (one module in this package, one entry in :data:`vfcert.certify.kinds.KINDS`)
computes a bound on the L2-gain of a gain set, says which test verifies a bound at
a given gamma, and re-verifies a stored bound.  Everything else (certificates, gain
files, ``check``, the L2 check of a run, tables, figures) loops over the registry.
"""

from dataclasses import dataclass, field
import math

import numpy as np

from vfcert.errors import GainFileError

__all__ = ["Context", "Bound", "CertificateKind"]


@dataclass(frozen=True, eq=False)
class Context:
    """What every kind may use: validated gains, pose and the closed-loop matrices.

    ``K_cert`` is K (47) with ``K_e_certified`` (exact for every R_bar); ``K_lin`` is
    K with the true K_e at ``R_bar = R_d`` (the linearisation); ``camera`` is a
    :class:`vfcert.certify.sampled.bracket.Camera` or None; ``solve_sdp`` False asks the
    kinds that need a solver for their cheapest sound bound instead.
    """

    K_c: np.ndarray
    K_e: np.ndarray
    K_e_certified: np.ndarray
    p_d: np.ndarray
    R_d: np.ndarray
    invariance: str
    K_cert: np.ndarray
    K_lin: np.ndarray
    camera: object = None
    solve_sdp: bool = True


@dataclass(frozen=True, eq=False)
class Bound:
    """One kind's bound on the L2-gain.

    Attributes
    ----------
    kind : str
    gamma : float | None
        The verified value (None when the kind has none: unavailable, or unstable).
    margin : float | None
        The kind's check at ``gamma`` (smallest eigenvalue of its LMI, >= 0).
    status : str
        ``"verified"``, ``"floor"`` (the linear floor, exact and not a certificate),
        ``"unstable: ..."`` or ``"unavailable: reason"``.
    data : dict
        Kind-specific numbers (storage weights, bracket, camera).
    solver : dict
        The solver record, when a solver was used.
    """

    kind: str
    gamma: float | None
    margin: float | None
    status: str
    data: dict = field(default_factory=dict)
    solver: dict = field(default_factory=dict)

    @property
    def available(self):
        return self.gamma is not None

    def to_dict(self):
        from vfcert.io import json_safe
        return json_safe({"gamma": self.gamma, "margin": self.margin, "status": self.status,
                          "data": self.data, "solver": self.solver})


class CertificateKind:
    """Base class of a certificate kind (subclass it in one module, register one instance).

    Attributes
    ----------
    name : str
        The registry key and the file's key (``"theorem2"``).
    label : str
        How tables and figures name it (``"γ Theorem 2"``).
    floor : bool
        A lower bound no certificate can beat (the linear floor), not a certificate.
    optional : bool
        A failure to compute it leaves the kind "unavailable" instead of failing the
        whole certificate.
    needs_camera : bool
        Computed only when the context has a camera.
    storage : bool
        Has a storage function for the L2 check (52) of a run.
    resolution : float
        Relative resolution of its gamma: the test fails at ``gamma (1 - resolution)``.
    line_style : str
        Matplotlib line style of its level in figures.
    channel : str
        The input the gain is from: ``"w"`` (the target's motion, eq. (52)) or ``"n"``
        (the measurement error, (52')). Only ``"w"`` kinds are compared with each other,
        with the linear floor and with a run's empirical gain.
    """

    name = "kind"
    label = "γ"
    floor = False
    optional = False
    needs_camera = False
    storage = False
    resolution = 1e-6
    line_style: str | tuple = "--"
    channel = "w"
    registry: dict = {}  # the registry this kind is in (set by vfcert.certify.kinds)

    def compute(self, ctx, bounds):
        """The kind's bound in ``ctx``; ``bounds`` holds the kinds computed before it."""
        raise NotImplementedError

    def holds(self, ctx, gamma, data):
        """True when the kind's test verifies L2-gain <= gamma (for a floor: gamma >= floor)."""
        raise NotImplementedError

    def margin_at(self, ctx, gamma, data):
        """The kind's check at gamma as a number (>= 0 when it holds), or None."""
        return None

    def storage_weights(self, bound):
        """The weights alpha of the storage the bound was proved with (kinds with ``storage``)."""
        raise NotImplementedError

    def summary_rows(self, bound):
        """``[(quantity, value)]`` rows of this bound for tables."""
        if bound.gamma is None:
            return [(f"gamma_{self.name}", bound.status)]
        rows = [(f"gamma_{self.name}", f"{bound.gamma:.10g}")]
        if bound.margin is not None:
            rows.append((f"margin {self.name}", f"{bound.margin:.3g}"))
        return rows

    def verify_stored(self, ctx, stored, where):
        """Re-verify a stored bound (a :meth:`vfcert.certify.kinds.base.Bound.to_dict`); returns the Bound.

        Raises
        ------
        GainFileError
            With ``where`` and the reason.
        """
        if not isinstance(stored, dict):
            raise GainFileError(f"{where}: must be an object")
        gamma, data = stored.get("gamma"), stored.get("data") or {}
        if not isinstance(data, dict):
            raise GainFileError(f"{where}: field 'data' must be an object")
        status = stored.get("status")
        if not isinstance(status, str):
            raise GainFileError(f"{where}: field 'status' must be a string")
        if gamma is None:
            if status in ("verified", "floor"):
                raise GainFileError(f"{where}: status {status!r} without a gamma")
            if stored.get("margin") is not None:
                raise GainFileError(f"{where}: a margin without a gamma")
            return Bound(self.name, None, None, status, data, stored.get("solver") or {})
        want = "floor" if self.floor else "verified"
        if status != want:  # exactly as the kind writes it: "verified for every camera..." is not "verified"
            raise GainFileError(f"{where}: status {status!r} with a gamma (a bound with a gamma is {want!r})")
        if isinstance(gamma, bool) or not isinstance(gamma, (int, float)) or not math.isfinite(gamma) \
                or gamma <= 0:
            raise GainFileError(f"{where}: gamma must be a positive number, got {gamma!r}")
        try:
            ok = self.holds(ctx, float(gamma), data)
            margin = self.margin_at(ctx, float(gamma), data)
        except (TypeError, ValueError, KeyError) as exc:
            raise GainFileError(f"{where}: malformed data ({exc})") from None
        except ArithmeticError:  # e.g. gamma^2 overflows: no meaningful certificate
            raise GainFileError(f"{where}: gamma = {gamma!r} is outside the numerical range") from None
        if not ok:
            raise GainFileError(f"{where}: gamma = {gamma!r} does not verify "
                                f"({'below the floor' if self.floor else 'its test fails'})")
        stored_margin = stored.get("margin")
        if margin is None and stored_margin is not None:  # a number the kind does not compute is not carried
            raise GainFileError(f"{where}: a margin {stored_margin!r} where this kind has none")
        if margin is not None and not (isinstance(stored_margin, (int, float))
                                       and math.isclose(stored_margin, margin, rel_tol=1e-6, abs_tol=1e-9)):
            raise GainFileError(f"{where}: stored margin {stored_margin!r} disagrees with the "
                                f"recomputed {margin!r}")
        return Bound(self.name, float(gamma), margin, status, data, stored.get("solver") or {})
