"""A small hypothesis-driven run of the fuzz harness (``bench/fuzz.py``): the policy holds.

Each example is a command line built from drawn numbers, judged as the harness judges
it: exit 0, 2 or 3, one line on stderr for a user error, strict JSON, verified
certificates, nothing left behind.
"""

import importlib.util
import os

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

_spec = importlib.util.spec_from_file_location(
    "vfcert_fuzz", os.path.join(os.path.dirname(__file__), "..", "bench", "fuzz.py"))
fuzz = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fuzz)

numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                    st.floats(min_value=1e-3, max_value=1e3).map(repr),
                    st.sampled_from(["0", "-1", "abc", "", "1e400", "nan"]))
gains = st.one_of(numbers, st.lists(st.floats(min_value=0.01, max_value=500), min_size=6, max_size=6)
                  .map(lambda v: ",".join(map(repr, v))))


def _judge(argv, out=None):
    found, detail, rc = fuzz.run_cli(argv, out)
    assert not any(found.values()), (argv, found, detail)


@pytest.fixture
def scratch(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(pd=st.lists(numbers, min_size=3, max_size=3), kc=gains, ke=gains, camera=st.booleans(),
       rate=st.floats(min_value=1, max_value=500), delay=st.integers(-1, 3))
def test_gamma_follows_the_policy(scratch, pd, kc, ke, camera, rate, delay):
    argv = ["gamma", "--pd", *pd, "--kc", kc, "--ke", ke, "--json"]
    if camera:
        argv += ["--frame-rate", repr(rate), "--delay", str(delay)]
    _judge(argv)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(kc_max=numbers, ke_max=numbers, structure=st.sampled_from(["scalar", "diagonal", "full"]),
       ext=st.sampled_from([".json", ".yaml", ".mat", ".txt", ""]), rate=st.one_of(st.none(), numbers))
def test_design_follows_the_policy(scratch, kc_max, ke_max, structure, ext, rate):
    out = f"g{ext}"
    argv = ["design", "--pd", "0", "0", "1", "--kc-max", kc_max, "--ke-max", ke_max,
            "--structure", structure, "--out", out, "--json"]
    if rate is not None:
        argv += ["--rate-max", rate]
    _judge(argv, out)
    assert not [p for p in os.listdir(scratch) if p.startswith(".vfcert-")]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2 ** 32 - 1))
def test_tampered_gain_files_are_refused_cleanly(scratch, seed, tampering_context):
    import numpy as np
    argv, _ = fuzz.case_check(np.random.default_rng(seed), tampering_context)
    _judge(argv)


@pytest.fixture(scope="module")
def tampering_context(tmp_path_factory):
    import json
    import vfcert
    folder = tmp_path_factory.mktemp("gains")
    path = str(folder / "g.json")
    vfcert.design([0, 0, 1], "diagonal", vfcert.Limits(kc_max=100, ke_max=100, rate_max=60)).save(path)
    return {"gainfiles": [path], "content": json.load(open(path))}
