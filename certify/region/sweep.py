"""The best certified gamma over a grid of reference positions.

Each grid point is one solve of the cached DPP Theorem 2 design (only the
parameter ``B(p_d)`` changes), verified in closed form before it is recorded.
"""

from __future__ import annotations

from dataclasses import dataclass
import csv
import io
import itertools
import json

import numpy as np
from numpy.typing import ArrayLike

from vfcert.certify.design.theorem2 import solve_theorem2
from vfcert.certify.limits import Limits
from vfcert.certify.certificate import certify_gains
from vfcert.certify.design.verify import tidy_gains
from vfcert.errors import InvalidInputError, VfcertError
from vfcert.io import atomic_write
from vfcert.progress import progress_bar
from vfcert.validate import as_pose_position

__all__ = ["SWEEP_COLUMNS", "SweepResult", "design_row", "sweep", "grid_axis", "check_grid_size", "MAX_POINTS"]


MAX_POINTS = 200_000  # about 10 minutes of designs on one core (3 ms a pose)
_SECONDS_PER_POSE = 3e-3


def grid_axis(lo, hi, n, name, max_points=MAX_POINTS):
    """``n`` evenly spaced values from ``lo`` to ``hi`` (one value when n == 1)."""
    if not (np.isfinite(lo) and np.isfinite(hi)) or not np.isfinite(n) or int(n) != n or n < 1 or hi < lo:
        raise InvalidInputError(f"{name} range must be finite LO <= HI with a whole count N >= 1")
    check_grid_size(int(n), max_points, name)
    return np.linspace(lo, hi, int(n))


def check_grid_size(points, max_points=MAX_POINTS, what="the grid"):
    """Refuse, with the estimate, a grid larger than ``max_points`` before anything is allocated."""
    if points > max_points:
        raise InvalidInputError(
            f"{what} has {points:,} points (about {points * _SECONDS_PER_POSE / 60:,.0f} minutes of designs "
            f"on one core): above the limit of {max_points:,}; coarsen the grid or raise the limit "
            "with --max-points")


def _matrix(G):
    """A 6x6 gain as nested lists (Parquet ``list<list<double>>``: pandas sees 6x6, not 36)."""
    return [[float(v) for v in r] for r in np.asarray(G)]


#: The columns of a sweep row, in order: the CSV sweep's header and the dataset's schema.
SWEEP_COLUMNS = ("row", "x", "y", "z", "status", "K_c", "K_e", "gamma_theorem2", "margin_theorem2",
                 "gamma_linear", "invariance", "solver_status", "solver_tolerance")


def design_row(p, i, structure, limits):
    """One sweep row: the best Theorem 2 design at pose ``p``, certified from its gains alone.

    The per-pose function of both sweeps (the CSV file and the dataset folder): a row is
    a dict with the keys of :data:`SWEEP_COLUMNS`. A pose without a certificate is a row
    whose ``status`` says why (``"error: ..."``); the sweep goes on.
    """
    row = dict.fromkeys(SWEEP_COLUMNS)
    row.update({"row": int(i), "x": float(p[0]), "y": float(p[1]), "z": float(p[2]), "status": "certified"})
    try:
        Kc, Ke, _, info = solve_theorem2(p, structure, limits)
        Kc, Ke = tidy_gains(Kc, Ke, structure, limits)
        cert = certify_gains(Kc, Ke, p, tight=False)
        row.update({"K_c": _matrix(cert.K_c), "K_e": _matrix(cert.K_e), "gamma_theorem2": cert.gamma_theorem2,
                    "margin_theorem2": cert.margin_theorem2, "gamma_linear": cert.gamma_linear,
                    "invariance": cert.invariance, "solver_status": info["status"],
                    "solver_tolerance": float(info["tolerance"])})  # no timings: rows are reproducible
    except VfcertError as exc:  # recorded with its inputs; the run goes on
        row["status"] = f"error: {' '.join(str(exc).split())}"
    return row


@dataclass(frozen=True, eq=False)
class SweepResult:
    """The rows of an in-memory sweep (:data:`SWEEP_COLUMNS`), x slowest and z fastest.

    ``gamma_theorem2[i]`` is ``inf`` where no finite gamma exists; ``rows[i]["status"]`` says why.
    """

    rows: tuple
    structure: str
    limits: Limits

    @property
    def positions(self) -> np.ndarray:
        return np.array([[r["x"], r["y"], r["z"]] for r in self.rows], dtype=float).reshape(-1, 3)

    @property
    def gamma_theorem2(self) -> np.ndarray:
        return np.array([np.inf if r["gamma_theorem2"] is None else r["gamma_theorem2"] for r in self.rows])

    @property
    def status(self) -> tuple:
        return tuple(r["status"] for r in self.rows)

    def to_csv(self) -> str:
        """The rows as CSV with the dataset's columns; the gains as JSON 6x6 nested lists."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(SWEEP_COLUMNS)
        for r in self.rows:
            w.writerow(["" if r[c] is None else json.dumps(r[c]) if c in ("K_c", "K_e")
                        else repr(r[c]) if isinstance(r[c], float) else r[c] for c in SWEEP_COLUMNS])
        return buf.getvalue()

    def save_csv(self, path):
        atomic_write(path, self.to_csv())


def sweep(xs: ArrayLike, ys: ArrayLike, zs: ArrayLike, structure: str = "scalar", limits: Limits | None = None,
          progress: bool = False, max_points: int = MAX_POINTS) -> SweepResult:
    """Design the best-gamma gains at every ``(x, y, z)`` of a grid (Theorem 2, DPP).

    Parameters
    ----------
    xs, ys, zs : array_like
        Grid axes [m]; every z must be > 0.
    structure : str
    limits : Limits
    progress : bool
        Show a progress bar (:func:`vfcert.progress.progress_bar`: a terminal or a notebook).
    max_points : int
        Refuse a larger grid before anything is computed.

    Returns
    -------
    SweepResult
        One row per pose (:func:`design_row`), as a sweep dataset holds them.
    """
    limits = Limits() if limits is None else limits
    axes = [np.asarray(a, dtype=float).ravel() for a in (xs, ys, zs)]
    check_grid_size(axes[0].size * axes[1].size * axes[2].size, max_points)
    points = [np.array(p, dtype=float) for p in itertools.product(*axes)]
    for p in points:
        as_pose_position(p)
    bar = progress_bar(progress, total=len(points), desc="sweep", unit="pose", leave=False)
    rows = []
    for i, p in enumerate(points):
        rows.append(design_row(p, i, structure, limits))
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return SweepResult(tuple(rows), structure, limits)
