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

__all__ = ["SweepResult", "sweep", "grid_axis"]


def grid_axis(lo, hi, n, name):
    """``n`` evenly spaced values from ``lo`` to ``hi`` (one value when n == 1)."""
    if not (np.isfinite(lo) and np.isfinite(hi)) or int(n) != n or n < 1 or hi < lo:
        raise InvalidInputError(f"{name} range must be finite LO <= HI with a count N >= 1")
    return np.linspace(lo, hi, int(n))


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


def sweep(xs, ys, zs, structure="scalar", limits=None, progress=False):
    """Design the best-gamma gains at every ``(x, y, z)`` of a grid (Theorem 2, DPP).

    Parameters
    ----------
    xs, ys, zs : array_like
        Grid axes [m]; every z must be > 0.
    structure : str
    limits : Limits
    progress : bool
        Show a tqdm progress bar on stderr.
    """
    limits = Limits() if limits is None else limits
    points = [np.array(p, dtype=float) for p in itertools.product(xs, ys, zs)]
    for p in points:
        as_pose_position(p)
    it = points
    if progress:
        from tqdm import tqdm
        it = tqdm(points, desc="sweep", unit="pose", leave=False)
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
    return SweepResult(np.array(points), np.array(gam), np.array(kcs), np.array(kes),
                       tuple(status), structure, limits)
