"""The ``calibration`` subcommand (thin over :mod:`vfcert.sim.calibration`)."""

import argparse
import csv
import math

import numpy as np

from vfcert.certify.certificate import certify_gains
from vfcert.certify.noise import noise_gains
from vfcert.cliutil import add_camera_options, add_gain_options, emit, finite, parse_gain_spec, positive
from vfcert.errors import InvalidInputError, VfcertError
from vfcert.io import atomic_write, check_output_file, json_safe, read_bounded
from vfcert.validate import as_gain, as_pose_position
from .calibration import DEFAULT_FOCAL_TOLERANCE, DEFAULT_LAYOUT_TOLERANCE
from .calibration_box import calibration_analysis
from .camera import grid_features

__all__ = ["add_subcommands", "read_layout_error"]


def _gains(args):
    if args.gains:
        if args.kc or args.ke or args.pd:
            raise InvalidInputError("give either --gains FILE or --kc/--ke/--pd, not both")
        from vfcert.certify.bare_gains import gains_from_file
        K_c, K_e, p_d, R_d, _, _ = gains_from_file(args.gains)  # a gain set re-verified, or a bare file
        return K_c, K_e, p_d, R_d
    if args.kc is None or args.ke is None:
        raise InvalidInputError("give --gains FILE or --kc SPEC --ke SPEC")
    return (as_gain(parse_gain_spec(args.kc, "--kc"), "--kc"), as_gain(parse_gain_spec(args.ke, "--ke"), "--ke"),
            as_pose_position(args.pd if args.pd else [0.0, 0.0, 1.0], "--pd"), np.eye(3))


def read_layout_error(path, n=None):
    """A layout-error CSV: one row dx,dy,dz [m] per feature point (n, default the 3x3 grid's 9; ``#`` lines are comments)."""
    n = grid_features().shape[0] if n is None else int(n)
    text = read_bounded(path, "layout error file").decode("utf-8", errors="replace")
    rows = [r for r in csv.reader(text.splitlines()) if r and not r[0].lstrip().startswith("#")]
    try:
        arr = np.array([[float(v) for v in r] for r in rows], dtype=float)
    except ValueError:
        raise InvalidInputError(f"{path}: every row must be three numbers dx,dy,dz [m]") from None
    if arr.shape != (n, 3) or not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{path}: expected {n} rows of three finite numbers dx,dy,dz [m] (one per feature "
                                f"point{' of the 3x3 grid' if n == 9 else ''}), got shape {arr.shape}")
    return arr


def _gamma_n(K_c, K_e, p_d):
    """The smallest certified gamma_n with w = 0 (gamma_w at the top of its range); None without one."""
    try:
        g = noise_gains(K_c, K_e, p_d, 1e6, tight=True)
    except VfcertError:
        return None
    found = [x for x in (g.theorem2, g.tight) if x is not None]
    return min(found) if found else None


def cmd_calibration(args):
    K_c, K_e, p_d, R_d = _gains(args)
    certify_gains(K_c, K_e, p_d, R_d, tight=False)  # the gains must be valid; the kinds are gamma's business
    if args.jitter is not None:
        raise InvalidInputError("--jitter is not analysed here: the stability of the equilibrium is for periodic frames")
    if args.delay and args.frame_rate is None:
        raise InvalidInputError("--delay needs --frame-rate")
    if args.noise is not None and (not math.isfinite(args.noise) or args.noise <= 0):
        raise InvalidInputError("--noise must be a pixel noise sigma > 0 [px]")
    layout = read_layout_error(args.layout_error) if args.layout_error else None
    if args.out is not None and not str(args.out).strip():
        raise InvalidInputError("--out needs a file name for the witness's layout error (CSV)")
    if args.out is not None:
        check_output_file(args.out)  # refused now, not after the search and the proof
    res = calibration_analysis(K_c, K_e, p_d, args.focal_tolerance, args.layout_tolerance, args.frame_rate,
                               args.delay or 0, starts=args.starts, seed=args.seed, R_d=R_d,
                               focal_error=args.focal_error, layout_error=layout, noise_px=args.noise,
                               gamma_n=_gamma_n(K_c, K_e, p_d) if args.noise is not None else None,
                               image_size=tuple(args.image_size) if args.image_size else None)
    rows = res.table()
    if res.nominal is not None:
        nm = res.nominal
        rows = [("given error: final pose error", f"{nm['translation_error_mm']:.4g} mm, {nm['rotation_error_deg']:.4g} deg"),
                ("given error: stable", f"continuous {nm['stable_continuous']} (max Re(lambda) "
                 f"{nm['max_real_eigenvalue']:.4g} 1/s)"
                 + (f", sampled {nm['stable_sampled']} (spectral radius {nm['spectral_radius']:.6g})"
                    if "stable_sampled" in nm else ""))] + rows
    out = json_safe(res.to_dict())
    if args.out:
        if res.witness_layout_csv is None:
            rows.append(("witness file", f"not written: no witness ({args.out})"))
            out["witness_file"] = None
        else:
            atomic_write(args.out, res.witness_layout_csv)
            rows.append(("witness file", f"{args.out} (vfcert calibration --focal-error "
                                         f"{res.witness['focal_error']!r} --layout-error {args.out} reproduces it)"))
            out["witness_file"] = str(args.out)
    emit(out, args.json, rows)
    return 0


def add_subcommands(sub):
    """Register ``calibration``."""
    help_ = ("calibration errors: the biased equilibrium (the final pose error), its local stability with these "
             "gains, the verdict over a tolerance box (a witness of instability, a proof of stability, or neither) "
             "and the tolerances proven and witnessed; pixel-noise RMS")
    p = sub.add_parser("calibration", help=help_, description=help_ + ".",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="examples:\n  vfcert calibration --kc 24 --ke 2.4\n"
                              "  vfcert calibration --gains gains.json --focal-tolerance 0.02 --layout-tolerance 0.002 "
                              "--frame-rate 100 --delay 1 --noise 0.5 --json\n"
                              "the final pose error does not depend on the gains; the stability does. The verdict is "
                              "one of: NOT stable (a witness, reproducible), stable (proven), or no instability found "
                              "by search (not proven).")
    add_gain_options(p)
    p.add_argument("--focal-tolerance", type=finite, default=DEFAULT_FOCAL_TOLERANCE, metavar="EPS",
                   help=f"largest relative error of the observer's focal length (default {DEFAULT_FOCAL_TOLERANCE:g})")
    p.add_argument("--layout-tolerance", type=finite, default=DEFAULT_LAYOUT_TOLERANCE, metavar="M",
                   help="largest error of each coordinate of each feature point of the observer's layout [m] "
                        f"(default {DEFAULT_LAYOUT_TOLERANCE:g})")
    p.add_argument("--focal-error", type=finite, metavar="REL", help="also analyse this one focal error")
    p.add_argument("--layout-error", metavar="CSV", help="also analyse this layout error: 9 rows dx,dy,dz [m]")
    p.add_argument("--starts", "--samples", dest="starts", type=int, default=4, metavar="N",
                   help="random starts of the search for an unstable calibration error, besides the four first-order "
                        "directions (default 4)")
    p.add_argument("--seed", type=int, default=0, help="seed of the search (default 0)")
    p.add_argument("--out", metavar="CSV", help="write the witness's layout error here when the box is unstable "
                                                "(the file --layout-error reads)")
    p.add_argument("--noise", type=positive, metavar="PX",
                   help="pixel noise sigma [px] at 800 px focal length (needs --frame-rate): the RMS error")
    add_camera_options(p, "camera (the sampled loop's stability, and the noise's frame rate)")
    p.add_argument("--image-size", nargs=2, type=positive, metavar=("W", "H"),
                   help="a finite image [px]: a given calibration error with a feature outside it at the "
                        "equilibrium is refused")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=cmd_calibration)
