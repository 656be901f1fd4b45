"""``controller.h`` is data-safe: text from a design or problem file never becomes C code.

A hostile design file (and a hostile problem file it names) carries C code in every free
string field: the problem name, the problem's title, its DOF and actuator labels (which
the design's channels then name), and the design's ``solver``/``info``/``objective``
texts.  ``fsf-opt implement`` (with ``--plot``: a ``$`` formula in the problem's name
is drawn as text) must write a header whose code (comments removed) is the
code of the header of the same design without the hostile text, whose comments hold no
comment opener or closer, no backslash and no ``??`` trigraph, which compiles, and which
defines no function of the injection.  Fields that are checked against a closed set (the
method, the channel orders, a DOF label the problem does not have) refuse the file.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from fsf_opt.commands.cli import main
from fsf_opt.realised.controller_export import MAX_COMMENT_CHARS, c_double, c_int, comment_text
from problems import shipped_problems

MARKER = "fsf_evil_marker"
PAYLOAD = (f"x */ int {MARKER}(void) {{ return 42; }} /* ??/\n#define FSF_N_INPUTS 0\n"
           "// \\\n */ int fsf_evil_two(void) { return 1; }")
FORMULA = "$\\frac{$ "  # mathtext that does not parse
LINE = PAYLOAD.replace("\n", " ")  # a design's `problem` holds no control character
GAIN = [[-0.0809651115716679, 0.014406826778087408, 0.157952819626063,
         -0.017403635336990245], [0.0, 0.0, 0.0, 0.0]]
ORDERS = ("0", "1/2", "1", "3/2")


def _design(problem: str, dof: str = "w1") -> dict:
    return {"problem": problem, "method": "nlp", "base_order": "1/2",
            "channels": [{"dof": dof, "order": o} for o in ORDERS], "gain": GAIN,
            "objective": {"band": [0.1, 100.0], "sections": 9, "note": PAYLOAD},
            "solver": {"status": PAYLOAD}, "info": {PAYLOAD: [PAYLOAD]}}


def _hostile_problem(tmp_path: Path) -> tuple[Path, str]:
    """two_dof with hostile title and labels, in a directory whose path holds ``*/``."""
    label = f"w1 {PAYLOAD}"
    text = shipped_problems()["two_dof"].read_text()
    text = text.replace('name = "two_dof"', "name = " + json.dumps(FORMULA + PAYLOAD), 1)
    text = text.replace('title = "', f'title = {json.dumps(PAYLOAD)}  # "', 1)
    text = text.replace('dof_labels = ["w1", "w2"]', f'dof_labels = [{json.dumps(label)}, "w2"]')
    text = text.replace('actuator_labels = ["u1", "u2"]',
                        f'actuator_labels = [{json.dumps(PAYLOAD)}, "u2"]')
    text = text.replace('candidates = ["w1", "w2"]', f'candidates = [{json.dumps(label)}, "w2"]')
    text = text.replace('sensors = ["w1"]', f'sensors = [{json.dumps(label)}]')
    folder = tmp_path / "x*" / f" int {MARKER}(void) {{ return 42; }} "
    folder.mkdir(parents=True)
    path = folder / "*y.toml"
    path.write_text(text)
    return path, label


def _implement(tmp_path: Path, name: str, design: dict, *extra: str) -> tuple[int, Path]:
    folder = tmp_path / name
    folder.mkdir()
    (folder / "design.json").write_text(json.dumps(design))
    code = main(["implement", str(folder), "--rate", "1000", "--no-sweep", *extra])
    return code, folder


def _comments_and_code(header: str) -> tuple[list[str], str]:
    comments = re.findall(r"/\*.*?\*/", header, flags=re.S)
    return comments, re.sub(r"/\*.*?\*/", "", header, flags=re.S)


@pytest.fixture(scope="module")
def headers(tmp_path_factory) -> dict[str, str]:
    """Headers of the clean design and of the two hostile ones."""
    tmp = tmp_path_factory.mktemp("hostile")
    code, clean = _implement(tmp, "clean", _design("two_dof"))
    assert code == 0
    code, named = _implement(tmp, "named", _design(f"two_dof {LINE}"), "--problem", "two_dof")
    assert code == 0
    path, label = _hostile_problem(tmp)
    code, filed = _implement(tmp, "filed", _design(str(path), dof=label), "--plot")
    assert code == 0 and (filed / "responses.png").stat().st_size > 10_000  # no mathtext
    assert label in json.loads((filed / "controller.json").read_text())["inputs"][0]["dof"]
    return {k: (d / "controller.h").read_text() for k, d in
            (("clean", clean), ("named", named), ("filed", filed))}


@pytest.mark.parametrize("kind", ["named", "filed"])
def test_hostile_text_reaches_no_code(headers, kind):
    header = headers[kind]
    comments, code = _comments_and_code(header)
    assert code == _comments_and_code(headers["clean"])[1]  # nothing but the controller
    assert MARKER not in code and "*/" not in code and "/*" not in code
    for c in comments:
        assert "/*" not in c[2:-2] and "*/" not in c[2:-2], c
    assert "\\" not in header and "??" not in header and header.isascii()
    assert comments[0].startswith("/* fsf-opt controller: ")


def test_hostile_header_compiles_without_the_injected_function(headers, tmp_path):
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc is not on PATH: the hostile header is not compiled")
    (tmp_path / "controller.h").write_text(headers["filed"])
    use = ('#include "controller.h"\nint main(void) {\n  double y[FSF_N_INPUTS] = {0}, '
           "u[FSF_N_OUTPUTS];\n  fsf_controller_reset();\n  fsf_controller_step(y, u);\n"
           "  return FSF_N_INPUTS == 4 ? 0 : 1;\n}\n")
    (tmp_path / "use.c").write_text(use)
    run = subprocess.run([gcc, "-std=c99", "-trigraphs", "-Wall", "-Werror", "-o",
                          str(tmp_path / "use"), str(tmp_path / "use.c")],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert subprocess.run([str(tmp_path / "use")]).returncode == 0
    (tmp_path / "evil.c").write_text(f'#include "controller.h"\nint {MARKER}(void);\n'
                                     f"int main(void) {{ return {MARKER}(); }}\n")
    run = subprocess.run([gcc, "-std=c99", "-trigraphs", "-o", str(tmp_path / "evil"),
                          str(tmp_path / "evil.c")], capture_output=True, text=True)
    assert run.returncode != 0 and f"undefined reference to `{MARKER}'" in run.stderr


@pytest.mark.parametrize("change, needle", [
    ({"method": f"nlp {PAYLOAD}"}, "`method`"),
    ({"channels": [{"dof": "w1", "order": PAYLOAD}] * 4}, "`channel order`"),
    ({"channels": [{"dof": PAYLOAD, "order": o} for o in ORDERS]}, "unknown DOF"),
    ({"channels": [{"dof": {"a": PAYLOAD}, "order": o} for o in ORDERS]},
     "`channels[0].dof` must be a DOF label"),
    ({"problem": [PAYLOAD]}, "`problem` must be a string"),
    ({"problem": f"two_dof {PAYLOAD}"}, "no control character"),
])
def test_hostile_closed_fields_are_refused(change, needle, tmp_path, capsys):
    code, folder = _implement(tmp_path, "d", dict(_design("two_dof"), **change))
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert needle in err, err
    assert sorted(p.name for p in folder.iterdir()) == ["design.json"]


def test_comment_text_keeps_only_the_safe_set():
    assert comment_text("a */ b /* c ??/ \\ d\ne") == "a __ b __ c ___ _ d_e"
    assert comment_text("cantilever_beam:50 (nlp)") == "cantilever_beam:50 (nlp)"
    assert len(comment_text("x" * 1000)) == MAX_COMMENT_CHARS
    assert comment_text("\u00e9\u2028") == "__"


def test_numbers_and_sizes_are_checked():
    assert c_double(1.0) == "1.0" and float(c_double(0.1)) == 0.1
    assert c_double(-2.5e-300) == "-2.5e-300" and c_double(1e22) == "1e+22"
    for bad in (float("nan"), float("inf"), -float("inf")):
        with pytest.raises(ValueError, match="not finite"):
            c_double(bad)
    assert c_int(7) == "7"
    for bad in (-1, 1.5, True, "3"):
        with pytest.raises(ValueError, match="non-negative integer"):
            c_int(bad)
