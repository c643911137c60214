"""Every example in every mode and backend still gives the recorded trajectory
(tests/golden.py): a refactoring keeps behaviour, within the tolerance golden.TOLERANCE
states, which holds on every CPU (the recording was made on another one)."""

from __future__ import annotations

import numpy as np
import pytest

from golden import EXAMPLES, GOLDEN, TOLERANCE, VARIANTS, arrays


@pytest.fixture(scope="module")
def recorded():
    with np.load(GOLDEN) as data:
        return {key: data[key] for key in data.files}


@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize("name", EXAMPLES)
def test_the_recorded_trajectory_is_reproduced(recorded, name, variant):
    key = f"{name}/{variant}"
    now = arrays(name, variant)
    tolerance = TOLERANCE[variant]
    assert now[f"{key}/status"] == recorded[f"{key}/status"]
    assert now[f"{key}/times"].shape == recorded[f"{key}/times"].shape, "a different number of samples"
    np.testing.assert_allclose(now[f"{key}/times"], recorded[f"{key}/times"], rtol=0, atol=tolerance)
    np.testing.assert_allclose(now[f"{key}/positions"], recorded[f"{key}/positions"], rtol=0,
                               atol=tolerance)
