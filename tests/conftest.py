"""Shared fixtures: the shipped thesis problems, loaded once per session."""

from __future__ import annotations

import pytest

from fsf_opt.model.problem import load_problem


@pytest.fixture(scope="session", autouse=True)
def _single_threaded_blas():
    """As the CLI does: one BLAS thread (much faster for the matrix sizes used here)."""
    from fsf_opt.optimise.selection import blas_threads

    with blas_threads(1):
        yield


@pytest.fixture(scope="session")
def two_dof():
    return load_problem("two_dof")


@pytest.fixture(scope="session")
def two_dof_visco():
    return load_problem("two_dof_viscoelastic")


@pytest.fixture(scope="session")
def abe():
    return load_problem("abe_beam")
