"""Every example in every mode and backend still gives the recorded trajectory
(tests/golden.py): a refactoring keeps behaviour, to 1e-9 rad where the answer is exact
(pinv, hqp on daqp), to 1e-7 on polished proxqp and to 1e-6 on osqp (an ADMM tolerance)."""

from __future__ import annotations

import numpy as np
import pytest

from golden import EXAMPLES, GOLDEN, VARIANTS, arrays

TOLERANCE = {"hqp-osqp": 1e-6, "hqp-proxqp": 1e-7}  # rad; 1e-9 otherwise (pinv, daqp)


@pytest.fixture(scope="module")
def recorded():
    with np.load(GOLDEN) as data:
        return {key: data[key] for key in data.files}


@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize("name", EXAMPLES)
def test_the_recorded_trajectory_is_reproduced(recorded, name, variant):
    key = f"{name}/{variant}"
    now = arrays(name, variant)
    assert now[f"{key}/status"] == recorded[f"{key}/status"]
    assert now[f"{key}/times"].shape == recorded[f"{key}/times"].shape, "a different number of samples"
    np.testing.assert_allclose(now[f"{key}/times"], recorded[f"{key}/times"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(now[f"{key}/positions"], recorded[f"{key}/positions"], rtol=0,
                               atol=TOLERANCE.get(variant, 1e-9))
