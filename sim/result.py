"""Simulation results, the summary numbers and the L2 check of (52).

References
----------
.. [1] The paper, eq. (52); docs/theory.rst.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import contextlib
import io
import json
import math
import os

import numpy as np
from typing import Any

from vfcert.errors import InvalidInputError, MissingDependencyError
from vfcert.io import atomic_write, json_safe

__all__ = ["SimResult", "L2Check", "L2TwoChannelCheck", "check_l2", "check_l2_two_channel", "measurement_error",
           "storage_kinds", "summarise", "json_safe"]  # json_safe: vfcert.io


@dataclass(frozen=True)
class L2Check:
    """Smallest slack of ``int|e|^2 <= gamma^2 int|w|^2 + 2 V(0)`` over every T of a run."""

    gamma: float
    storage: str
    V0: float
    min_slack: float
    at_time: float
    holds: bool
    max_budget_used: float | None = None  # max over T of int|e|^2 / (gamma^2 int|w|^2 + 2 V(0))

    def to_dict(self):
        return dict(self.__dict__)


@dataclass(frozen=True, eq=False)
class SimResult:
    """One run: time series (true and measured errors, inputs, storage, diagnostics) and summary.

    Series have a leading time axis.  ``status`` is ``"ok"`` or the reason the run
    stopped (a feature behind the camera or out of the image, J losing rank,
    divergence); series then end at the stop.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times [s].
    series : dict
        Name -> array with a leading axis of length N (see :meth:`to_pandas` for the names).
    summary : dict
        Empirical gain, final error, settling time, the L2 checks, ...
    status : str
        ``"ok"`` or why the run stopped.
    params : dict
        The gains, pose, scenario and loop configuration of the run.
    """

    t: np.ndarray
    series: dict
    summary: dict
    status: str
    params: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    json_safe = staticmethod(json_safe)

    def to_dict(self) -> dict:
        """Everything as JSON-ready lists (strict: a non-finite number becomes None)."""
        return json_safe({"t": self.t, "series": {k: np.asarray(v) for k, v in self.series.items()},
                          "summary": self.summary, "status": self.status, "params": self.params})

    @classmethod
    def from_dict(cls, d: dict, source: str = "<dict>") -> SimResult:
        """Inverse of :meth:`to_dict`; every missing or mistyped field is named.

        Parameters
        ----------
        d : dict
            As :meth:`to_dict` gives.
        source : str
            Named in error messages.
        """
        if not isinstance(d, dict):
            raise InvalidInputError(f"{source}: a simulation run must be an object")
        for key, kind in (("t", list), ("series", dict), ("summary", dict), ("status", str)):
            if not isinstance(d.get(key), kind):
                raise InvalidInputError(f"{source}: field {key!r} must be a {kind.__name__}")
        try:
            t = np.array(d["t"], dtype=float)
            series = {k: np.array(v, dtype=float) for k, v in d["series"].items()}
        except (TypeError, ValueError):
            raise InvalidInputError(f"{source}: field 't' or 'series' holds something that is not a number") from None
        for k, v in series.items():
            if v.shape[:1] != t.shape:
                raise InvalidInputError(f"{source}: series {k!r} has {v.shape[:1]} samples, t has {t.shape}")
        return cls(t=t, series=series, summary=d["summary"], status=d["status"],
                   params=d.get("params") or {})

    def to_pandas(self) -> Any:
        """The series as a pandas DataFrame indexed by t [s], one named column per component.

        Columns: ``e_c_x, e_c_y, e_c_z`` [m] and ``e_c_wx, e_c_wy, e_c_wz`` [rad] (the position, then the
        rotation, of each 6-vector), ``e_e_*``, ``e_e_meas_*``, ``e_r_*`` likewise, ``u_c_*``, ``u_e_*``,
        ``V_wo_*`` [m/s, rad/s], ``storage_p_ec, storage_phi_ec, storage_p_ee, storage_phi_ee``, ``int_e2``,
        ``int_w2``, ``cond``, ``z_min`` [m], ``orthogonality_error``, and the image ``f1_x, f1_y, ...`` [px].
        ``df.attrs["units"]`` gives each column's unit.
        """
        try:
            import pandas as pd
        except ImportError:
            raise MissingDependencyError("pandas", "SimResult.to_pandas", extra="pandas") from None
        comps = ("x", "y", "z", "wx", "wy", "wz")
        velocity = ("u_c", "u_e", "V_wo")
        cols, units = {}, {}
        for name, v in self.series.items():
            v = np.asarray(v)
            if name == "integrals":
                cols["int_e2"], cols["int_w2"] = v[:, 0], v[:, 1]
                units["int_e2"], units["int_w2"] = "(m^2 + rad^2) s", "(m^2 + rad^2) / s"
            elif name == "storage":
                for j, c in enumerate(("p_ec", "phi_ec", "p_ee", "phi_ee")):
                    cols[f"storage_{c}"] = v[:, j]
                    units[f"storage_{c}"] = "m^2" if c.startswith("p_") else "1"
            elif name == "f":
                for j in range(v.shape[1]):
                    cols[f"f{j // 2 + 1}_{'xy'[j % 2]}"] = v[:, j]
                    units[f"f{j // 2 + 1}_{'xy'[j % 2]}"] = "px"
            elif v.ndim == 2 and v.shape[1] == 6:
                for j, c in enumerate(comps):
                    cols[f"{name}_{c}"] = v[:, j]
                    units[f"{name}_{c}"] = ("m", "rad")[j >= 3] + ("/s" if name in velocity else "")
            else:
                cols[name] = v.reshape(len(self.t), -1)[:, 0]
                units[name] = "m" if name == "z_min" else "1"
        df = pd.DataFrame(cols, index=pd.Index(self.t, name="t"))
        df.attrs["units"] = {"t": "s", **units}
        return df

    def plot(self, ax: Any = None) -> Any:
        """Norm of the true error ``e = [e_c; e_e]`` over time, on ``ax`` (or on empty or new axes).

        Without ``ax`` it draws on pyplot's current axes while they are empty, else on a new figure's
        (:func:`vfcert.axes.axes_to_draw_on`: never over a plot made before); the backend is not
        changed.  Returns the axes.

        Parameters
        ----------
        ax : matplotlib Axes | None
            Where to draw.

        Examples
        --------
        >>> import matplotlib
        >>> matplotlib.use("Agg")
        >>> import vfcert
        >>> run = vfcert.simulate(24, 2.4, [0, 0, 1], "static", progress=False)  # doctest: +SKIP
        >>> run.plot().get_xlabel()  # doctest: +SKIP
        't [s]'
        """
        if ax is None:
            from vfcert.axes import axes_to_draw_on
            ax = axes_to_draw_on()
        e = np.concatenate([self.series["e_c"], self.series["e_e"]], axis=1)
        ax.plot(self.t, np.linalg.norm(e, axis=1), lw=1.2, label="‖e‖")
        ax.set_xlabel("t [s]"), ax.set_ylabel("‖e‖ [m, rad]"), ax.grid(alpha=0.3)
        ax.set_title(f"{self.params.get('scenario', {}).get('name', 'run')}: {self.status}", fontsize="medium")
        return ax

    def __repr__(self):
        s = self.summary
        g = s.get("empirical_gain")
        return (f"SimResult({self.params.get('scenario', {}).get('name', 'run')}, status={self.status!r}, "
                f"t = 0..{self.t[-1]:.4g} s, empirical_gain={'n/a' if g is None else f'{g:.4g}'}, "
                f"final_error={s.get('final_error', float('nan')):.3g})")

    def _repr_html_(self):
        from html import escape
        rows = "".join(f"<tr><td>{escape(str(k))}</td><td>{escape(f'{v:.6g}' if isinstance(v, float) else str(v))}</td></tr>"
                       for k, v in {"status": self.status, **self.summary}.items())
        return f"<table><caption>simulation run</caption>{rows}</table>"

    @staticmethod
    def paths(path: str | os.PathLike) -> tuple[str, str]:
        """The two files :meth:`save` writes for ``path``: ``(FILE.npz, FILE.json)``.

        Parameters
        ----------
        path : str or path-like
            With or without the ``.npz`` extension.
        """
        path = os.fspath(path)
        base = path[:-4] if path.endswith(".npz") else path
        return base + ".npz", base + ".json"

    def save(self, path: str | os.PathLike) -> str:
        """``path.npz`` (series) and ``path.json`` (summary, status, parameters), atomically.

        Parameters
        ----------
        path : str or path-like
            With or without the ``.npz`` extension.
        """
        npz_path, json_path = self.paths(path)
        meta = json_safe({"summary": self.summary, "status": self.status, "params": self.params})
        buf = io.BytesIO()
        np.savez_compressed(buf, t=self.t, meta=np.array(json.dumps(meta, allow_nan=False)),
                            **{f"series_{k}": v for k, v in self.series.items()})
        # an earlier run's summary goes first: a write cut short leaves a run without its summary,
        # never a summary of another run beside it
        with contextlib.suppress(FileNotFoundError):
            os.unlink(json_path)
        atomic_write(npz_path, buf.getvalue(), mode="wb")
        atomic_write(json_path, json.dumps(meta, indent=2, allow_nan=False) + "\n")
        return npz_path

    @classmethod
    def load(cls, path: str | os.PathLike) -> SimResult:
        """A run saved by :meth:`save`.

        Parameters
        ----------
        path : str or path-like
            The ``.npz`` file.
        """
        try:
            with np.load(os.fspath(path), allow_pickle=False) as z:
                meta = json.loads(str(z["meta"]))
                series = {k[7:]: z[k] for k in z.files if k.startswith("series_")}
                t = z["t"]
        except (OSError, KeyError, ValueError) as exc:
            raise InvalidInputError(f"{path}: not a vfcert simulation result ({exc})") from None
        return cls.from_dict({"t": t.tolist(), "series": {k: v.tolist() for k, v in series.items()},
                              **meta}, os.fspath(path))


def _settling_time(t, e, t_stop, rel=0.02, floor=1e-3, noise_rms=None):
    """Time after ``t_stop`` from which ``|e - e(T)|`` stays below ``floor + rel |e(t_stop) - e(T)|``.

    Measured from the final value, not from zero: with a calibration error e settles at a bias.
    With pixel noise (``noise_rms``: the steady-state RMS of e it causes in the linearised
    loop) the final value is the mean of the last fifth and the band is widened by
    ``8 noise_rms``. ``inf`` when the run does not settle (the last fifth after ``t_stop``
    leaves the band: an oscillation or a drift); None when the target never stops.
    """
    if t_stop is None or t[-1] <= t_stop:
        return None
    i0 = int(np.searchsorted(t, t_stop))
    tail = i0 + int(0.8 * (len(t) - i0))
    if noise_rms:
        final = e[tail:].mean(axis=0)
        floor = floor + 8.0 * noise_rms
    else:
        final = e[-1]
    dist = np.linalg.norm(e - final, axis=1)
    thr = floor + rel * dist[i0]
    if np.any(dist[tail:-1] > thr) or _oscillates(e[i0:], floor):
        return math.inf
    above = np.flatnonzero(dist[i0:] > thr)
    if above.size == 0:
        return 0.0
    return float(t[i0 + above[-1] + 1] - t_stop)


def _oscillates(e, floor):
    """The second half of the rest swings as far as the first half did: no decay (e.g. a limit cycle)."""
    n = len(e)
    if n < 8:
        return False
    first, second = e[: n // 2], e[n // 2:]
    spread = lambda x: float(np.linalg.norm(x.max(axis=0) - x.min(axis=0)))  # noqa: E731
    return spread(second) > max(floor, 0.5 * spread(first))


def _finite_or_none(x):
    return None if x is None or not math.isfinite(x) else x


def summarise(t, series, integrals, moving_until=None, noise_rms=None):
    """Summary numbers of a run (all with the true e).

    Parameters
    ----------
    t : ndarray, shape (N,)
    series : dict
        The run's records (``e_c``, ``e_e``, ``storage``, ...).
    integrals : ndarray, shape (N, 2)
        ``int |e|^2`` and ``int |w|^2``.
    moving_until : float | None
        When the target stops (settling is measured from there).
    noise_rms : float | None
        The RMS of e that pixel noise alone causes: the settling band is widened by it.
    """
    e = np.concatenate([series["e_c"], series["e_e"]], axis=1)
    e_norm = np.linalg.norm(e, axis=1)
    int_e2, int_w2 = float(integrals[-1, 0]), float(integrals[-1, 1])
    V0 = float(series["storage"][0].sum())
    moving = t < moving_until if moving_until is not None else np.ones_like(t, dtype=bool)
    settle = _settling_time(t, e, moving_until, noise_rms=noise_rms)
    return {
        "int_e2": int_e2, "int_w2": int_w2, "V0": V0,
        "empirical_gain": math.sqrt(int_e2 / int_w2) if int_w2 > 0 else None,
        "final_error": float(e_norm[-1]), "max_error_moving": float(e_norm[moving].max()) if moving.any() else None,
        # None when the target never stops or e has not settled by the end of the run
        "settling_time": _finite_or_none(settle),
        "settled": None if settle is None else bool(math.isfinite(settle)),
        "settling_band_noise": noise_rms,
        "max_measurement_error": float(np.abs(series["e_e_meas"] - series["e_e"]).max()),
        "max_cond_J": float(series["cond"].max()), "duration": float(t[-1]),
        "max_orthogonality_error": float(series["orthogonality_error"].max()),
    }


def storage_kinds(certificate):
    """The kinds of a certificate whose bound comes with a storage function for (52)."""
    from vfcert.certify.kinds import KINDS
    return [n for n, b in certificate.bounds.items() if KINDS[n].storage and b.available]


@dataclass(frozen=True)
class L2TwoChannelCheck:
    """Smallest slack of (52') over every T: ``gamma_w^2 int|w|^2 + gamma_n^2 int|n|^2 + 2 V(0) - int|e|^2``.

    ``int|n|^2`` is the trapezoid rule on the recorded steps of ``n = e~_e - e_e`` (second order in the
    step; the other integrals are the integrator's own).
    """

    gamma_w: float
    gamma_n: float
    storage: str
    V0: float
    min_slack: float
    at_time: float
    holds: bool
    max_budget_used: float
    int_n2: float

    def to_dict(self):
        return dict(self.__dict__)


def measurement_error(result):
    """``n(t) = e~_e - e_e``: what the observer used minus the true estimation error, at every step."""
    return np.asarray(result.series["e_e_meas"]) - np.asarray(result.series["e_e"])


def check_l2_two_channel(result, certificate, gamma_w, kind="theorem2"):
    """(52') along a run: the two-channel bound with the storage of ``kind`` at ``gamma_w``.

    The storage is the kind's own (its weights alpha, from the registry); gamma_n is the smallest
    at gamma_w for those weights (closed form), verified by the eigenvalues of the 24x24 LMI.
    (52') is a theorem: a run that fails it is a defect, not a finding.

    Parameters
    ----------
    result : SimResult
    certificate : Certificate
        Of the run's gains.
    gamma_w : float
        The gain granted to the target's motion, above the kind's gamma.
    kind : str
        A storage kind of :data:`vfcert.certify.kinds.KINDS`.

    References
    ----------
    Eq. (52) and ``docs/theory.rst``, *The measurement channel*.
    """
    from vfcert.certify.kinds import KINDS
    from vfcert.certify.noise import verified_noise_gain
    alpha = np.asarray(KINDS[kind].storage_weights(certificate.bounds[kind]), dtype=float)
    gamma_n = verified_noise_gain(certificate.K_c, certificate.K_e, certificate.p_d, alpha, gamma_w)
    if gamma_n is None:
        raise InvalidInputError(f"the {kind} storage certifies no finite gamma_n at gamma_w = {gamma_w:g}; "
                                "raise gamma_w")
    n = measurement_error(result)
    n2 = np.sum(n * n, axis=1)
    t = result.t
    In = np.concatenate([[0.0], np.cumsum(0.5 * (n2[1:] + n2[:-1]) * np.diff(t))])
    I = result.series["integrals"]
    V0 = float(result.series["storage"][0] @ alpha)
    budget = gamma_w ** 2 * I[:, 1] + gamma_n ** 2 * In + 2 * V0
    slack = budget - I[:, 0]
    k = 1 + int(np.argmin(slack[1:])) if len(slack) > 1 else 0
    used = np.divide(I[:, 0], budget, out=np.zeros(len(budget)), where=budget > 0)
    return L2TwoChannelCheck(float(gamma_w), float(gamma_n), kind, V0, float(slack[k]), float(t[k]),
                             bool(slack[k] >= 0), float(used.max()), float(In[-1]))


def check_l2(result: SimResult, certificate: Any, kind: str = "theorem2") -> L2Check:
    """Evaluate (52) at every T along the run with the certificate's gamma and storage.

    Parameters
    ----------
    result : SimResult
    certificate : vfcert.certify.Certificate
    kind : str
        A certificate kind with a storage function (``storage_kinds(certificate)``):
        Theorem 2's V (alpha = 1) or the weighted ``V_alpha`` of the tight certificate.

    Returns
    -------
    L2Check
        Smallest value of ``gamma^2 int_0^T |w|^2 + 2 V(0) - int_0^T |e|^2`` and where.

    References
    ----------
    Eq. (52).
    """
    from vfcert.certify.kinds import KINDS
    usable = storage_kinds(certificate)
    if kind not in usable:
        raise InvalidInputError(f"certificate kind {kind!r} has no storage function here; "
                                f"choose one of {', '.join(usable)}")
    bound = certificate.bounds[kind]
    gamma, alpha = bound.gamma, KINDS[kind].storage_weights(bound)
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
