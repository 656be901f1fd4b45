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


@pytest.fixture(scope="session", autouse=True)
def _private_lqr_store(tmp_path_factory):
    """The persistent J_lqr store (fsf_opt.realised.lqr_store) in a folder of this run, so
    that tests neither read nor fill the user's cache (subprocesses inherit it)."""
    import os

    old = os.environ.get("FSF_OPT_CACHE")
    os.environ["FSF_OPT_CACHE"] = str(tmp_path_factory.mktemp("lqr-store"))
    yield
    if old is None:
        os.environ.pop("FSF_OPT_CACHE", None)
    else:
        os.environ["FSF_OPT_CACHE"] = old


@pytest.fixture(scope="session")
def two_dof():
    return load_problem("two_dof")


@pytest.fixture(scope="session")
def two_dof_visco():
    return load_problem("two_dof_viscoelastic")


@pytest.fixture(scope="session")
def abe():
    return load_problem("abe_beam")


@pytest.fixture(scope="module")
def two_dof_nlp_design():
    """The two_dof NLP design (``fsf-opt design two_dof --method nlp``), as written; shared
    by the discrete-controller and sampled-data tests."""
    from fsf_opt.fractional.design import Design

    return Design(problem="two_dof", method="nlp",
                  channels=[{"dof": "w1", "order": o} for o in ("0", "1/2", "1", "3/2")],
                  gain=[[-0.0809651115716679, 0.014406826778087408, 0.157952819626063,
                         -0.017403635336990245], [0.0, 0.0, 0.0, 0.0]])
