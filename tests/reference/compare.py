"""How closely production and reference must agree where the model computes in single
precision (the safety term, docs/model.md)."""
from __future__ import annotations

import numpy as np


def close_single(got, want, scale: float) -> None:
    """Agreement to single precision's rounding (a few ulps) at the magnitude ``scale``."""
    np.testing.assert_allclose(np.asarray(got, float), np.asarray(want, float), rtol=1e-5,
                               atol=1e-5 * scale)
