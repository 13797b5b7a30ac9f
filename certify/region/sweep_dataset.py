"""A sweep over reference positions as a dataset: every row a certified gain set.

The grid is enumerated in a fixed order (x slowest, z fastest) and cut into chunks of
``chunk_size`` poses; each chunk is one task of :mod:`vfcert.execute`, and each row
holds the pose, the full K_c and K_e of the Theorem 2 design there, Theorem 2's gamma
and its eigenvalue margin, the linear floor, and the solver record, enough that
``vfcert check DATASET --row I`` re-verifies it and ``vfcert export DATASET --row I``
writes it as a gain-set file: a gain schedule over the workspace.

References
----------
.. [1] The paper, Theorem 2, eqs. (47), (48).
"""

import math

import numpy as np

from vfcert.dataset import ROW_VERIFIERS, fill
from vfcert.errors import GainFileError, InvalidInputError, VfcertError
from vfcert.validate import as_pose_position
from vfcert.certify.certificate import certify_gains
from vfcert.certify.limits import Limits
from vfcert.certify.region.sweep import check_grid_size, design_row

__all__ = ["sweep_spec", "grid_point", "sweep_chunk", "run_sweep", "row_certificate", "DATASET_MAX_POINTS"]

DATASET_MAX_POINTS = 100_000_000


def sweep_spec(x, y, z, structure, limits):
    """The spec of a sweep: three axes ``(lo, hi, n)``, the structure and the limits."""
    axes = {}
    for name, (lo, hi, n) in (("x", x), ("y", y), ("z", z)):
        if not (math.isfinite(lo) and math.isfinite(hi) and math.isfinite(n)) or int(n) != n or n < 1 or hi < lo:
            raise InvalidInputError(f"--{name} range must be finite LO <= HI with a whole count N >= 1")
        axes[name] = [float(lo), float(hi), int(n)]
    return {"axes": axes, "structure": structure, "limits": limits.to_dict()}


def _axis(a, k):
    """Value k of ``numpy.linspace(lo, hi, n)``, bit for bit, without building the axis."""
    lo, hi, n = a
    if n == 1:
        return float(lo)
    if k == n - 1:
        return float(hi)
    return float(k * ((hi - lo) / (n - 1)) + lo)


def grid_point(spec, i):
    """The pose of row ``i`` (x slowest, z fastest), as ``numpy.linspace`` gives each axis."""
    ax = spec["axes"]
    ny, nz = ax["y"][2], ax["z"][2]
    ix, rest = divmod(i, ny * nz)
    iy, iz = divmod(rest, nz)
    return np.array([_axis(ax["x"], ix), _axis(ax["y"], iy), _axis(ax["z"], iz)])


def sweep_chunk(chunk):
    """One task: design and certify every pose of a chunk (:func:`vfcert.certify.region.sweep.design_row`)."""
    spec = chunk["spec"]
    limits = Limits.from_dict(spec["limits"])
    return [design_row(grid_point(spec, i), i, spec["structure"], limits) for i in range(chunk["start"], chunk["stop"])]


def run_sweep(folder, spec, chunk_size=1000, workers=None, scheduler=None, progress=True,
              max_points=None, cluster_timeout=None):
    """Run (or resume) a sweep into a dataset folder; returns the :class:`vfcert.execute.ExecutionSummary`."""
    ax = spec["axes"]
    n = ax["x"][2] * ax["y"][2] * ax["z"][2]
    check_grid_size(n, DATASET_MAX_POINTS if max_points is None else max_points)
    for i in (0, n - 1):  # the corners: every pose must lie in the accepted range
        as_pose_position(grid_point(spec, i))
    return fill(folder, "sweep", spec, n, chunk_size, sweep_chunk, workers, scheduler, progress, cluster_timeout)


def row_certificate(row, where, tight=True):
    """Re-verify a sweep row from its gains: the certificate, or an error naming the row."""
    if row.get("status") != "certified" or row.get("K_c") is None:
        raise GainFileError(f"{where}: not a certified row ({row.get('status')})")
    K_c = np.array(row["K_c"], dtype=float).reshape(6, 6)
    K_e = np.array(row["K_e"], dtype=float).reshape(6, 6)
    p = [row["x"], row["y"], row["z"]]
    try:
        cert = certify_gains(K_c, K_e, p, tight=tight)
    except VfcertError as exc:
        raise GainFileError(f"{where}: gains do not certify: {exc}") from None
    if not math.isclose(cert.gamma_theorem2, row["gamma_theorem2"], rel_tol=1e-9):
        raise GainFileError(f"{where}: stored gamma_theorem2 = {row['gamma_theorem2']!r} disagrees with the "
                            f"recomputed {cert.gamma_theorem2!r}")
    return cert


def verify_sweep_rows(rows, spec, index, where):
    """A sweep chunk's rows, re-verified: each at its grid point, each certified row's gamma from its gains."""
    for r in rows:
        i = r.get("row")
        want = grid_point(spec, i) if isinstance(i, int) else None
        if want is None or not np.allclose([r.get("x"), r.get("y"), r.get("z")], want, rtol=0, atol=1e-12):
            raise GainFileError(f"{where} row {i}: not the spec's grid point {want}")
        if r.get("status") == "certified":
            row_certificate(r, f"{where} row {i}", tight=False)


ROW_VERIFIERS["sweep"] = verify_sweep_rows
