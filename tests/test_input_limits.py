"""Limits on what a problem file may declare, checked before anything large is allocated.

Every case runs ``fsf-opt design FILE --out DIR`` in-process and must give one line
``fsf-opt: error: ...`` naming the field (and the file), exit status 2, no traceback,
and no output folder.  The limits are :mod:`fsf_opt.model.limits` and
:data:`fsf_opt._validate.MAX_BAND_DECADES` and its band edges.
"""

from __future__ import annotations

import os
import struct
import zipfile
from pathlib import Path

import numpy as np
import pytest
import scipy.io
import scipy.sparse as sp

from fsf_opt import InputError
from fsf_opt._validate import MAX_BAND_DECADES, MAX_BAND_EDGE, MIN_BAND_EDGE, check_band
from fsf_opt.commands.cli import main
from fsf_opt.model.limits import MAX_DOFS, MAX_ENTRY, MAX_LABEL_LENGTH
from fsf_opt.model.structure import Structure
from problems import shipped_problems

TAIL = """
[weights]
R = 1.0
[baseline]
sensors = ["w1"]
"""
EYE = "[[1.0, 0.0], [0.0, 1.0]]"
INLINE = {"M": EYE, "K": "[[2.0, -1.0], [-1.0, 2.0]]", "D": "[[1.0], [0.0]]"}
MM = "%%MatrixMarket matrix coordinate real general\n"


def _problem(tmp_path: Path, fields: dict[str, str], tail: str = TAIL) -> Path:
    body = "\n".join(f"{k} = {v}" for k, v in fields.items())
    path = tmp_path / "p.toml"
    path.write_text(f'name = "t"\n[structure]\nkind = "matrices"\n{body}\n{tail}')
    return path


def _refused(tmp_path: Path, capsys, problem: Path | str, *needles: str,
             extra: tuple[str, ...] = ()) -> str:
    """Run the design; assert exit 2, one line naming every needle, nothing written."""
    out = tmp_path / "out"
    assert main(["design", str(problem), "--method", "lqr", "--out", str(out), "--quiet",
                 *extra]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 1, err
    assert err.startswith("fsf-opt: error:"), err
    for needle in needles:
        assert needle in err, (needle, err)
    assert not out.exists()
    return err


def _mtx(tmp_path: Path, name: str, text: str) -> str:
    (tmp_path / name).write_text(text)
    return f'"{name}"'


# -- entries -----------------------------------------------------------------------------

@pytest.mark.parametrize("key", ["K", "M"])
def test_matrix_market_entry_of_1e308_is_refused(tmp_path, capsys, key):
    big = _mtx(tmp_path, "big.mtx", MM + "2 2 2\n1 1 1e308\n2 2 1e308\n")
    _refused(tmp_path, capsys, _problem(tmp_path, {**INLINE, key: big}),
             f"`structure.{key}` (big.mtx)", "1e+308", "row 1, column 1", "MAX_ENTRY")


def test_inline_entries_of_1e308_without_damping_are_refused(tmp_path, capsys):
    fields = {**INLINE, "K": "[[1e308, -1e308], [-1e308, 1e308]]"}
    _refused(tmp_path, capsys, _problem(tmp_path, fields), "`structure.K`", "MAX_ENTRY")


def test_entry_limit_keeps_products_finite():
    """The documented reason for MAX_ENTRY: ``MAX_DOFS`` products of two entries."""
    assert np.isfinite(MAX_DOFS * MAX_ENTRY * MAX_ENTRY)
    with pytest.raises(InputError, match="`D` has the entry 1e\\+200"):
        Structure(M=np.eye(2), K=np.eye(2), D=[[1e200], [0.0]])
    Structure(M=MAX_ENTRY * np.eye(2), K=np.eye(2), D=[[1.0], [0.0]])  # the limit itself


# -- declared sizes ----------------------------------------------------------------------

@pytest.mark.parametrize("size", [10**6, 10**9])
def test_declared_size_far_beyond_the_entries_is_refused_from_the_header(tmp_path, capsys,
                                                                         size):
    m = _mtx(tmp_path, "M.mtx", MM + f"{size} {size} 3\n1 1 1\n2 2 1\n3 3 1\n")
    k = _mtx(tmp_path, "K.mtx", MM + f"{size} {size} 3\n1 1 1\n2 2 1\n3 3 1\n")
    _refused(tmp_path, capsys, _problem(tmp_path, {**INLINE, "M": m, "K": k}),
             "`structure.M` (M.mtx)", f"{size} x {size}", str(MAX_DOFS), "MAX_DOFS")


def test_size_that_disagrees_with_M_is_refused_before_the_entries_are_read(tmp_path, capsys):
    k = _mtx(tmp_path, "K.mtx", MM + "3 3 2\n1 1 1\nthese entries are never read\n")
    _refused(tmp_path, capsys, _problem(tmp_path, {**INLINE, "K": k}),
             "`structure.K` (K.mtx)", "must be 2x2 like `M`", "(3, 3)")


def _npy_header_only(path: Path, shape: tuple[int, ...]) -> None:
    with open(path, "wb") as f:
        np.lib.format.write_array_header_1_0(
            f, {"descr": "<f8", "fortran_order": False, "shape": shape})


@pytest.mark.parametrize("fmt", ["npy", "npz", "hb", "npz-sparse", "mat"])
def test_other_formats_are_sized_from_their_headers(tmp_path, capsys, fmt):
    n = 10**6
    if fmt == "npy":
        _npy_header_only(tmp_path / "M.npy", (n, n))            # 8 TB declared, no data
        name = "M.npy"
    elif fmt == "npz":
        _npy_header_only(tmp_path / "M.npy", (n, n))
        with zipfile.ZipFile(tmp_path / "M.npz", "w") as z:
            z.write(tmp_path / "M.npy", "M.npy")
        name = "M.npz"
    elif fmt == "npz-sparse":
        sp.save_npz(tmp_path / "M.npz", sp.csr_array(sp.eye_array(2)))
        with zipfile.ZipFile(tmp_path / "M.npz") as z:
            members = {k: z.read(k) for k in z.namelist()}
        with zipfile.ZipFile(tmp_path / "M.npz", "w") as z:
            for k, v in members.items():
                if k == "shape.npy":
                    with z.open(k, "w") as f:
                        np.lib.format.write_array(f, np.array([n, n]))
                else:
                    z.writestr(k, v)
        name = "M.npz"
    elif fmt == "mat":                                          # patch the dims element
        scipy.io.savemat(tmp_path / "M.mat", {"M": np.eye(2)})
        raw = (tmp_path / "M.mat").read_bytes()
        dims = struct.pack("<iiii", 5, 8, 2, 2)                # miINT32, 8 bytes, 2 x 2
        assert raw.count(dims) == 1
        (tmp_path / "M.mat").write_bytes(raw.replace(dims, struct.pack("<iiii", 5, 8, n, n)))
        name = "M.mat"
    else:
        scipy.io.hb_write(tmp_path / "M.rua", sp.csc_array(np.eye(2)))
        lines = (tmp_path / "M.rua").read_text().splitlines(keepends=True)
        lines[2] = lines[2][:3] + f"{n:>25d}{n:>14d}{2:>14d}{0:>14d}\n"
        (tmp_path / "M.rua").write_text("".join(lines))
        name = "M.rua"
    _refused(tmp_path, capsys, _problem(tmp_path, {**INLINE, "M": f'"{name}"'}),
             f"`structure.M` ({name})", f"{n} x {n}", "MAX_DOFS")


@pytest.mark.parametrize("name", ["M.mtx", "M.mtx.gz", "M.rua"])
def test_text_matrix_longer_than_its_header_declares_is_refused(tmp_path, capsys, name):
    """4 GiB after a 2 x 2 header (a sparse file, or 64 MiB behind 1 MB of gzip): the
    reader stops at MAX_BYTES_PER_ENTRY per declared entry instead of reading it all."""
    if name == "M.rua":
        scipy.io.hb_write(tmp_path / name, sp.csc_array(np.eye(2)))
        head = (tmp_path / name).read_bytes()
    else:
        head = (MM + "2 2 2\n1 1 1\n2 2 1\n").encode()
    if name.endswith(".gz"):
        import gzip

        with gzip.open(tmp_path / name, "wb") as f:
            f.write(head)
            f.write(b"\n" * 64 * 2**20)
    else:
        with open(tmp_path / name, "wb") as f:
            f.write(head)
            f.truncate(4 * 2**30)
    _refused(tmp_path, capsys, _problem(tmp_path, {**INLINE, "M": f'"{name}"'}),
             f"`structure.M` ({name})", "bytes")


def test_beam_chain_and_truth_sizes_are_bounded(tmp_path, capsys):
    beam = shipped_problems()["abe_beam"].read_text().replace("elements = 10",
                                                             "elements = 100000000", 1)
    (tmp_path / "beam.toml").write_text(beam)
    _refused(tmp_path, capsys, tmp_path / "beam.toml", "`structure.elements` = 100000000",
             "MAX_DOFS")
    chain = shipped_problems()["chain_robust"].read_text().replace("count = 3",
                                                                   "count = 10000000000")
    (tmp_path / "chain.toml").write_text(chain)
    _refused(tmp_path, capsys, tmp_path / "chain.toml", "`structure.count`", "MAX_DOFS")
    real = shipped_problems()["abe_beam_realistic"].read_text()
    assert "truth = {elements = 40}" in real
    (tmp_path / "truth.toml").write_text(real.replace("truth = {elements = 40}",
                                                      "truth = {elements = 1000000000}"))
    _refused(tmp_path, capsys, tmp_path / "truth.toml", "`uncertainty.truth.elements`",
             str(MAX_DOFS // 2 - 1), "MAX_DOFS")


def test_uncertainty_box_size_is_bounded(tmp_path, capsys):
    chain = shipped_problems()["chain_robust"].read_text()
    chain = chain.replace("count = 3", "count = 500").replace(
        "springs = [1.0, 1.0, 1.0, 0.0]", "springs = 1.0").replace(
        "masses = 0.3 ", "masses = {each = 0.3} ")
    assert "masses = {each = 0.3}" in chain
    (tmp_path / "chain.toml").write_text(chain)
    _refused(tmp_path, capsys, tmp_path / "chain.toml", "[uncertainty]", "500-DOF",
             "MAX_BOX_ENTRIES")


# -- pattern files and duplicates --------------------------------------------------------

@pytest.mark.parametrize("name", ["M.mtx", "M.rua"])
def test_pattern_files_are_refused(tmp_path, capsys, name):
    if name == "M.mtx":
        _mtx(tmp_path, name, "%%MatrixMarket matrix coordinate pattern general\n"
             "2 2 2\n1 1\n2 2\n")
    else:
        scipy.io.hb_write(tmp_path / name, sp.csc_array(np.eye(2)))
        lines = (tmp_path / name).read_text().splitlines(keepends=True)
        (tmp_path / name).write_text("".join(lines[:2] + ["PUA" + lines[2][3:]] + lines[3:]))
    _refused(tmp_path, capsys, _problem(tmp_path, {**INLINE, "M": f'"{name}"'}),
             f"`structure.M` ({name})", "`pattern`")


@pytest.mark.parametrize("header, entries, where", [
    ("general", "1 1 0.5\n2 2 1\n1 1 0.5\n", "(row 1, column 1)"),
    ("symmetric", "1 1 1\n2 1 0.1\n1 2 0.1\n2 2 1\n", "column 2)"),   # both triangles
    ("hb", "", "(row 1, column 1)"),
])
def test_duplicate_coordinate_entries_are_refused(tmp_path, capsys, header, entries, where):
    if header == "hb":
        A = sp.csc_matrix(([0.5, 0.5, 1.0], [0, 0, 1], [0, 2, 3]), shape=(2, 2))
        scipy.io.hb_write(tmp_path / "M.rua", A)                 # keeps both (1, 1) entries
        m = '"M.rua"'
    else:
        m = _mtx(tmp_path, "M.mtx", f"%%MatrixMarket matrix coordinate real {header}\n"
                 f"2 2 {entries.count(chr(10))}\n{entries}")
    _refused(tmp_path, capsys, _problem(tmp_path, {**INLINE, "M": m}),
             f"`structure.M` ({m.strip(chr(34))})", "given twice", where)


# -- labels ------------------------------------------------------------------------------

@pytest.mark.parametrize("pattern, needle", [
    ('"{i:>999999999}"', "wider than"),
    ('"{i:.999999999f}"', "wider than"),
    ('"{i:{i}}"', "bad pattern"),
    ('"{i[0]}"', "bad pattern"),
    ('"{i.real}"', "bad pattern"),
    (f'"{{i}}{"x" * 300}"', "characters"),
])
def test_label_patterns_that_make_huge_labels_are_refused(tmp_path, capsys, pattern, needle):
    _refused(tmp_path, capsys, _problem(tmp_path, {**INLINE, "dof_labels": pattern}),
             "`structure.dof_labels`", needle)


def test_a_bounded_pattern_still_works(tmp_path):
    from fsf_opt.model.problem import load_problem

    p = load_problem(str(_problem(tmp_path, {**INLINE, "dof_labels": '"w{i:<3d}"'},
                                  TAIL.replace('"w1"', '"w1  "'))))
    assert p.structure.dof_labels == ("w1  ", "w2  ")


def test_sparse_4_gib_label_file_is_refused_by_its_size(tmp_path, capsys):
    with open(tmp_path / "labels.txt", "wb") as f:
        f.truncate(4 * 2**30)                       # a sparse file: no disk space used
    _refused(tmp_path, capsys, _problem(tmp_path, {**INLINE, "dof_labels": '"labels.txt"'}),
             "`structure.dof_labels` (labels.txt)", "4294967296 bytes")


@pytest.mark.parametrize("where", ["list", "file"])
def test_overlong_labels_are_refused(tmp_path, capsys, where):
    long = "x" * (MAX_LABEL_LENGTH + 1)
    if where == "file":
        (tmp_path / "l.txt").write_text(f"a\n{long}\n")
        value = '"l.txt"'
    else:
        value = f'["a", "{long}"]'
    _refused(tmp_path, capsys, _problem(tmp_path, {**INLINE, "dof_labels": value}),
             "`structure.dof_labels`", "label 2 has 201 characters", "MAX_LABEL_LENGTH")


def test_label_count_must_match_the_dofs(tmp_path, capsys):
    (tmp_path / "l.txt").write_text("a\n" * 4_000)
    _refused(tmp_path, capsys, _problem(tmp_path, {**INLINE, "dof_labels": '"l.txt"'}),
             "`structure.dof_labels` (l.txt) has 4000 labels but the model has 2 DOFs")


# -- the Oustaloup band ------------------------------------------------------------------

def test_design_band_option_is_bounded(tmp_path, capsys):
    _refused(tmp_path, capsys, "two_dof", "`--band`", "1e-300", extra=("--band", "1e-300,1e300"))
    _refused(tmp_path, capsys, "two_dof", "`--band`", "decades", extra=("--band", "1e-6,1e9"))


@pytest.mark.parametrize("band, needle", [
    ("[1e-300, 1e300]", "must lie within"),
    ("[1e-6, 1e9]", "spans 15 decades"),
    ("[1, 1e400]", "realisation.band"),                     # inf in TOML
])
def test_problem_file_band_is_bounded(tmp_path, capsys, band, needle):
    text = shipped_problems()["two_dof"].read_text()
    assert "band = [0.1, 100.0]" in text
    (tmp_path / "b.toml").write_text(text.replace("band = [0.1, 100.0]", f"band = {band}"))
    _refused(tmp_path, capsys, tmp_path / "b.toml", "`realisation.band`", needle)


def test_auto_band_of_a_model_beyond_the_band_edges_is_refused(tmp_path, capsys):
    fields = {**INLINE, "K": "[[2e40, -1e40], [-1e40, 2e40]]"}
    path = _problem(tmp_path, fields, TAIL + '[realisation]\nband = "auto"\n')
    _refused(tmp_path, capsys, path, '`realisation.band = "auto"`', "must lie within")


def test_check_band_accepts_bands_up_to_the_limits():
    assert check_band([MIN_BAND_EDGE, 1e5], "b") == (1e-6, 1e5)
    assert check_band([0.1, MAX_BAND_EDGE], "b") == (0.1, 1e10)
    assert MAX_BAND_DECADES == 12
    for bad in ([1, True], "ab", [1], [2, 1], [0, 1]):
        with pytest.raises(InputError, match="`b`"):
            check_band(bad, "b")


# -- files that are not regular, oversized or nested too deeply --------------------------

@pytest.mark.parametrize("field", ["M", "dof_labels", "problem", "truth"])
@pytest.mark.parametrize("kind", ["fifo", "dev-zero"])
def test_non_regular_files_are_refused(tmp_path, capsys, field, kind):
    if kind == "fifo":
        os.mkfifo(tmp_path / "special")
        special = str(tmp_path / "special")
    else:
        special = "/dev/zero"
    if field == "problem":
        _refused(tmp_path, capsys, special, "not a regular file")
        return
    if field == "truth":
        text = shipped_problems()["abe_beam_realistic"].read_text().replace(
            "truth = {elements = 40}", f'truth = {{file = "{special}"}}')
        (tmp_path / "t.toml").write_text(text)
        from fsf_opt.model.problem import load_problem
        from fsf_opt.model.truth import truth_problem

        with pytest.raises(InputError, match="`uncertainty.truth.file`.*not a regular file"):
            truth_problem(load_problem(str(tmp_path / "t.toml")))
        return
    _refused(tmp_path, capsys, _problem(tmp_path, {**INLINE, field: f'"{special}"'}),
             f"`structure.{field}`", "not a regular file")


def test_oversized_problem_file_is_refused_unread(tmp_path, capsys):
    with open(tmp_path / "big.toml", "wb") as f:
        f.truncate(17 * 2**20)
    _refused(tmp_path, capsys, tmp_path / "big.toml", "big.toml", "bytes")


def test_deeply_nested_toml_is_one_line(tmp_path, capsys):
    (tmp_path / "deep.toml").write_text("a = " + "[" * 100_000 + "]" * 100_000 + "\n")
    _refused(tmp_path, capsys, tmp_path / "deep.toml", "deep.toml", "nested too deeply")


# -- physical values that overflow in use ------------------------------------------------

@pytest.mark.parametrize("name, old, new, needles", [
    ("abe_beam", "length = 70.75", "length = 1e-200", ("`structure.length`", "MAX_ENTRY")),
    ("abe_beam", "rho = 2.591e-4", "rho = 1e308", ("`structure.rho`", "MAX_ENTRY")),
    ("abe_beam", "targets = [12.355, 147.24]", "targets = [1e300, 1e301]",
     ("`calibration.targets`", "1e+10")),
    ("two_dof", "R = 100.0 ", "R = 1e-308 ", ("`weights.R`", "1e-150")),
    ("two_dof", "R = 100.0 ", "R = 1e308 ", ("`weights.R`", "1e+150")),
    ("two_dof", 'Q = "blkdiag(K, M)"', "Q = [[1e308, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], "
     "[0, 0, 0, 1]]", ("`weights.Q`", "MAX_ENTRY")),
    ("chain_robust", "masses = 1.0", "masses = 1e-308", ("`weights.damping_ratio`",
                                                        "modes of the structure")),
])
def test_values_that_overflow_in_use_are_refused(tmp_path, capsys, name, old, new, needles):
    text = shipped_problems()[name].read_text()
    assert old in text
    (tmp_path / "v.toml").write_text(text.replace(old, new, 1))
    _refused(tmp_path, capsys, tmp_path / "v.toml", "v.toml", *needles)
