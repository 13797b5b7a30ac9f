"""The ``simulate`` subcommand (thin over :mod:`vfcert.sim.api`)."""

import argparse
import os

from vfcert.certify.certificate import certify_gains
from vfcert.commands.options import (PD_DEFAULT, add_camera_options, add_gain_options, emit, finite,
                                     parse_gain_spec, positive, refuse_pd_with_gains)
from vfcert.certify.model import K
from vfcert.errors import InvalidInputError, VfcertError
from vfcert.validate import as_gain, as_pose_position
from vfcert.sim.api import simulate
from vfcert.sim.loop import LoopConfig
from vfcert.io import json_safe
from vfcert.camera import grid_features, read_features, read_layout_error
from vfcert.sim.result import check_l2, check_l2_two_channel, storage_kinds
from vfcert.sim.scenarios import SCENARIOS, load_trajectory_csv, make_scenario

__all__ = ["add_parser", "run"]


def _cmd_simulate_schedule(args):
    from vfcert.sim.schedule_run import simulate_schedule
    if args.gains or args.kc or args.ke or args.pd or args.trajectory:
        raise InvalidInputError("--schedule takes its gains from the schedule and its references from --waypoint; "
                                "give neither --gains, --kc/--ke, --pd nor --trajectory")
    if not args.waypoint:
        raise InvalidInputError("--schedule needs at least one --waypoint X Y Z (a reference position a segment)")
    if args.out:  # it would be silently ignored: a schedule's segments are printed, not saved as one run
        raise InvalidInputError("--out saves a single run; a --schedule run is printed (--json gives it for machines)")
    cfg = LoopConfig(step=args.step, frame_rate=args.frame_rate, delay=args.delay or 0, seed=args.seed,
                     max_steps=args.max_steps, max_memory=args.max_memory, noise_px=args.noise or 0.0,
                     focal_length=args.focal_length)
    res = simulate_schedule(args.schedule, args.waypoint, args.segment_duration, args.scenario, cfg,
                            progress=not args.quiet)
    rows = [(f"segment {s['segment']} (t0 = {s['t0']:g} s)",
             f"p_d {s['p_d']}, leaf {s['row']} (gamma {s['gamma_leaf']:.4g}): {s['status']}"
             + (f", (52) {'held' if s['l2_holds'] else 'FAILED'} (min slack {s['l2_min_slack']:.3g})"
                if "l2_holds" in s else "")) for s in res.segments]
    rows.append(("(52) on every segment", "held" if res.holds else "FAILED"))
    emit(json_safe(res.to_dict()), args.json, rows)
    return 0 if all(s["status"] == "ok" for s in res.segments) and len(res.segments) == len(args.waypoint) else 3


def _run_paths(out):
    """The two files ``--out`` names (``FILE.npz`` and ``FILE.json``), checked before the run."""
    from vfcert.io import check_output_file
    if os.path.isdir(out):  # FILE.npz beside the folder is never what was meant
        raise InvalidInputError(f"cannot write the run to {out}: it is a folder; give a file name (FILE.npz)")
    from vfcert.sim.result import SimResult
    for path in SimResult.paths(out):
        check_output_file(path)


def run(args):
    if args.schedule:
        return _cmd_simulate_schedule(args)
    if args.out:
        _run_paths(args.out)  # a path it cannot write is refused now, not after the run
    if args.gains:
        refuse_pd_with_gains(args)
        from vfcert.certify.files.bare import gains_from_file
        Kc, Ke, p_d, _, cert, content = gains_from_file(args.gains)
        if cert is None:  # a bare file: certified here, simulated anyway if it certifies nothing
            try:
                cert = certify_gains(Kc, Ke, p_d)
            except VfcertError:
                cert = None
    else:
        if args.kc is None or args.ke is None:
            raise InvalidInputError("give --gains FILE or --kc SPEC --ke SPEC")
        Kc, Ke = as_gain(parse_gain_spec(args.kc, "--kc"), "--kc"), as_gain(parse_gain_spec(args.ke, "--ke"), "--ke")
        p_d = as_pose_position(args.pd if args.pd else PD_DEFAULT, "--pd")
        try:
            cert = certify_gains(Kc, Ke, p_d)
        except VfcertError:
            cert = None  # simulate anyway: nothing certified, no slack reported
    if args.trajectory:
        sc = load_trajectory_csv(args.trajectory)
    else:
        sc = make_scenario(args.scenario, K(Kc, Ke, p_d), args.duration, eps=args.eps)
    if args.focal_error is not None and not -0.5 < args.focal_error < 0.5:
        raise InvalidInputError("--focal-error is a relative error of the observer's focal length, between -0.5 and 0.5 "
                                "(0.02 is 2 %)")
    features = read_features(args.features) if args.features else grid_features()
    model = None if args.layout_error is None else features + read_layout_error(args.layout_error, features.shape[0])
    cfg = LoopConfig(step=args.step, frame_rate=args.frame_rate, delay=args.delay or 0, jitter=args.jitter,
                     seed=args.seed, max_steps=args.max_steps, max_memory=args.max_memory,
                     noise_px=args.noise or 0.0,
                     focal_length=args.focal_length,
                     model_focal_length=None if args.focal_error is None else args.focal_length * (1 + args.focal_error),
                     model_features=model, features=features,
                     image_size=tuple(args.image_size) if args.image_size else None)
    r = simulate(Kc, Ke, p_d, sc, cfg, progress=not args.quiet)
    out = {**r.summary, "status": r.status, "scenario": sc.name}
    if cert is not None:
        out.update({f"gamma_{n}": b.gamma for n, b in cert.bounds.items()})
        for n in storage_kinds(cert):
            l2 = check_l2(r, cert, n)
            suffix = "" if n == "theorem2" else f"_{n}"
            out.update({f"l2_min_slack{suffix}": l2.min_slack, f"l2_min_slack_time{suffix}": l2.at_time,
                        f"l2_max_budget_used{suffix}": l2.max_budget_used})
            if r.ok:  # (52'): the measurement error n (calibration, noise, the image's linearisation) as an input
                try:
                    two = check_l2_two_channel(r, cert, 2.0 * cert.gamma(n), n)
                except VfcertError:
                    continue
                out.update({f"two_channel_held{suffix}": two.holds, f"two_channel_min_slack{suffix}": two.min_slack,
                            f"two_channel_budget_used{suffix}": two.max_budget_used,
                            f"two_channel_gamma_w{suffix}": two.gamma_w, f"two_channel_gamma_n{suffix}": two.gamma_n,
                            f"int_n2{suffix}": two.int_n2})
    if args.out:
        r.save(args.out)
        out["file"] = args.out
    rows = [(k, "n/a" if v is None else f"{v:.6g}" if isinstance(v, float) else
             "(in --json)" if isinstance(v, (dict, list)) else v) for k, v in out.items()]
    emit(r.json_safe(out), args.json, rows)
    return 0 if r.ok else 3


def add_parser(sub):
    """Register ``simulate``."""
    help_ = "simulate the nonlinear loop with the real camera and check (52) along the run"
    p = sub.add_parser("simulate", help=help_, description=help_ + ".",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="examples:\n  vfcert simulate --kc 24 --ke 2.4\n"
                              "  vfcert simulate --gains gains.json --frame-rate 60 --json\n"
                              "exit code 3: the run stopped (the reason is in the output)")
    add_gain_options(p)
    p.add_argument("--scenario", choices=tuple(SCENARIOS), default="paper",
                   help="target motion: " + "; ".join(f"{k}: {v[1]}" for k, v in SCENARIOS.items())
                        + " (default paper)")
    p.add_argument("--trajectory", metavar="CSV",
                   help="target poses from a CSV of t,x,y,z,rx,ry,rz or t,x,y,z,qw,qx,qy,qz [s, m, rad]")
    add_camera_options(p, "camera (default: the paper's continuous-time loop; the image sampled and the "
                          "inputs held, ZOH, with --frame-rate)")
    p.add_argument("--seed", type=int, default=0, help="seed of the pixel noise and the frame jitter (default 0)")
    p.add_argument("--noise", type=finite, metavar="PX", help="pixel noise sigma [px] (needs --frame-rate)")
    p.add_argument("--focal-error", type=finite, metavar="REL",
                   help="the observer's focal length is (1 + REL) times the camera's (a calibration error)")
    p.add_argument("--layout-error", metavar="CSV",
                   help="the observer's feature layout minus the real one: 9 rows dx,dy,dz [m] (as vfcert calibration "
                        "--out writes a witness)")
    p.add_argument("--features", metavar="CSV", help="the target's points: rows x,y,z [m] in its frame (default the 3x3 "
                                                     "grid of pitch 0.1 m)")
    p.add_argument("--duration", type=positive, metavar="S", help="simulated time [s] (default 8)")
    p.add_argument("--eps", type=positive, default=0.02, metavar="EPS",
                   help="worst-case twist size [m/s, rad/s] (default 0.02)")
    p.add_argument("--focal-length", type=positive, default=800.0, metavar="PX",
                   help="focal length lambda [px] (default 800)")
    p.add_argument("--image-size", nargs=2, type=positive, metavar=("W", "H"),
                   help="finite image [px]: a feature leaving it stops the run")
    p.add_argument("--step", type=positive, default=2e-3, metavar="S", help="integration step [s] (default 0.002)")
    p.add_argument("--max-steps", type=int, default=5_000_000, metavar="N",
                   help="refuse runs needing more integration steps than N (default 5,000,000)")
    p.add_argument("--max-memory", type=positive, default=8.0, metavar="GB",
                   help="refuse runs estimated to need more memory than GB [GB] (default 8; about 1.6 kB a step "
                        "with 9 features, measured)")
    p.add_argument("--out", metavar="FILE", help="save the run (FILE.npz + FILE.json)")
    g = p.add_argument_group("a gain schedule (vfcert schedule): the reference moves across its leaves")
    g.add_argument("--schedule", metavar="DIR", help="the schedule dataset; each segment uses the gains of the "
                                                     "leaf that holds its waypoint")
    g.add_argument("--waypoint", nargs=3, type=finite, action="append", metavar=("X", "Y", "Z"),
                   help="a reference position for one segment [m] (repeat: one per segment)")
    g.add_argument("--segment-duration", type=positive, default=4.0, metavar="S",
                   help="length of a segment [s] (default 4); (52) is checked on each from its own V(t_k+)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=run)
