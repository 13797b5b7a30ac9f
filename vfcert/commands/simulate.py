"""The ``simulate`` subcommand (thin over :mod:`vfcert.sim.api`)."""

import argparse
import os

from vfcert.certify.certificate import certify_gains
from vfcert.commands.options import (PD_DEFAULT, add_camera_options, add_gain_options, emit, finite, noise_pixels,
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
    given = getattr(args, "_given", {})
    if "waypoint" in given or "segment_duration" in given:
        raise InvalidInputError("--waypoint and --segment-duration are the segments of a --schedule run: give "
                                "--schedule DIR, or drop them")
    if args.trajectory and ("duration" in given or "scenario" in given or "eps" in given):
        raise InvalidInputError("--trajectory is the target's motion and its length: drop --scenario, --duration "
                                "and --eps (or drop --trajectory)")
    if "seed" in given and args.noise is None and args.jitter is None:
        raise InvalidInputError("--seed seeds the pixel noise and the frame jitter: give --noise or --jitter with it "
                                "(a run without them draws nothing)")
    if "eps" in given and args.scenario != "worst-case":
        raise InvalidInputError(f"--eps is the worst-case twist size: it goes with --scenario worst-case, not "
                                f"{args.scenario}")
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
            out.update({f"l2_held{suffix}": l2.holds, f"l2_min_slack{suffix}": l2.min_slack,
                        f"l2_min_slack_time{suffix}": l2.at_time, f"l2_max_budget_used{suffix}": l2.max_budget_used})
            if r.ok:  # (52'): the measurement error n (calibration, noise, the image's linearisation) as an input
                try:
                    two = check_l2_two_channel(r, cert, 2.0 * cert.gamma(n), n)
                except VfcertError:
                    continue
                out.update({f"two_channel_held{suffix}": two.holds, f"two_channel_min_slack{suffix}": two.min_slack,
                            f"two_channel_budget_used{suffix}": two.max_budget_used,
                            f"two_channel_gamma_w{suffix}": two.gamma_w, f"two_channel_gamma_n{suffix}": two.gamma_n,
                            f"int_n2{suffix}": two.int_n2})
    out["covered_by_certificate"], out["coverage_note"] = _coverage(cert, cfg)
    if args.out:
        r.save(args.out)
        out["file"] = args.out
    emit(r.json_safe(out), args.json, _table(out, cert, cfg))
    return 0 if r.ok else 3


def _coverage(cert, cfg):
    """Is the loop that ran the one the certificates are about?  ``(bool, why)``."""
    if cert is None:
        return False, "these gains certify nothing: (52) is not checked"
    outside = []
    if cfg.frame_rate is not None:
        outside.append(f"a {cfg.frame_rate:g} Hz camera (vfcert gamma --frame-rate certifies that loop)")
    if cfg.model_focal_length is not None or cfg.model_features is not None:
        outside.append("a calibration error ((52') covers it, n as an input)")
    if cfg.noise_px:
        outside.append("pixel noise ((52') covers it, n as an input)")
    if not outside:
        return True, "the continuous-time loop, exactly calibrated"
    return False, ("the certificates are of the continuous-time loop, exactly calibrated; this run has "
                   + ", ".join(outside) + ": a negative slack does not contradict (52)")


def _table(out, cert, cfg):
    """The table for people: the verdicts first, then the run's numbers with their units."""
    def num(key, unit="", digits=6):
        v = out.get(key)
        return "n/a" if v is None else (f"{v:.{digits}g}" + (f" {unit}" if unit else "")) if isinstance(v, float) \
            else str(v)
    loop = "continuous time" if cfg.frame_rate is None else (
        f"camera {cfg.frame_rate:g} Hz, {cfg.delay} frame(s) of latency" + (", jittered frames" if cfg.jitter else "")
        + (f", pixel noise {cfg.noise_px:g} px" if cfg.noise_px else ""))
    rows = [("status", out["status"] if out["status"] == "ok" else f"STOPPED: {out['status']}"),
            ("scenario", f"{out['scenario']}, {num('duration', 's')}"),
            ("loop", loop),
            ("certificates cover this run", ("yes: " if out["covered_by_certificate"] else "NO: ") + out["coverage_note"])]
    for n in storage_kinds(cert) if cert is not None else ():
        sfx = "" if n == "theorem2" else f"_{n}"
        if f"l2_held{sfx}" not in out:
            continue
        held = "held" if out[f"l2_held{sfx}"] else "FAILED"
        rows.append((f"(52) with {n}'s storage (gamma {cert.gamma(n):.6g})",
                     f"{held}: min slack {num('l2_min_slack' + sfx)} at t = {num('l2_min_slack_time' + sfx, 's', 4)}, "
                     f"budget used {100 * out['l2_max_budget_used' + sfx]:.3g} %"))
        if f"two_channel_held{sfx}" in out:
            held2 = "held" if out[f"two_channel_held{sfx}"] else "FAILED"
            rows.append((f"(52') with {n}'s storage, n as an input",
                         f"{held2} at gamma_w = {num('two_channel_gamma_w' + sfx)}, gamma_n = "
                         f"{num('two_channel_gamma_n' + sfx)}: budget used "
                         f"{100 * out['two_channel_budget_used' + sfx]:.3g} %"))
    if cert is not None:
        rows.append(("gamma certified (Theorem 2 / tight / linear floor)",
                     " / ".join(num(f"gamma_{k}") for k in ("theorem2", "tight", "linear"))
                     + " (of the continuous-time loop)"))
    units = [("int_e2", "int |e|^2 dt", "(m^2 + rad^2) s"), ("int_w2", "int |V_wo|^2 dt", "(m^2 + rad^2) / s"),
             ("V0", "V(0), the storage at the start", "m^2 + rad^2"),
             ("empirical_gain", "empirical gain sqrt(int|e|^2 / int|V_wo|^2)", "s"),
             ("max_error_moving", "max |e| while the target moves", "m, rad"),
             ("final_error", "final |e|", "m, rad"), ("settling_time", "settling time", "s"),
             ("max_measurement_error", "max |e_e measured - e_e| (n, the image's linearisation)", "m, rad"),
             ("int_n2", "int |n|^2 dt", "(m^2 + rad^2) s"), ("max_cond_J", "max condition number of J", ""),
             ("max_orthogonality_error", "max |R^T R - I|", "")]
    rows += [(label, num(key, unit)) for key, label, unit in units if key in out]
    if out.get("settled") is False:
        rows.append(("settled", "NO: |e| did not settle in the run"))
    if "file" in out:
        rows.append(("written", f"{out['file']}.npz and {out['file']}.json"))
    rows.append(("every number", "vfcert simulate ... --json"))
    return rows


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
    p.add_argument("--noise", type=noise_pixels, metavar="PX", help="pixel noise sigma [px] (needs --frame-rate)")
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
