"""Expanded system, principal sheet and transforms: properties on random structures.

- principal-sheet poles of the expanded system = poles of the quadratic pencil
  ``s^2 M + s C + K`` (thesis Eq 37 vs Eq 26);
- ``Phi`` maps every retained modal vector exactly: ``x = Phi y`` (thesis Eq 49);
- ``G* y = G x`` on the retained modes (thesis Eq 60, 65);
- results do not change when DOFs are permuted.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fsf_opt import InputError
from fsf_opt.fractional.expanded import Channel, expand, expand_matrices
from fsf_opt.fractional.modal import principal_modes
from fsf_opt.model.structure import Structure
from fsf_opt.thesis.transforms import transformation

SETTINGS = settings(max_examples=25, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


@st.composite
def structures(draw, viscous=False):
    N = draw(st.integers(2, 4))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(N, N))
    M = A @ A.T + N * np.eye(N)
    B = rng.normal(size=(N, N))
    K = B @ B.T + 0.5 * np.eye(N)
    C = None
    if viscous:
        E = rng.normal(size=(N, N))
        C = 0.05 * (E @ E.T)
    D = np.zeros((N, 1))
    D[0, 0] = 1.0
    return Structure(M=M, K=K, C=C, D=D)


def _pencil_poles(s: Structure) -> np.ndarray:
    from fsf_opt.thesis.lqr import state_space

    A, _ = state_space(s.M, s.K, s.D, s.C)
    return np.linalg.eigvals(A)


@SETTINGS
@given(structures(viscous=True), st.sampled_from([1, 2, 3]))
def test_principal_poles_equal_pencil_poles(s, n):
    modes = principal_modes(expand(s, n))
    ref = _pencil_poles(s)
    assert modes.s.size == ref.size
    scale = np.max(np.abs(ref))
    for p in ref:
        assert np.min(np.abs(modes.s - p)) <= 1e-8 * scale


@SETTINGS
@given(structures(viscous=True), st.sampled_from([2, 3]))
def test_phi_maps_retained_modes_and_gstar_equals_g(s, n):
    fs = expand(s, n)
    modes = principal_modes(fs)
    N = s.n_dof
    # one sensor cannot observe N modes with only 2n channels if 2N > 2n; use enough DOFs
    dofs = list(s.dof_labels)
    orders = [Fraction(k, n) for k in range(2 * n)]
    chans = [Channel(d, o) for d in dofs for o in orders][: 2 * N]
    tr = transformation(modes, fs.state_rows(), fs.rows(chans))
    X = modes.vectors[fs.state_rows()]
    Y = modes.vectors[fs.rows(chans)]
    np.testing.assert_allclose(tr.Phi @ Y, X, atol=1e-8 * np.max(np.abs(X)))
    G = np.random.default_rng(0).normal(size=(1, 2 * N))
    np.testing.assert_allclose((G @ tr.Phi) @ Y, G @ X, atol=1e-8 * np.max(np.abs(G @ X)) + 1e-12)


@SETTINGS
@given(structures(), st.permutations(range(4)))
def test_permutation_invariance(s, perm):
    perm = [p for p in perm if p < s.n_dof]
    sp = s.permuted(perm)
    a = principal_modes(expand(s, 2)).s
    b = principal_modes(expand(sp, 2)).s
    a, b = a[np.argsort(a.imag)], b[np.argsort(b.imag)]
    np.testing.assert_allclose(a, b, atol=1e-9 * np.max(np.abs(a)))
    # the same channels (by label) give the same gain-independent transform
    orders = ("3/2", "1", "1/2", "0")
    chans = [Channel(d, o) for d in s.dof_labels[:2] for o in orders][: 2 * s.n_dof]
    if len(chans) < 2 * s.n_dof:
        return
    fa, fb = expand(s, 2), expand(sp, 2)
    ta = transformation(principal_modes(fa), fa.state_rows(), fa.rows(chans))
    tb = transformation(principal_modes(fb), fb.state_rows(), fb.rows(chans))
    N = s.n_dof
    rows = np.concatenate([perm, np.array(perm) + N])
    np.testing.assert_allclose(tb.Phi, ta.Phi[rows], rtol=1e-6, atol=1e-8)


def test_layout_and_channels():
    s = Structure(M=np.eye(2), K=np.diag([1.0, 4.0]), D=[[1.0], [0.0]])
    fs = expand(s, 2)
    assert fs.size == 8 and fs.block("3/2") == 0 and fs.block(0) == 3
    assert fs.row(1, "1/2") == 2 * 2 + 1
    with pytest.raises(InputError, match="base grid"):
        fs.block("1/3")
    with pytest.raises(InputError, match="base grid"):
        fs.block(2)
    C = fs.output_matrix([Channel("w1", "1")])
    assert C[0, fs.row(0, 1)] == 1 and C.sum() == 1


def test_viscoelastic_poles_solve_the_fractional_characteristic_equation():
    # b = 1/3 with n = 2 needs base order 1/6 (thesis Eq 70)
    M = np.diag([1.0, 2.0])
    K = np.array([[3.0, -1.0], [-1.0, 2.0]])
    KV = np.diag([0.2, 0.1])
    fs = expand_matrices(M, K, K_V=KV, b="1/3", D=np.eye(2), n=2)
    assert fs.m == 6
    modes = principal_modes(fs)
    assert modes.n_modes == 2
    for lam, s in zip(modes.lam, modes.s, strict=True):
        char = s**2 * M + lam**2 * KV + K  # s^(1/3) = lam^2 on the principal sheet
        assert abs(np.linalg.det(char)) < 1e-9 * np.linalg.norm(K) ** 2
    # every off-sheet eigenvalue is in the Matignon-stable region |arg| > pi/12
    lam = np.linalg.eigvals(fs.A)
    assert np.all(np.abs(np.angle(lam)) > np.pi / 12)


def test_singular_phi_b_is_a_clear_error():
    from fsf_opt import SolverError

    s = Structure(M=np.eye(2), K=np.array([[2.0, -1.0], [-1.0, 2.0]]), D=[[1.0], [0.0]])
    fs = expand(s, 2)
    # the same channel twice cannot observe two modes
    chans = [Channel("w1", "0")] * 4
    with pytest.raises(SolverError, match="singular"):
        transformation(principal_modes(fs), fs.state_rows(), fs.rows(chans))
    with pytest.raises(InputError, match="exactly 4 channels"):
        transformation(principal_modes(fs), fs.state_rows(), fs.rows(chans[:2]))
