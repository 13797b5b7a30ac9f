"""Input validation shared by the library and the command line.

Each function returns the validated value as a float array (or float) and raises
:class:`vfcert.errors.InvalidInputError` with one line naming the input, what was
wrong and the accepted form.  Gains are accepted as the command line accepts them:
one number ``k`` (``k I6``), six numbers (the diagonal) or a 6x6 matrix.
"""

import math
import numbers

import numpy as np

from vfcert.errors import InvalidInputError

__all__ = ["as_real_array", "as_shape", "as_pose_position", "as_rotation", "as_gain", "as_positive",
           "as_limit", "POSITION_MAX", "Z_MIN", "GAIN_MAX", "GAIN_MIN", "GAIN_CONDITION_MAX", "LIMIT_MAX"]

#: The numerical range vfcert accepts (``docs/guide.rst``, *Numerical range*): beyond it
#: the LMIs, whose entries mix the gains with 1/2 and with products of p_d, lose their
#: meaning in double precision, and the solver or numpy fails instead of answering.
#: Largest absolute value of a component of p_d [m].
POSITION_MAX = 1e3
#: Smallest z of p_d [m].
Z_MIN = 1e-6
#: Largest eigenvalue of K_c, K_e [1/s].
GAIN_MAX = 1e9
#: Smallest eigenvalue of K_c, K_e [1/s] (a time constant of 11 days).
GAIN_MIN = 1e-6
#: Largest lambda_max / lambda_min of each gain.
GAIN_CONDITION_MAX = 1e10
#: Largest engineering limit (gain bounds, rate, budget).
LIMIT_MAX = 1e12

_I3 = np.eye(3)


def as_real_array(x, name):
    """``x`` as a float array; text, complex values and non-numeric objects are refused."""
    try:
        a = np.asarray(x)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be real numbers, got {x!r}") from None
    if np.iscomplexobj(a):
        if np.any(np.imag(a) != 0):
            raise InvalidInputError(f"{name} must be real, got a complex value")
        a = np.real(a)
    if a.dtype.kind in "USV":
        raise InvalidInputError(f"{name} must be real numbers, got text {x!r}")
    if a.dtype == object:
        try:
            a = a.astype(float)
        except (TypeError, ValueError):
            raise InvalidInputError(f"{name} must be real numbers, got {x!r}") from None
    return np.array(a, dtype=float)


def as_shape(x, shape, name):
    """``x`` as a finite float array of exactly ``shape``."""
    a = as_real_array(x, name)
    if a.shape != tuple(shape):
        raise InvalidInputError(f"{name} must have shape {tuple(shape)}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InvalidInputError(f"{name} must be finite")
    return a


def as_positive(value, name, allow_none=False):
    """A finite positive real number (numpy scalars included) as a float."""
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (numbers.Real, np.floating, np.integer)):
        raise InvalidInputError(f"{name} must be a finite positive number, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise InvalidInputError(f"{name} must be a finite positive number, got {value!r}")
    return v


def as_limit(value, name):
    """An engineering limit: None, or a finite positive number up to :data:`LIMIT_MAX`."""
    v = as_positive(value, name, allow_none=True)
    if v is not None and v > LIMIT_MAX:
        raise InvalidInputError(f"{name} = {v:g} is outside the numerical range vfcert accepts (<= {LIMIT_MAX:g})")
    return v


def as_pose_position(p_d, name="p_d"):
    """A reference position: finite, shape (3,), ``z > 0`` (in front of the camera)."""
    p = as_real_array(p_d, name)
    if p.size == 3 and p.ndim > 1:  # a (1, 3) or (3, 1) array, as scipy.io.loadmat gives a vector
        p = p.ravel()
    if p.shape != (3,):
        raise InvalidInputError(f"{name} must have shape (3,), got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise InvalidInputError(f"{name} must be finite, got {p.tolist()}")
    if p[2] <= 0:
        raise InvalidInputError(f"{name} must lie in front of the camera (z > 0), got z = {p[2]:g}")
    if np.abs(p).max() > POSITION_MAX or p[2] < Z_MIN:
        raise InvalidInputError(f"{name} = {p.tolist()} is outside the numerical range vfcert accepts: "
                                f"|components| <= {POSITION_MAX:g} m and z >= {Z_MIN:g} m")
    return p


def as_rotation(R, name="R_d", tol=1e-9):
    """A rotation matrix: shape (3, 3), finite, ``R^T R = I`` to ``tol``, ``det R = +1``."""
    R = as_real_array(R, name)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise InvalidInputError(f"{name} must be a finite 3x3 rotation matrix, got shape {R.shape}")
    if np.abs(R.T @ R - _I3).max() > tol or np.linalg.det(R) <= 0:
        raise InvalidInputError(f"{name} is not a rotation matrix (R^T R != I or det <= 0)")
    return R


def as_gain(Kx, name, sym_tol=1e-9):
    """A gain matrix: symmetric (to ``sym_tol`` relative) positive definite 6x6.

    Parameters
    ----------
    Kx : float, sequence of 6 floats or array_like (6, 6)
        ``k`` means ``k I6``; six numbers are the diagonal.
    name : str
        How the error message names the input (``"K_c"``, ``"--kc"``).
    """
    G = as_real_array(Kx, name)
    if G.ndim == 0:
        if not np.isfinite(G):
            raise InvalidInputError(f"{name} must be finite")
        G = float(G) * np.eye(6)
    elif G.shape == (6,):
        G = np.diag(G)
    if G.shape != (6, 6):
        raise InvalidInputError(
            f"{name} must be one number, six numbers (the diagonal) or a matrix of shape (6, 6), got shape {G.shape}")
    if not np.all(np.isfinite(G)):
        raise InvalidInputError(f"{name} must be finite")
    if np.abs(G).max() > GAIN_MAX:
        raise InvalidInputError(f"{name} has entries up to {np.abs(G).max():.3g}, outside the numerical range "
                                f"vfcert accepts (|entries| and eigenvalues <= {GAIN_MAX:g} 1/s)")
    nonzero = np.abs(G[G != 0])
    if nonzero.size and nonzero.min() < np.finfo(float).tiny:
        # denormal entries underflow in the eigen-solvers (LAPACK may not converge)
        raise InvalidInputError(f"{name} has an entry of {nonzero.min():.3g}, below the smallest normal "
                                f"double: outside the numerical range vfcert accepts (eigenvalues >= "
                                f"{GAIN_MIN:g} 1/s); write such entries as 0")
    scale = max(1.0, np.abs(G).max())
    asym = np.abs(G - G.T).max()
    if asym > sym_tol * scale:
        raise InvalidInputError(f"{name} must be symmetric (max |G - G^T| = {asym:.3g})")
    G = 0.5 * (G + G.T)
    lam = np.linalg.eigvalsh(G)
    if lam[0] <= 0:
        raise InvalidInputError(f"{name} must be positive definite (smallest eigenvalue {lam[0]:.6g})")
    if lam[0] < GAIN_MIN:
        raise InvalidInputError(f"{name} has a smallest eigenvalue of {lam[0]:.3g}: outside the numerical range "
                                f"vfcert accepts (eigenvalues >= {GAIN_MIN:g} 1/s)")
    if lam[-1] > GAIN_MAX or lam[-1] / lam[0] > GAIN_CONDITION_MAX:
        raise InvalidInputError(f"{name} has eigenvalues from {lam[0]:.3g} to {lam[-1]:.3g}: outside the "
                                f"numerical range vfcert accepts (<= {GAIN_MAX:g} 1/s, condition number "
                                f"<= {GAIN_CONDITION_MAX:g})")
    return G
