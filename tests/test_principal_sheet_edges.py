"""Overdamped closed-loop modes in the thesis transform (principal sheet edges).

A real negative physical pole ``s = -r^m`` is the conjugate pair ``r e^{+-i pi/m}`` of the
expanded system, on the two edges of the principal sheet.  A half-open sheet kept only the
upper one, and the thesis transform of ``chain_robust`` (its LQR closed loop has two real
poles, ``s = -1.177`` and ``-9.69``) failed with "not in conjugate pairs".
"""

from __future__ import annotations

import numpy as np
import pytest

from fsf_opt.commands.cli import main
from fsf_opt.fractional.modal import on_principal_sheet, principal_modes


@pytest.mark.parametrize("m", [2, 3, 4])
def test_edge_pair_is_one_mode(m):
    r = 1.7
    edge = r * np.exp(1j * np.pi / m)                    # s = edge^m = -r^m
    inner = 0.9 * np.exp(0.3j * np.pi / m)
    lam = np.array([edge, np.conj(edge), inner, np.conj(inner)])
    blocks = [np.array([[z.real, -z.imag], [z.imag, z.real]]) for z in (edge, inner)]
    A = np.block([[blocks[0], np.zeros((2, 2))], [np.zeros((2, 2)), blocks[1]]])
    assert on_principal_sheet(lam, m).all()
    assert not on_principal_sheet(np.array([r * np.exp(1.001j * np.pi / m)]), m).any()
    modes = principal_modes(A, m)
    assert modes.n_modes == 2
    s = modes.lam ** m
    assert np.allclose(sorted(np.abs(s)), sorted([0.9 ** m] * 2 + [r ** m] * 2))
    np.testing.assert_allclose(modes.lam[1::2], np.conj(modes.lam[0::2]))


def test_chain_robust_transform_design_runs(tmp_path, capsys):
    """The thesis transform on chain_robust now gives a design (its loops are unstable:
    the spillover the thesis never checked), not an internal error."""
    out = tmp_path / "t"
    assert main(["design", "chain_robust", "--method", "transform", "--out", str(out),
                 "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "ideal loop: unstable" in text and (out / "design.json").exists()


def test_retained_modes_must_match_the_transform_channels(tmp_path, capsys):
    from problems import PROBLEM_DIR

    text = (PROBLEM_DIR / "chain_robust.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("retained_modes = 2", "retained_modes = 3"))
    code = main(["design", str(bad), "--method", "transform", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert code == 2 and "`baseline.retained_modes`" in err and err.count("\n") == 1
    assert "retained_modes = 2" in err and not (tmp_path / "x").exists()
