"""``kind = "matrices"`` with matrices and labels from files (fsf_opt.model.matrix_files)."""

from __future__ import annotations

import gzip
import importlib.util
from pathlib import Path

import numpy as np
import pytest
import scipy.io
import scipy.sparse as sp

from fsf_opt import ProblemFileError
from fsf_opt.commands.cli import main
from fsf_opt.model.problem import load_problem
from problems import PROBLEM_DIR

N = 5
M = (np.diag([2.0, 2.0, 2.0, 2.0, 1.0]) + 0.3 * (np.eye(N, k=1) + np.eye(N, k=-1))) / 6
K = 400.0 * (2 * np.eye(N) - np.eye(N, k=1) - np.eye(N, k=-1))
K[-1, -1] = 400.0
D = np.zeros((N, 2))
D[0, 0], D[N - 1, 1] = 1.0, -1.0
C = 0.01 * K + 0.1 * M
K_V = 0.05 * K

TAIL = """
[weights]
R = 1.0
[baseline]
sensors = ["w1"]
"""


def _rows(A: np.ndarray) -> str:
    return "[" + ", ".join("[" + ", ".join(repr(float(x)) for x in r) + "]" for r in A) + "]"


def _problem(tmp_path: Path, fields: dict[str, str], name: str = "p.toml") -> Path:
    """A problem file whose structure fields are the given TOML values."""
    body = "\n".join(f"{k} = {v}" for k, v in fields.items())
    path = tmp_path / name
    path.write_text(f'name = "t"\n[structure]\nkind = "matrices"\n{body}\n{TAIL}')
    return path


def _inline(tmp_path: Path, **extra: str) -> Path:
    return _problem(tmp_path, {"M": _rows(M), "K": _rows(K), "D": _rows(D), **extra}, "inline.toml")


def _same(p, q) -> None:
    for key in ("M", "K", "D", "C"):
        np.testing.assert_allclose(getattr(p.structure, key), getattr(q.structure, key),
                                   rtol=1e-14, atol=1e-14 * np.max(np.abs(K)))
    np.testing.assert_allclose(p.structure.natural_frequencies(),
                               q.structure.natural_frequencies(), rtol=1e-12)


def _write_rsa(path: Path, A: np.ndarray) -> None:
    """Harwell-Boeing RSA (lower triangle only): scipy writes RUA, we relabel the header."""
    scipy.io.hb_write(path, sp.csc_array(np.tril(A)))
    lines = path.read_text().splitlines(keepends=True)
    assert lines[2].startswith("RUA")
    lines[2] = "RSA" + lines[2][3:]
    path.write_text("".join(lines))


def _write(tmp_path: Path, fmt: str) -> dict[str, str]:
    """Write M, K, D in format ``fmt``; return the TOML values that reference them."""
    if fmt == "mtx-symmetric":
        for key, A in (("M", M), ("K", K)):
            scipy.io.mmwrite(tmp_path / f"{key}.mtx", sp.coo_array(A), symmetry="symmetric")
        scipy.io.mmwrite(tmp_path / "D.mtx", D)
        return {"M": '"M.mtx"', "K": '"K.mtx"', "D": '"D.mtx"'}
    if fmt == "mm-general-gz":
        with open(tmp_path / "M.mm", "wb") as f:     # a path would get ".mtx" appended
            scipy.io.mmwrite(f, sp.coo_array(M), symmetry="general")
        with gzip.open(tmp_path / "K.mtx.gz", "wb") as f:
            scipy.io.mmwrite(f, sp.coo_array(K))
        scipy.io.mmwrite(tmp_path / "D.mtx", sp.coo_array(D))
        return {"M": '"M.mm"', "K": '{file = "K.mtx.gz"}', "D": '"D.mtx"'}
    if fmt == "hb":
        scipy.io.hb_write(tmp_path / "M.rua", sp.csc_array(M))
        _write_rsa(tmp_path / "K.rsa", K)
        scipy.io.hb_write(tmp_path / "D.rb", sp.csc_array(D))
        return {"M": '"M.rua"', "K": '"K.rsa"', "D": '"D.rb"'}
    if fmt == "mat":
        scipy.io.savemat(tmp_path / "model.mat", {"Mg": M, "Kg": sp.csc_array(K), "D": D})
        return {"M": '{file = "model.mat", variable = "Mg"}',
                "K": '{file = "model.mat", variable = "Kg"}', "D": '"model.mat"'}
    if fmt == "npz":
        np.savez(tmp_path / "model.npz", M=M, K=K, D=D)
        sp.save_npz(tmp_path / "K_sparse.npz", sp.csr_array(K))
        return {"M": '"model.npz"', "K": '"K_sparse.npz"', "D": '"model.npz"'}
    assert fmt == "npy"
    sub = tmp_path / "mats"
    sub.mkdir()
    for key, A in (("M", M), ("K", K), ("D", D[:, 0])):     # D as a vector: one actuator
        np.save(sub / f"{key}.npy", A)
    return {"M": '"mats/M.npy"', "K": '"mats/K.npy"', "D": '"mats/D.npy"'}


@pytest.mark.parametrize("fmt", ["mtx-symmetric", "mm-general-gz", "hb", "mat", "npz", "npy"])
def test_round_trip_matches_inline(tmp_path, fmt):
    files = _write(tmp_path, fmt)
    p = load_problem(str(_problem(tmp_path, files)))
    d = D[:, :1] if fmt == "npy" else D
    q = load_problem(str(_problem(tmp_path, {"M": _rows(M), "K": _rows(K), "D": _rows(d)},
                                  "inline.toml")))
    _same(p, q)
    assert p.structure.M.shape == (N, N) and p.structure.D.shape == d.shape


def test_symmetric_storage_is_one_triangle_and_expanded(tmp_path):
    scipy.io.mmwrite(tmp_path / "K.mtx", sp.coo_array(K), symmetry="symmetric")
    text = (tmp_path / "K.mtx").read_text().splitlines()
    assert "symmetric" in text[0]
    entries = [ln for ln in text[1:] if not ln.startswith("%")][1:]
    assert len(entries) == np.count_nonzero(np.tril(K))          # one triangle on disk
    _write_rsa(tmp_path / "K.rsa", K)
    from fsf_opt.model.matrix_files import read_matrix

    for name in ("K.mtx", "K.rsa"):
        A, where = read_matrix(name, "K", tmp_path)
        assert sp.issparse(A) and where == name                    # sparse until the boundary
        np.testing.assert_array_equal(A.toarray(), K)


def test_damping_viscoelastic_and_labels_from_files(tmp_path):
    np.savez(tmp_path / "m.npz", M=M, K=K, D=D, C=C, K_V=K_V)
    (tmp_path / "labels.txt").write_text("# DOFs\n" + "\n".join(f"n{i}" for i in range(N)) + "\n")
    fields = {"M": '"m.npz"', "K": '"m.npz"', "D": '"m.npz"', "C": '"m.npz"',
              "K_V": '"m.npz"', "b": '"1/2"', "dof_labels": '{file = "labels.txt"}',
              "actuator_labels": '"act{i}"'}
    path = _problem(tmp_path, fields)
    path.write_text(path.read_text().replace('"w1"', '"n0"'))
    p = load_problem(str(path))
    q = load_problem(str(_inline(tmp_path, C=_rows(C), K_V=_rows(K_V), b='"1/2"')))
    _same(p, q)
    np.testing.assert_allclose(p.structure.K_V, q.structure.K_V)
    assert p.structure.dof_labels == tuple(f"n{i}" for i in range(N))
    assert p.structure.actuator_labels == ("act1", "act2")


def test_label_pattern_with_inline_matrices(tmp_path):
    p = load_problem(str(_inline(tmp_path, dof_labels='"w{i}"')))
    assert p.structure.dof_labels == tuple(f"w{i + 1}" for i in range(N))


def _bad(tmp_path: Path, case: str) -> tuple[dict[str, str], str]:
    """Fields of a broken problem and the message it must give."""
    np.save(tmp_path / "M.npy", M)
    np.save(tmp_path / "K.npy", K)
    np.save(tmp_path / "D.npy", D)
    ok = {"M": '"M.npy"', "K": '"K.npy"', "D": '"D.npy"'}

    def save(key: str, A: np.ndarray) -> dict[str, str]:
        np.save(tmp_path / f"bad_{key}.npy", A)
        return {**ok, key: f'"bad_{key}.npy"'}

    if case == "missing":
        return {**ok, "K": '"nowhere/K.mtx"'}, r"`structure.K`: file 'nowhere/K.mtx' not found"
    if case == "extension":
        (tmp_path / "M.txt").write_text("1 0\n0 1\n")
        return {**ok, "M": '"M.txt"'}, r"`structure.M`: unknown file type 'M.txt'; fix: use"
    if case == "corrupt-mtx":
        (tmp_path / "K.mtx").write_text("%%MatrixMarket matrix coordinate real general\n5 5 3\n")
        return {**ok, "K": '"K.mtx"'}, r"`structure.K` \(K.mtx\): not a valid Matrix Market"
    if case == "corrupt-mat":
        (tmp_path / "m.mat").write_bytes(b"not a mat file" * 20)
        return {**ok, "M": '"m.mat"'}, r"`structure.M` \(m.mat\): not a valid MATLAB"
    if case == "corrupt-hb":
        (tmp_path / "m.rua").write_text("title\n1 2 3\n")
        return {**ok, "M": '"m.rua"'}, r"`structure.M` \(m.rua\): not a valid Harwell-Boeing"
    if case == "rsa-both-triangles":
        scipy.io.hb_write(tmp_path / "K.hb", sp.csc_array(K))
        text = (tmp_path / "K.hb").read_text().splitlines(keepends=True)
        (tmp_path / "K.hb").write_text("".join(text[:2] + ["RSA" + text[2][3:]] + text[3:]))
        return {**ok, "K": '"K.hb"'}, r"`structure.K` \(K.hb\): .*one triangle only"
    if case == "non-square":
        return save("M", np.eye(N, N + 1)), r"`structure.M` \(bad_M.npy\) must be square"
    if case == "K-size":
        return save("K", np.eye(N + 1)), r"`structure.K` \(bad_K.npy\) must be 5x5 like `M`"
    if case == "D-rows":
        return save("D", D.T), r"`structure.D` \(bad_D.npy\) must have one row per DOF.*transpose"
    if case == "nan":
        A = K.copy()
        A[1, 2] = np.nan
        return save("K", A), r"`structure.K` \(bad_K.npy\) has the non-finite entry nan at row 2"
    if case == "inf":
        A = M.copy()
        A[0, 0] = np.inf
        return save("M", A), r"`structure.M` \(bad_M.npy\) has the non-finite entry inf"
    if case == "asymmetric-M":
        A = M.copy()
        A[0, 1] += 0.01
        return save("M", A), r"`structure.M` \(bad_M.npy\) must be symmetric"
    if case == "asymmetric-K":
        A = K.copy()
        A[3, 2] += 1.0
        return save("K", A), r"`structure.K` \(bad_K.npy\) must be symmetric"
    if case == "indefinite-M":
        return save("M", M - 0.3 * np.eye(N)), r"`structure.M` \(bad_M.npy\) must be positive " \
            "definite; 2 of its 5 eigenvalues are <= 0"
    if case == "mat-variable":
        scipy.io.savemat(tmp_path / "m.mat", {"Mg": M, "Kg": K})
        return ({**ok, "M": '{file = "m.mat", variable = "Mx"}'},
                r"`structure.M` \(m.mat\): unknown variable 'Mx' in the .mat file \(it holds: "
                r"Mg, Kg\)")
    if case == "mat-default-variable":
        scipy.io.savemat(tmp_path / "m.mat", {"Mg": M, "Kg": K})
        return {**ok, "K": '"m.mat"'}, r"`structure.K` \(m.mat\): unknown variable 'K'"
    if case == "variable-on-npy":
        return {**ok, "M": '{file = "M.npy", variable = "M"}'}, r"`variable` applies to .mat"
    if case == "bad-table":
        return {**ok, "M": '{path = "M.npy"}'}, r"`structure.M` must be a matrix, a path or"
    if case == "labels-count":
        (tmp_path / "l.txt").write_text("a\nb\n")
        return ({**ok, "dof_labels": '{file = "l.txt"}'},
                r"`structure.dof_labels` \(l.txt\) has 2 labels but the model has 5 DOFs")
    if case == "labels-missing":
        return {**ok, "dof_labels": '"labels.txt"'}, r"`structure.dof_labels`: file 'labels.txt'"
    assert case == "calibrate"
    return {**ok, "K": '"calibrate"'}, r"`structure.K` = \"calibrate\""


BAD = ["missing", "extension", "corrupt-mtx", "corrupt-mat", "corrupt-hb", "rsa-both-triangles",
       "non-square", "K-size", "D-rows", "nan", "inf", "asymmetric-M", "asymmetric-K",
       "indefinite-M", "mat-variable", "mat-default-variable", "variable-on-npy", "bad-table",
       "labels-count", "labels-missing", "calibrate"]


@pytest.mark.parametrize("case", BAD)
def test_bad_files(tmp_path, capsys, case):
    fields, match = _bad(tmp_path, case)
    path = _problem(tmp_path, fields)
    with pytest.raises(ProblemFileError, match=match) as info:
        load_problem(str(path))
    assert str(info.value).startswith("p.toml: ") and "\n" not in str(info.value)
    assert main(["design", str(path), "--method", "lqr", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and err.startswith("fsf-opt: error:")


def test_permission_denied(tmp_path, monkeypatch):
    from fsf_opt.model import matrix_files

    np.save(tmp_path / "M.npy", M)
    path = _problem(tmp_path, {"M": '"M.npy"', "K": _rows(K), "D": _rows(D)})

    def deny(p, var, explicit):
        raise PermissionError(13, "Permission denied", str(p))

    monkeypatch.setitem(matrix_files._READERS, "npy", deny)
    with pytest.raises(ProblemFileError, match=r"`structure.M` \(M.npy\): permission denied"):
        load_problem(str(path))


@pytest.fixture(scope="module")
def frame():
    return load_problem("frame")


def test_shipped_frame(frame):
    s = frame.structure
    assert s.n_dof == 2040 and s.n_inputs == 2
    assert np.array_equal(s.M, s.M.T) and np.array_equal(s.K, s.K.T)
    np.linalg.cholesky(s.M)                                    # positive definite
    assert s.dof_labels[:3] == ("C1.0.1_x", "C1.0.1_y", "C1.0.1_rz")
    assert set(frame.candidates) <= set(s.dof_labels) and len(frame.candidates) < 10
    assert frame.damping_ratio == 0.01 and np.any(s.C)
    assert "symmetric" in (PROBLEM_DIR / "frame" / "M.mtx").read_text()[:60]


def test_frame_files_match_generator():
    spec = importlib.util.spec_from_file_location(
        "make_frame", Path(__file__).resolve().parents[1] / "scripts" / "make_frame.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    model = mod.build(10, 4, 8, 3.5, 6.0)
    for key in ("M", "K", "D"):
        shipped = sp.csr_array(scipy.io.mmread(PROBLEM_DIR / "frame" / f"{key}.mtx"))
        assert abs(shipped - model[key]).max() <= 1e-14 * abs(model[key]).max()
    labels = (PROBLEM_DIR / "frame" / "dof_labels.txt").read_text().split()
    assert labels == model["dof_labels"]


@pytest.mark.parametrize("A, count", [
    (M, 0),
    (M - 0.3 * np.eye(N), 2),
    (np.array([[0.0, 1.0], [1.0, 0.0]]), 1),                 # zero diagonal: dense fallback
    (np.array([[1.0, 1.0], [1.0, 1.0]]), 1),                 # singular
    (sp.csr_array(K), 0),
])
def test_inertia_count(A, count):
    from fsf_opt.model.matrix_files import count_nonpositive_eigenvalues

    assert count_nonpositive_eigenvalues(A) == count
