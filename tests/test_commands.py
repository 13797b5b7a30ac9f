"""The command line as a newcomer meets it: units in every help, values that cannot be meant refused."""

import argparse

import numpy as np
import pytest

import vfcert
from vfcert.commands import COMMANDS, build_parser, main
from vfcert.errors import InvalidInputError

# options whose values carry a physical unit: their help says it, in brackets
UNIT_OPTIONS = {"focal_length", "image_size", "pd", "min_depth", "frame_rate", "jitter", "step", "duration", "eps",
                "noise", "kc_max", "ke_max", "kc_min", "ke_min", "rate_max", "budget", "delay", "max_memory",
                "segment_duration", "cluster_timeout", "region", "waypoint", "init_position", "init_rotation",
                "init_camera", "layout_tolerance", "twist_max", "x", "y", "z", "kc", "ke"}


def _subparsers():
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


def test_every_option_with_a_unit_says_it_in_its_help():
    seen, missing = set(), []
    for name, p in _subparsers().items():
        for a in p._actions:
            if a.dest in UNIT_OPTIONS:
                seen.add(a.dest)
                if "[" not in (a.help or ""):
                    missing.append(f"{name} {a.option_strings[-1]}")
    assert missing == []
    assert {"focal_length", "image_size", "frame_rate", "kc_max", "delay", "pd"} <= seen  # the check sees them
    assert set(_subparsers()) == set(COMMANDS)


@pytest.mark.parametrize("command", ["roa", "simulate"])
@pytest.mark.parametrize("value,says", [("8e-3", "reads as metres"), ("8", "the focal length is in pixels"),
                                        ("0.5", "reads as metres"), ("1e308", "beyond any camera")])
def test_a_focal_length_that_cannot_be_meant_is_refused_naming_the_unit(command, value, says, capsys):
    assert main([command, "--kc", "24", "--ke", "2.4", "--focal-length", value]
                + (["--quiet"] if command == "simulate" else [])) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and says in err and "px" in err, err


@pytest.mark.parametrize("command", ["roa", "simulate"])
@pytest.mark.parametrize("size,says", [(("64", "48"), "does not fit a 64 x 48 px image"),
                                       (("1e308", "1e308"), "from 1 to"), (("0.5", "480"), "from 1 to")])
def test_an_image_size_that_cannot_be_meant_is_refused(command, size, says, capsys):
    assert main([command, "--kc", "24", "--ke", "2.4", "--image-size", *size]
                + (["--quiet"] if command == "simulate" else [])) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and says in err and ("pixels" in err or "px" in err), err


def test_the_library_refuses_the_same_values():
    with pytest.raises(InvalidInputError, match="reads as metres"):
        vfcert.LoopConfig(focal_length=8e-3)
    with pytest.raises(InvalidInputError, match="target spans 1.6 px"):
        vfcert.simulate(24, 2.4, [0, 0, 1], config=vfcert.LoopConfig(focal_length=8.0))
    with pytest.raises(InvalidInputError, match="reads as metres"):
        vfcert.region_of_attraction(24, 2.4, focal_length=8e-3)
    with pytest.raises(InvalidInputError, match="target spans"):
        vfcert.region_of_attraction(24, 2.4, focal_length=40.0)  # 8 px at 1 m: a 0.2 m target is 8 px


def test_the_boundary_of_the_target_size_check():
    from vfcert.camera import MIN_TARGET_PX, check_camera, grid_features
    po = grid_features()  # 0.2 m across at 1 m: lam * 0.2 px
    lam = MIN_TARGET_PX / 0.2
    assert check_camera(lam * (1 + 1e-9), None, po, np.array([0, 0, 1.0]))[0] == pytest.approx(lam)
    with pytest.raises(InvalidInputError, match="target spans"):
        check_camera(lam * (1 - 1e-9), None, po, np.array([0, 0, 1.0]))
    assert check_camera(800.0, (640, 480), po, np.array([0, 0, 1.0])) == (800.0, (640.0, 480.0))
