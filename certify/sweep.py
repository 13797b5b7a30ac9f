"""The best certified gamma over a grid of reference positions.

Each grid point is one solve of the cached DPP Theorem 2 design (only the
parameter ``B(p_d)`` changes), verified in closed form before it is recorded.
"""

from dataclasses import dataclass
import csv
import io
import itertools

import numpy as np

from .design_theorem2 import solve_theorem2
from .limits import Limits
from .verify import tidy_gains, verify_theorem2
from vfcert.errors import InvalidInputError, VfcertError
from vfcert.io import atomic_write
from vfcert.validate import as_pose_position

__all__ = ["SweepResult", "sweep", "grid_axis", "check_grid_size", "MAX_POINTS"]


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


@dataclass(frozen=True, eq=False)
class SweepResult:
    """Best Theorem 2 gamma at each reference position of a grid.

    ``gamma[i]`` is ``inf`` where no finite gamma exists; ``status[i]`` says why.
    """

    positions: np.ndarray
    gamma_theorem2: np.ndarray
    k_c: np.ndarray
    k_e: np.ndarray
    status: tuple
    structure: str
    limits: Limits

    def to_csv(self):
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["x", "y", "z", "gamma_theorem2", "lambda_min_K_c", "lambda_min_K_e", "status"])
        for p, g, kc, ke, st in zip(self.positions, self.gamma_theorem2, self.k_c, self.k_e, self.status):
            w.writerow([repr(float(p[0])), repr(float(p[1])), repr(float(p[2])),
                        repr(float(g)), repr(float(kc)), repr(float(ke)), st])
        return buf.getvalue()

    def save_csv(self, path):
        atomic_write(path, self.to_csv())


def sweep(xs, ys, zs, structure="scalar", limits=None, progress=False, max_points=MAX_POINTS):
    """Design the best-gamma gains at every ``(x, y, z)`` of a grid (Theorem 2, DPP).

    Parameters
    ----------
    xs, ys, zs : array_like
        Grid axes [m]; every z must be > 0.
    structure : str
    limits : Limits
    progress : bool
        Show a progress bar (:func:`vfcert.progress.progress_bar`: a terminal or a notebook).
    """
    limits = Limits() if limits is None else limits
    check_grid_size(len(xs) * len(ys) * len(zs), max_points)
    points = [np.array(p, dtype=float) for p in itertools.product(xs, ys, zs)]
    for p in points:
        as_pose_position(p)
    from vfcert.progress import progress_bar
    bar = progress_bar(progress, total=len(points), desc="sweep", unit="pose", leave=False)
    it = points
    gam, kcs, kes, status = [], [], [], []
    for p in it:
        try:
            Kc, Ke, _, info = solve_theorem2(p, structure, limits)
            Kc, Ke = tidy_gains(Kc, Ke, structure, limits)
            g, _ = verify_theorem2(Kc, Ke, p)
            gam.append(g)
            kcs.append(np.linalg.eigvalsh(Kc)[0])
            kes.append(np.linalg.eigvalsh(Ke)[0])
            status.append("certified")
        except VfcertError as exc:
            gam.append(np.inf), kcs.append(np.nan), kes.append(np.nan)
            status.append(str(exc).replace(",", ";"))
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return SweepResult(np.array(points), np.array(gam), np.array(kcs), np.array(kes),
                       tuple(status), structure, limits)
