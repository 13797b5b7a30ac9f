"""Simulation results, the summary numbers and the L2 check of (52).

References
----------
.. [1] The paper, eq. (52); DESIGN §4-5.
"""

from dataclasses import dataclass, field
import io
import json
import math
import os

import numpy as np

from certify.errors import InvalidInputError
from certify.gainfile import atomic_write

__all__ = ["SimResult", "L2Check", "check_l2", "summarise"]


@dataclass(frozen=True)
class L2Check:
    """Smallest slack of ``int|e|^2 <= gamma^2 int|w|^2 + 2 V(0)`` over every T of a run."""

    gamma: float
    storage: str
    V0: float
    min_slack: float
    at_time: float
    holds: bool
    max_budget_used: float = None  # max over T of int|e|^2 / (gamma^2 int|w|^2 + 2 V(0))

    def to_dict(self):
        return dict(self.__dict__)


@dataclass(frozen=True, eq=False)
class SimResult:
    """One run: time series (true and measured errors, inputs, storage, diagnostics) and summary.

    Series have a leading time axis.  ``status`` is ``"ok"`` or the reason the run
    stopped (a feature behind the camera or out of the image, J losing rank,
    divergence); series then end at the stop.
    """

    t: np.ndarray
    series: dict
    summary: dict
    status: str
    params: dict = field(default_factory=dict)

    @property
    def ok(self):
        return self.status == "ok"

    def save(self, path):
        """``path.npz`` (series) and ``path.json`` (summary, status, parameters), atomically."""
        path = os.fspath(path)
        base = path[:-4] if path.endswith(".npz") else path
        meta = {"summary": self.summary, "status": self.status, "params": self.params}
        buf = io.BytesIO()
        np.savez_compressed(buf, t=self.t, meta=np.array(json.dumps(meta, default=float)),
                            **{f"series_{k}": v for k, v in self.series.items()})
        atomic_write(base + ".npz", buf.getvalue(), mode="wb")
        atomic_write(base + ".json", json.dumps(meta, indent=2, default=float) + "\n")
        return base + ".npz"

    @classmethod
    def load(cls, path):
        try:
            with np.load(os.fspath(path), allow_pickle=False) as z:
                meta = json.loads(str(z["meta"]))
                series = {k[7:]: z[k] for k in z.files if k.startswith("series_")}
                t = z["t"]
        except (OSError, KeyError, ValueError) as exc:
            raise InvalidInputError(f"{path}: not a vfcert simulation result ({exc})") from None
        return cls(t=t, series=series, summary=meta["summary"], status=meta["status"],
                   params=meta.get("params", {}))


def _settling_time(t, e_norm, t_stop, rel=0.02, floor=1e-3):
    """Time after ``t_stop`` from which ``|e|`` stays below ``floor + rel |e(t_stop)|``."""
    if t_stop is None or t[-1] <= t_stop:
        return None
    i0 = int(np.searchsorted(t, t_stop))
    thr = floor + rel * e_norm[i0]
    above = np.flatnonzero(e_norm[i0:] > thr)
    if above.size == 0:
        return 0.0
    if above[-1] == len(e_norm) - i0 - 1:
        return math.inf  # not settled within the run
    return float(t[i0 + above[-1] + 1] - t_stop)


def summarise(t, series, integrals, moving_until=None):
    """Summary numbers of a run (all with the true e)."""
    e = np.concatenate([series["e_c"], series["e_e"]], axis=1)
    e_norm = np.linalg.norm(e, axis=1)
    int_e2, int_w2 = float(integrals[-1, 0]), float(integrals[-1, 1])
    V0 = float(series["storage"][0].sum())
    moving = t < moving_until if moving_until is not None else np.ones_like(t, dtype=bool)
    return {
        "int_e2": int_e2, "int_w2": int_w2, "V0": V0,
        "empirical_gain": math.sqrt(int_e2 / int_w2) if int_w2 > 0 else None,
        "final_error": float(e_norm[-1]), "max_error_moving": float(e_norm[moving].max()),
        "settling_time": _settling_time(t, e_norm, moving_until),
        "max_measurement_error": float(np.abs(series["e_e_meas"] - series["e_e"]).max()),
        "max_cond_J": float(series["cond"].max()), "duration": float(t[-1]),
        "max_orthogonality_error": float(series["orthogonality_error"].max()),
    }


def check_l2(result, certificate, kind="theorem2"):
    """Evaluate (52) at every T along the run with the certificate's gamma and storage.

    Parameters
    ----------
    result : SimResult
    certificate : certify.Certificate
    kind : {"theorem2", "tight"}
        Theorem 2's V (alpha = 1) or the weighted ``V_alpha`` of the tight certificate.

    Returns
    -------
    L2Check
        Smallest value of ``gamma^2 int_0^T |w|^2 + 2 V(0) - int_0^T |e|^2`` and where.

    References
    ----------
    Eq. (52).
    """
    if kind == "tight":
        gamma, alpha = certificate.gamma_tight, np.asarray(certificate.alpha)
    elif kind == "theorem2":
        gamma, alpha = certificate.gamma_theorem2, np.ones(4)
    else:
        raise InvalidInputError(f"unknown certificate kind {kind!r}")
    I = result.series["integrals"]
    V0 = float(result.series["storage"][0] @ alpha)
    slack = gamma ** 2 * I[:, 1] + 2 * V0 - I[:, 0]
    # T = 0 gives 2 V(0) >= 0 trivially: the smallest slack is sought over T > 0
    k = 1 + int(np.argmin(slack[1:])) if len(slack) > 1 else 0
    budget = gamma ** 2 * I[:, 1] + 2 * V0
    used = np.divide(I[:, 0], budget, out=np.zeros(len(budget)), where=budget > 0)
    return L2Check(gamma=float(gamma), storage=kind, V0=V0, min_slack=float(slack[k]),
                   at_time=float(result.t[k]), holds=bool(slack[k] >= 0),
                   max_budget_used=float(used.max()))
