"""Every printed Example-1 value (and the calibrated ABE frequencies) is a test.

Reference values: ``fsf_opt.thesis.values`` (transcribed from thesis.txt with the
printed decimals; OCR corrections listed in its ``ERRATA``).  Tolerance: half a
unit in the last printed decimal, or for ``G* = G Phi`` the rounding of the
printed ``G`` propagated through ``Phi``.
"""

from __future__ import annotations

import json

import pytest

from fsf_opt.commands.cli import main
from fsf_opt.thesis import values as tv
from fsf_opt.thesis.reproduce import HALF_UNIT, reproduce

ROWS = reproduce()
EXACT = [r for r in ROWS if r.kind == "exact"]


@pytest.mark.parametrize("row", EXACT, ids=[r.quantity for r in EXACT])
def test_printed_value(row):
    assert row.abs_err <= row.tol + 1e-9, (row.quantity, row.thesis, row.computed)


def test_every_example1_quantity_is_covered():
    names = {r.quantity.split("[")[0].split(" (")[0] for r in EXACT}
    expected = {"Ex1 omega", "Ex1 mode shapes {w}_1, {w}_2", "Ex1 lambda_1..8",
                "Ex1 lambda_5..8^2", "Ex1 modal matrix column lambda_5",
                "Ex1 modal matrix column lambda_7", "Ex1 Phi open loop", "Ex1 G",
                "Ex1 closed-loop lambda_1..8", "Ex1 closed-loop lambda_5..8^2",
                "Ex1 closed-loop Phi", "Ex1 G*", "Ex1V phi_a", "Ex1V phi_v", "Ex1V phi_d",
                "Ex1V C*", "Ex1V K*", "Ex1V lambda_5..8^2", "Ex1V G", "Ex1V closed-loop Phi",
                "Ex1V G*", "Ex1V closed-loop lambda_1..8", "Ex1V closed-loop lambda_5..8^2",
                "Ex2 omega_1 calibrated", "Ex2 omega_2 calibrated"}
    missing = {e for e in expected if not any(n.startswith(e) for n in names)}
    assert not missing
    assert len(EXACT) >= 290


def test_tolerances_come_from_printed_digits():
    plain = [r for r in EXACT if "G*" not in r.quantity and "omega_" not in r.quantity]
    assert all(r.tol == HALF_UNIT for r in plain)
    # G* tolerance: half unit plus G's rounding through |Phi| (never looser than 5e-4 *
    # the largest column sum of |Phi| printed in the thesis, 4.8e1)
    gstar = [r for r in EXACT if "G*" in r.quantity]
    assert gstar and all(HALF_UNIT <= r.tol <= HALF_UNIT * (1 + 90) for r in gstar)


def test_reconstructed_rows_are_not_judged():
    recon = [r for r in ROWS if r.kind == "reconstructed"]
    assert recon and all(r.ok is None for r in recon)
    assert {r.quantity.split("[")[0] for r in recon} >= {"Ex2 G(9,1:8)", "Ex2 G_R(9,1:8) (Eq 185)",
                                                        "Ex2 G*_RE(9,1:8) (Eq 202)"}


def test_a_wrong_value_fails():
    row = EXACT[0]
    bad = type(row)(row.quantity, row.thesis + 3 * row.tol, row.computed, row.tol)
    assert bad.ok is False


def test_cli_reproduce_json(capsys):
    assert main(["reproduce", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert {"quantity", "thesis", "computed", "rel_err", "ok"} <= set(data[0])
    assert all(d["ok"] is not False for d in data)


def test_cli_reproduce_table(capsys):
    assert main(["reproduce"]) == 0
    out = capsys.readouterr().out
    assert "agree to the printed digits" in out and "FAIL" not in out


def test_errata_are_documented():
    assert len(tv.ERRATA) >= 3
