"""The ``calibration`` subcommand (thin over :mod:`vfcert.sim.calibration.equilibrium`)."""

import argparse
import math


from vfcert.certify.certificate import certify_gains
from vfcert.certify.noise import noise_gains
from vfcert.commands.options import add_camera_options, add_gain_options, emit, finite, gains_from_args, positive, \
    positive_noise_pixels
from vfcert.camera import read_layout_error
from vfcert.errors import InvalidInputError, VfcertError
from vfcert.io import atomic_write, check_output_file, json_safe
from vfcert.sim.calibration.equilibrium import DEFAULT_FOCAL_TOLERANCE, DEFAULT_LAYOUT_TOLERANCE
from vfcert.sim.calibration.box import calibration_analysis, pose_text

__all__ = ["add_parser", "run"]


def _gamma_n(K_c, K_e, p_d):
    """The smallest certified gamma_n with w = 0 (gamma_w at the top of its range); None without one."""
    try:
        g = noise_gains(K_c, K_e, p_d, 1e6, tight=True)
    except VfcertError:
        return None
    found = [x for x in (g.theorem2, g.tight) if x is not None]
    return min(found) if found else None


def run(args):
    K_c, K_e, p_d, R_d = gains_from_args(args)
    certify_gains(K_c, K_e, p_d, R_d, tight=False)  # the gains must be valid; the kinds are gamma's business
    if args.jitter is not None:
        raise InvalidInputError("--jitter is not analysed here: the stability of the equilibrium is for periodic frames")
    if args.delay and args.frame_rate is None:
        raise InvalidInputError("--delay needs --frame-rate")
    if args.noise is not None and (not math.isfinite(args.noise) or args.noise <= 0):
        raise InvalidInputError("--noise must be a pixel noise sigma > 0 [px]")
    if args.focal_error is not None and not abs(args.focal_error) < 0.5:
        raise InvalidInputError(f"--focal-error {args.focal_error:g} is a relative error of the focal length and must "
                                "be between -0.5 and 0.5 (0.02 is 2 %)")
    layout = read_layout_error(args.layout_error) if args.layout_error else None
    if args.image_size is not None:
        if args.focal_error is None and layout is None:
            raise InvalidInputError("--image-size checks the features of a given calibration error (--focal-error, "
                                    "--layout-error); the box's verdict does not use an image: give one of them, or "
                                    "drop --image-size")
        from vfcert.camera import check_camera, grid_features
        from vfcert.sim.calibration.equilibrium import FOCAL_LENGTH
        check_camera(FOCAL_LENGTH, args.image_size, grid_features(), p_d, R_d)  # in pixels, and the target fits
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
        rows = [("given error: final pose error", pose_text(nm['translation_error_mm'], nm['rotation_error_deg'])),
                ("given error: stable", f"continuous {nm['stable_continuous']} (max Re(lambda) "
                 f"{nm['max_real_eigenvalue']:.4g} 1/s)"
                 + (f", sampled {nm['stable_sampled']} (spectral radius {nm['spectral_radius']:.6g})"
                    if "stable_sampled" in nm else ""))] + (
            [] if nm.get("equilibrium_kind") != "other" else
            [("given error: equilibrium", (f"Newton's from the reference: the one continued from the reference "
                                           f"ceases to exist at x{nm['continued_t_end']:.3g} of this error"))]) + rows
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


def add_parser(sub):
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
    p.add_argument("--noise", type=positive_noise_pixels, metavar="PX",
                   help="pixel noise sigma [px] at 800 px focal length (needs --frame-rate): the RMS error")
    add_camera_options(p, "camera (the sampled loop's stability, and the noise's frame rate)")
    p.add_argument("--image-size", nargs=2, type=positive, metavar=("W", "H"),
                   help="a finite image [px]: a given calibration error with a feature outside it at the "
                        "equilibrium is refused")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=run)
