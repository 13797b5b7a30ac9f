"""The ``check`` command: re-verify a gain-set file, or a row of a sweep or schedule dataset."""

import os


from vfcert.commands.options import add_command, add_file_argument, dataset_row, emit, file_from_args
from vfcert.errors import GainFileError, InvalidInputError, VfcertError
from vfcert.certify.files.gainset import load_gainset
from vfcert.certify.files.formats import EXTENSIONS

__all__ = ["add_parser", "run"]


def _bare(path):
    """Does ``path`` read as a bare gain file (and carry no vfcert certificate, whose refusal stands)?"""
    from vfcert.certify.files.bare import is_vfcert_gain_set, read_bare_gains
    from vfcert.io import read_bounded
    try:
        if is_vfcert_gain_set(read_bounded(path, "gain file"), os.path.splitext(str(path))[1].lower()):
            return False
        read_bare_gains(path)
    except (VfcertError, OSError, ValueError, RecursionError):  # whatever it is, it is not bare gains
        return False
    return True


def _full(args):
    """``check DIR --full``: every chunk of a dataset read and every row re-derived (each Monte-Carlo run again)."""
    import vfcert.certify.region.schedule
    import vfcert.certify.region.sweep_dataset
    import vfcert.sim.montecarlo  # noqa: F401 (the row verifiers of every kind)
    from vfcert.dataset import Dataset
    if args.row is not None:
        raise InvalidInputError("--full re-verifies every row; give it or --row I, not both")
    ds = Dataset.open(args.file)
    n = sum(1 for _ in ds.verified_rows(full=True))
    out = {"dataset": args.file, "kind": ds.manifest["kind"], "rows": n, "chunks": len(ds.done_chunks()),
           "complete": ds.complete, "verified": True}
    emit(out, args.json, [("dataset", args.file), ("kind", out["kind"]),
                          ("rows re-derived", f"{n} of {ds.manifest['n_items']} in {out['chunks']} chunks: every "
                                              "one re-derived from the spec")])
    return 0


def run(args):
    file_from_args(args)
    if getattr(args, "full", False):
        if not os.path.isdir(args.file):
            raise InvalidInputError("--full goes with a dataset folder (sweep, schedule or Monte-Carlo)")
        return _full(args)
    if os.path.isdir(args.file):
        ds, row, cert, region, _ = dataset_row(args)
        out = {**cert.to_dict(), "dataset": args.file, "row": args.row}
        rows = [("dataset", args.file), ("row", args.row)] + cert.summary_rows()
        if region is not None:
            out.update(region.to_dict())
            rows += [("box", str(region.region.box)),
                     ("gamma_theorem2 over the box", f"{region.gamma_theorem2:.10g}: re-verified at every vertex")]
        emit(out, args.json, rows)
        return 0
    if args.row is not None:
        raise InvalidInputError("--row goes with a dataset folder, not a gain-set file")
    try:
        content, cert = load_gainset(args.file)
    except GainFileError:
        if _bare(args.file):  # gains another tool wrote: certify makes them a gain set
            raise GainFileError(f"{args.file} holds bare gains (K_c, K_e, p_d), not a vfcert gain set: certify them "
                                f"with: vfcert certify {args.file} --out gains.json") from None
        raise
    rows = [("file", args.file), ("sha256", content["sha256"][:16] + "..."),
            ("structure", content.get("structure"))] + cert.summary_rows()
    out = {**cert.to_dict(), "file": args.file, "sha256": content["sha256"]}
    if content.get("camera"):
        out["camera"] = content["camera"]
        rows += [("camera record", "re-verified")]
    if content.get("region"):
        r = content["region"]
        out["region"] = r
        rows += [("region", ", ".join(f"{k} {v}" for k, v in r.items() if k in ("box", "vertices"))),
                 ("gamma_theorem2 over the region", f"{r['gamma_theorem2']:.10g}: re-verified at every vertex")]
    if content.get("real_loop"):
        rl = content["real_loop"]
        out["real_loop"] = rl
        size = rl["camera"]["image_size"]
        rows += [("region of attraction", f"V <= {rl['level']:.6g} (binds: {rl['binding']}), |n|/|e_e| <= "
                  f"{rl['rho']:.6g} <= rho* {rl['rho_star']:.6g}: re-verified for the "
                  + (f"{size[0]:g}x{size[1]:g} px" if size else "unbounded") + f" image at "
                  f"{rl['camera']['focal_length']:g} px")]
    if content.get("real_loop_camera"):
        rc = content["real_loop_camera"]
        out["real_loop_camera"] = rc
        cam = rc["camera"]
        rows += [("region on the camera", (f"V <= {rc['level']:.6g} from rest at {cam['frame_rate']:g} Hz with "
                                           f"{cam['delay']} frame(s) of latency: re-verified (bounds recomputed "
                                           "from the gains, the storage's LMI checked by eigenvalues)"))]
    design = content.get("design")
    if isinstance(design, dict) and design.get("real_loop"):
        d = design["real_loop"]
        out["design_real_loop"] = d
        rows += [("designed for the real loop", f"local gamma {d['local_gamma']:.10g} on V <= {d['level']:.6g} "
                  f"({d['radius_translation_mm']:.4g} mm or {d['radius_rotation_deg']:.4g} deg), |n|/|e_e| <= "
                  f"{d['rho']:.6g}: re-verified from the gains")]
    emit(out, args.json, rows)
    return 0


def add_parser(sub):
    """Register ``check``."""
    p = add_command(sub, "check", "re-verify a gain-set file (" + ", ".join(EXTENSIONS) + ")",
             "vfcert check gains.json    # exit 0 when it re-verifies, 2 with the reason")
    add_file_argument(p, "the gain-set file, or a sweep or schedule dataset folder with --row")
    p.add_argument("--row", type=int, metavar="I", help="the row of a sweep or schedule dataset to re-verify")
    p.add_argument("--full", action="store_true",
                   help="re-derive every row of a dataset folder (a Monte-Carlo study: every run again)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=run)
