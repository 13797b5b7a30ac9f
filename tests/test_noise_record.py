"""A gain set's ``design.noise`` record is closed: an extra key, a bool for a number or a storage that its weights
do not give is refused (hash recomputed), the writer's own record is accepted."""

import json

import pytest
from vfcert.certify.files.gainset import canonical_sha256

import vfcert

PD = [0.0, 0.0, 1.0]


@pytest.fixture(scope="module")
def noise_file(tmp_path_factory):
    from vfcert.certify.design.noise import noise_design
    d = noise_design(PD, 2.0, "diagonal", vfcert.Limits(kc_max=100, ke_max=100, rate_max=60))
    return json.loads(open(d.save(tmp_path_factory.mktemp("n") / "g.json")).read())


@pytest.mark.parametrize("edit,phrase", [(lambda n: n.update(note="forged"), "holds exactly"),
                                         (lambda n: n.pop("margin"), "holds exactly"),
                                         (lambda n: n.update(gamma_n=True), "must be numbers"),
                                         (lambda n: n.update(storage="tight"), "storage")])
def test_an_edited_noise_record_is_refused(noise_file, tmp_path, edit, phrase):
    vfcert.GainSet.from_dict(noise_file)  # the writer's own record verifies
    bad = json.loads(json.dumps(noise_file))
    edit(bad["design"]["noise"])
    bad["sha256"] = canonical_sha256(bad)
    with pytest.raises(vfcert.GainFileError, match=phrase):
        vfcert.GainSet.from_dict(bad, "forged")
