"""The ``roa`` command: the real loop's region of attraction and local gain (:mod:`vfcert.sim.roa`)."""

import argparse
import dataclasses
import json

import numpy as np

from vfcert.commands.options import (add_camera_options, add_gain_options, emit, finite, gains_from_args, positive,
                                     refuse_beside)
from vfcert.camera import read_features
from vfcert.errors import InvalidInputError, VfcertError
from vfcert.io import json_safe, read_bounded, strict_json_loads
from vfcert.readers import real_array
from vfcert.sim.roa.analysis import DEFAULT_IMAGE_SIZE, DEFAULT_MIN_DEPTH, RegionOfAttraction, region_of_attraction

__all__ = ["add_parser", "run", "read_init", "LOAD_OPTIONS"]

LOAD_OPTIONS = ("load", "out", "plot", "curve", "json", "quiet")
"""What ``roa --load`` uses; any other option beside it is refused."""


def read_init(path):
    """An initial error as JSON: ``p_ec, w_ec, p_ee, w_ee`` (three numbers each, [m] and rotation vectors [rad]; missing ones are 0)."""
    data = read_bounded(path, "initial-error file", limit=2 ** 20)  # its own one-line refusal, not wrapped
    try:
        d = strict_json_loads(data)
    except ValueError as exc:
        raise InvalidInputError(f"{path}: not JSON ({exc})") from None
    keys = ("p_ec", "w_ec", "p_ee", "w_ee")
    if not isinstance(d, dict) or set(d) - set(keys):
        raise InvalidInputError(f"{path}: expected an object with some of the keys {', '.join(keys)}")
    out = []
    for k in keys:
        # exact types: a bool or a string is refused by name (vfcert.readers)
        v = np.zeros(3) if k not in d else real_array(d[k], k, path, InvalidInputError) if isinstance(d[k], list) else None
        if v is None or v.shape != (3,) or not np.all(np.isfinite(v)):
            raise InvalidInputError(f"{path}: {k} must be three finite numbers")
        out.append(v)
    if max(np.linalg.norm(out[1]), np.linalg.norm(out[3])) >= np.pi:
        raise InvalidInputError(f"{path}: a rotation vector's angle must be below pi")
    return tuple(out)


def _write_gains(args, res):
    """The gain set with its region-of-attraction record, in the format of the extension."""
    from vfcert.certify.files.gainset import GainSet
    from vfcert.certify.realloop.proof import roa_record
    if not res.level_proven > 0:
        where = "on the camera " if res.storage_camera is not None or res.continuous is not None else ""
        raise InvalidInputError(f"no region certified {where}({res.reason}): nothing to write to {args.write_gains}")
    if args.gains:
        try:
            gs = GainSet.load(args.gains)
        except VfcertError:
            raise InvalidInputError(f"--write-gains needs --gains to be a vfcert gain set (a bare file holds no "
                                    f"certificate: make one with vfcert certify {args.gains} --out g.json)") from None
    else:
        from vfcert.certify.certificate import certify_gains
        gs = GainSet.from_certificate(certify_gains(np.asarray(res.K_c), np.asarray(res.K_e), np.asarray(res.p_d)))
    if res.continuous is None:
        dataclasses.replace(gs, real_loop=roa_record(res)).save(args.write_gains)
        return
    # the camera loop's record beside the continuous one of the same gains (each re-derived by check)
    from vfcert.certify.realloop.camera.record import camera_roa_record
    from vfcert.sim.roa.analysis import RegionOfAttraction
    cont = RegionOfAttraction(**res.continuous)
    dataclasses.replace(gs, real_loop=roa_record(cont) if cont.level_proven > 0 else gs.real_loop,
                        real_loop_camera=camera_roa_record(res)).save(args.write_gains)


def _draw_curve(path, res):
    """The curve of ``--curve PNG``: proven local gamma against the radius (mm and degrees)."""
    import io

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from vfcert.io import atomic_write
    from vfcert.sim.roa.curve import plot_curve
    if not res.curve:
        raise InvalidInputError("this result has no curve: compute one with vfcert roa --curve")
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    plot_curve(res.curve, ax)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    atomic_write(path, buf.getvalue(), mode="wb")


def run(args):
    from vfcert.io import check_output_file
    for path in (args.out, args.plot, args.curve):  # refused now, not after the proof and the runs
        if path:
            check_output_file(path)
    if args.load:  # a saved result, printed, saved or drawn again: nothing is computed, so nothing else is used
        refuse_beside(args, "--load", LOAD_OPTIONS)
        res = RegionOfAttraction.load(args.load)
    else:
        if args.write_gains:
            from vfcert.certify.files.gainset import check_gainset_path
            check_gainset_path(args.write_gains)
        K_c, K_e, p_d, R_d = gains_from_args(args)
        if args.delay and args.frame_rate is None:
            raise InvalidInputError("--delay needs --frame-rate")
        if args.jitter is not None:
            raise InvalidInputError("--jitter is not analysed here: the camera proof is for periodic frames")
        if args.no_image and "focal_length" in getattr(args, "_given", {}):
            raise InvalidInputError("with --no-image the focal length changes nothing (the linearisation error does "
                                    "not depend on it; only an image's edges would): drop --focal-length, or give "
                                    "--image-size")
        if args.frame_rate is not None and args.curve is not None:
            raise InvalidInputError("--curve is the continuous loop's local gamma against the radius (no local gain is "
                                    "derived for the camera loop yet): drop --frame-rate to draw it")
        if args.frame_rate is not None and args.simulate is not None:
            raise InvalidInputError("--simulate runs the continuous-time loop; with --frame-rate the camera basin "
                                    "(level_sampled) already runs the camera simulator: drop --simulate")
        if args.simulate is not None and not 1 <= args.simulate <= 256:
            raise InvalidInputError("--simulate N takes 1 to 256 runs")
        features = read_features(args.features) if args.features else None
        init = read_init(args.init) if args.init else None
        if args.no_image and args.image_size:
            raise InvalidInputError("give either --image-size or --no-image, not both")
        size = None if args.no_image else tuple(args.image_size or DEFAULT_IMAGE_SIZE)
        say = None
        if args.frame_rate is not None and not args.quiet:
            from vfcert.progress import log
            log.info(f"proving the region of the camera loop ({args.frame_rate:g} Hz, {args.delay or 0} frame(s) of "
                     "latency) and running its basin on the camera simulator...")
            say = log.info
        res = region_of_attraction(K_c, K_e, p_d, R_d, args.focal_length, size, args.min_depth, features,
                                   args.samples, args.seed, init, args.frame_rate, args.delay or 0,
                                   args.focal_error, progress=say)
        if args.simulate:
            from vfcert.sim.roa.boundary import simulate_boundary
            if not args.quiet:
                from vfcert.progress import log
                log.info("running the real loop from the proven level's boundary and outwards...")
            res = dataclasses.replace(res, simulation=simulate_boundary(res, args.simulate, args.seed,
                                                                         progress=not args.quiet))
    if args.curve is not None and not args.load:
        from vfcert.sim.roa.curve import gamma_curve
        if not args.quiet:
            from vfcert.progress import log
            log.info("the proven local gamma against the radius: these gains and a real-loop design at each radius...")
        R = np.eye(3) if R_d is None else np.asarray(R_d, float)
        res = dataclasses.replace(res, curve=gamma_curve(np.asarray(res.K_c), np.asarray(res.K_e), np.asarray(res.p_d),
                                                         R, res.camera, args.curve_structure))
    if args.write_gains:
        _write_gains(args, res)
    if args.out:
        res.save(args.out)
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from vfcert.io import atomic_write
        fig, ax = plt.subplots(figsize=(6.4, 4.8))
        res.plot(ax)
        import io
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
        plt.close(fig)
        atomic_write(args.plot, buf.getvalue(), mode="wb")
    if args.curve:
        _draw_curve(args.curve, res)
    out = json_safe(res.to_dict())
    if args.json:
        print(json.dumps(out, indent=2, sort_keys=True, allow_nan=False))
    else:
        emit(out, False, res.table())
    return 0


def add_parser(sub):
    """Register ``roa``."""
    help_ = ("the real loop (exact calibration, the image's linearisation error n as part of the state): a proven "
             "region of attraction {V <= c} of Theorem 2's storage with the features in view, its local L2 gain, "
             "and the sampled level beside it")
    p = sub.add_parser("roa", help=help_, description=help_ + ".",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="examples:\n  vfcert roa --kc 24 --ke 2.4\n  vfcert roa --kc 24 --ke 2.4 --frame-rate 100 --delay 1\n"
                              "  vfcert roa --gains g.json --image-size 1280 960 --focal-length 1000 --simulate 16 "
                              "--json\n"
                              "Theorem 2's gamma is the gain without n; of the real loop it holds only inside a "
                              "certified level, and only where the local gamma is finite.")
    add_gain_options(p)
    p.add_argument("--image-size", nargs=2, type=positive, metavar=("W", "H"),
                   help=f"the image [px], centred on the principal point (default {DEFAULT_IMAGE_SIZE[0]:g} "
                        f"{DEFAULT_IMAGE_SIZE[1]:g})")
    p.add_argument("--no-image", action="store_true", help="an unbounded image (only the depth limits the region)")
    p.add_argument("--focal-length", type=positive, default=800.0, metavar="PX", help="focal length lambda [px] (default 800)")
    p.add_argument("--min-depth", type=positive, default=DEFAULT_MIN_DEPTH, metavar="Z",
                   help=f"least depth of a feature point [m] (default {DEFAULT_MIN_DEPTH:g})")
    p.add_argument("--features", metavar="CSV", help="the target's points: rows x,y,z [m] in its frame (default the 3x3 "
                                                     "grid of pitch 0.1 m)")
    p.add_argument("--samples", type=int, default=4000, metavar="N",
                   help="samples a level for the sampled level (sampled, not proven; default 4000)")
    p.add_argument("--seed", type=int, default=0, help="seed of the samples and of --simulate (default 0)")
    p.add_argument("--init", metavar="JSON", help="an initial error {p_ec, w_ec, p_ee, w_ee}: inside the proven level?")
    p.add_argument("--simulate", type=int, metavar="N",
                   help="run the real loop from N points of the proven level's boundary, and outwards along four "
                        "directions (the gap between the proven and the true basin)")
    p.add_argument("--focal-error", type=finite, metavar="REL",
                   help="also print the practical-stability estimate under this relative focal error (not a proof)")
    add_camera_options(p, "camera: prove the region of the loop it runs (image every 1/F s, inputs held over a frame, "
                          "the latency's zeros at the start) beside the continuous one")
    p.add_argument("--out", metavar="FILE", help="save the result as JSON (--load re-renders it)")
    p.add_argument("--write-gains", metavar="FILE",
                   help="write the gain set with its region-of-attraction record (.json, .yaml, .csv, .npz, .mat); "
                        "vfcert check re-derives the record from the gains")
    p.add_argument("--curve", nargs="?", const="", metavar="PNG",
                   help="also the proven local gamma against the radius (mm and degrees): of these gains and of the "
                        "real-loop design at each radius (gains <= 100 1/s, the closed-loop rate of these gains); with PNG, "
                        "drawn there (with "
                        "--load: a saved curve drawn again)")
    p.add_argument("--curve-structure", choices=("scalar", "diagonal", "block", "full"), default="diagonal",
                   help="the gain structure of --curve's designs (default diagonal)")
    p.add_argument("--load", metavar="FILE", help="print a saved result instead of computing one")
    p.add_argument("--plot", metavar="PNG", help="draw the slice of the levels with the runs of --simulate")
    p.add_argument("--quiet", action="store_true", help="no progress")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=run)
