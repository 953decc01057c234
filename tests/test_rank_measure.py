"""The rank measure of a frame (:mod:`model.rank`): what the method needs, the smallest
singular value of the frame with unit columns over the largest, so that a well-posed
mechanical system is accepted however many joints it couples (issue 33: a pinned humanoid's
F_f = [0; M^-1] was refused by Hadamard's ratio |det F| / prod |columns|), and a frame that
does lose rank is refused.

Checked against independent facts: the measure is 1 for orthogonal columns of one length; it
is the inverse condition number of the unit-column frame (numpy's ``cond``); dependent columns
give 0; columns of unequal lengths give their spread, a column shrinking to nothing its
length's ratio.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from motionsketch_cli.model.rank import RANK_TOL, check_along, full_rank_measure


def _humanoid_frame(joints: int = 22, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(F, M): F = [[I, 0], [0, M^-1]] of a strongly coupled mass matrix M, positive definite
    with eigenvalues 1.1e-3 to 66 (those of PHLAME's pinned Digit)."""
    Q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(joints, joints)))
    M = Q @ np.diag(np.geomspace(1.1e-3, 66.0, joints)) @ Q.T
    F = np.zeros((2 * joints, 2 * joints))
    F[:joints, :joints] = np.eye(joints)
    F[joints:, joints:] = np.linalg.inv(M)
    return F, M


def test_a_coupled_mass_matrix_is_full_rank_where_hadamards_ratio_is_nothing():
    F, M = _humanoid_frame()
    columns = np.linalg.norm(F, axis=0)
    hadamard = abs(np.linalg.det(F)) / np.prod(columns)
    assert hadamard < 1e-30  # what the old test measured, and refused
    unit = F / columns
    measure = full_rank_measure(F)
    assert np.isclose(measure, 1.0 / np.linalg.cond(unit), rtol=1e-8)
    assert measure > 1e3 * RANK_TOL
    np.linalg.cholesky(M)  # the method's own need: M positive definite
    model = SimpleNamespace(n=len(F), m=len(F) // 2, frame=lambda v: (np.broadcast_to(
        F, v.shape[:-1] + F.shape),))
    assert check_along(model, np.zeros((5, len(F))), np.linspace(0, 1, 5)) is None


def test_a_frame_that_loses_rank_is_refused():
    F, _ = _humanoid_frame(joints=4)
    turn, _ = np.linalg.qr(np.random.default_rng(1).normal(size=(8, 8)))
    assert np.isclose(full_rank_measure(5.0 * turn), 1.0)  # orthogonal, of any one scale
    assert np.isclose(full_rank_measure(np.eye(8) * np.arange(1, 9)), 1 / 8)  # the spread
    singular = F.copy()
    singular[:, 5] = 3.0 * singular[:, 6]
    assert full_rank_measure(singular) < 1e-14
    shrunk = np.eye(8)
    shrunk[:, 2] *= 1e-12
    assert np.isclose(full_rank_measure(shrunk), 1e-12)
    huge = np.eye(8)
    huge[:, 4] = 1e200  # its length overflows: rank lost, not an SVD error
    assert full_rank_measure(huge) == 0.0
    model = SimpleNamespace(n=8, m=4, frame=lambda v: (np.broadcast_to(
        singular, v.shape[:-1] + (8, 8)),))
    why = check_along(model, np.zeros((3, 8)), np.linspace(0, 1, 3))
    assert why is not None and "loses rank" in why


def test_the_check_screens_by_the_determinant_and_decides_as_the_svd():
    rng = np.random.default_rng(6)
    F = rng.normal(size=(400, 4, 4))
    F[::7, :, 3] = F[::7, :, 2] * (1 + 1e-12)  # nearly dependent columns at every 7th
    model = SimpleNamespace(n=4, m=2, frame=lambda v: (F,))
    from motionsketch_cli.model import rank

    screened = rank._screened(model, F)
    exact = full_rank_measure(F)
    assert ((screened < RANK_TOL) == (exact < RANK_TOL)).all()
    assert (screened[exact < RANK_TOL] == exact[exact < RANK_TOL]).all()
    why = check_along(model, np.zeros((400, 4)), np.linspace(0, 1, 400))
    assert why is not None and "t=0" in why
