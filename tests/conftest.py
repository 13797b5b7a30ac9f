import os

import numpy as np
import pytest
from hypothesis import settings

# CI runs the same examples every time; locally hypothesis explores
settings.register_profile("ci", derandomize=True, deadline=None)
if os.environ.get("CI"):
    settings.load_profile("ci")

PAPER_PD = np.array([0.0, 0.0, 1.0])
# Section 6 of the paper: (K_c, K_e, the gamma the paper reports)
PAPER_GAINS = [(24.0, 2.4, 0.61), (72.0, 24.0, 0.21)]


def random_rotation(rng):
    from scipy.spatial.transform import Rotation
    return Rotation.random(random_state=rng).as_matrix()


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
