"""The Examples sections of the public docstrings run, and say what they show."""

import doctest
import importlib

import pytest

MODULES = ["vfcert.certify.certificate", "vfcert.certify.design.gains", "vfcert.certify.sampled.hybrid", "vfcert.certify.noise",
           "vfcert.certify.sampled.bracket", "vfcert.sim.api", "vfcert.sim.result"]


@pytest.mark.parametrize("name", MODULES)
def test_examples_run(name):
    import matplotlib
    matplotlib.use("Agg")
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0
    # the simulator's examples are skipped (they compile the kernel); the others must run something
    assert result.attempted > 0 or name.startswith("vfcert.sim.")
