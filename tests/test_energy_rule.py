"""The energy's quadrature (:mod:`controls.table`): Simpson's rule for systems with drift,
scipy's numbers without scipy.integrate."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.mark.parametrize("N", [2, 3, 4, 5, 200, 201])
@pytest.mark.parametrize("uniform", [True, False])
def test_simpsons_rule_is_scipys_to_the_bit(N, uniform):
    """:func:`controls.table.simpson` (the energies of systems with drift, without importing
    scipy.integrate) gives scipy.integrate.simpson's numbers exactly, on an even number of
    points (its Cartwright correction) and an odd one, on uniform and uneven points."""
    from scipy.integrate import simpson as scipys

    from motionsketch_cli.controls.table import simpson

    rng = np.random.default_rng(N)
    t = np.linspace(0.0, 1.0, N) if uniform else np.sort(rng.uniform(0.0, 1.0, N))
    y = rng.normal(size=N) ** 2
    assert simpson(y, t) == float(scipys(y, x=t))
