"""SIGINT and SIGTERM at any moment: one line, exit 130 / 143, no traceback, nothing written
(an earlier result in the output folder stays as it was).

The subprocess runs under ``python -X importtime``, whose log on stderr says how far it
got (a module is logged when its import finishes), so every signal is sent at a known
point rather than after a guessed delay; the log lines are dropped before the checks.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from fsf_opt import _interrupt

ROOT = Path(__file__).resolve().parents[1]
STOPS = {signal.SIGINT: (130, "fsf-opt: interrupted; nothing was written"),
         signal.SIGTERM: (143, "fsf-opt: terminated; nothing was written")}

OLD = '{"earlier": "result"}\n'

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")


def _logged(line: str) -> str:
    """The module an import-log line names ("" for other lines)."""
    return line.rsplit("|", 1)[-1].strip() if line.startswith("import time:") else ""


def _stop_after(marker: str, sig: signal.Signals, tmp_path: Path, *argv: str) -> list[str]:
    """Start ``fsf-opt design two_dof ARGV``, send ``sig`` once stderr shows ``marker`` (a
    module imported, or the start of a progress line); return the lines of stderr that
    are not the import log."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = tmp_path / "out"
    out.mkdir()
    (out / "design.json").write_text(OLD)
    proc = subprocess.Popen([sys.executable, "-X", "importtime", "-m", "fsf_opt", "design",
                             "two_dof", "--out", str(out), *argv], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines, seen = [], False
    try:
        for line in proc.stderr:
            lines.append(line)
            if _logged(line) == marker or line.startswith(marker):
                seen = True
                proc.send_signal(sig)
                break
        _, rest = proc.communicate(timeout=60)
    finally:
        proc.kill()
    log = "".join(lines)[-2000:]
    assert seen, log
    assert proc.returncode == STOPS[sig][0], log + rest
    # the earlier result untouched, and no temporary file left beside it
    assert [p.name for p in out.iterdir()] == ["design.json"]
    assert (out / "design.json").read_text() == OLD
    return [ln for ln in (*lines, *rest.splitlines(keepends=True))
            if not ln.startswith("import time:")]


@pytest.mark.parametrize("sig", list(STOPS))
@pytest.mark.parametrize("module", [
    "fsf_opt.commands.cli",        # the CLI module: before main() installs its handlers
    "fsf_opt.commands.implement",  # while build_parser imports
    "numpy",                       # in the command's imports
])
def test_a_signal_during_the_start_is_a_clean_stop(sig, module, tmp_path):
    assert _stop_after(module, sig, tmp_path, "--quiet") == [STOPS[sig][1] + "\n"]


@pytest.mark.parametrize("marker, sig", [
    ("casadi", signal.SIGINT),   # imported to build the first IPOPT solver
    ("casadi", signal.SIGTERM),
    ("nlp integer-only:", signal.SIGINT),  # printed by IPOPT's iteration callback
    ("certificates of the ideal and realised loops", signal.SIGTERM),  # SDP, Lyapunov
])
def test_a_signal_inside_the_nlp_is_a_clean_stop(sig, marker, tmp_path):
    lines = _stop_after(marker, sig, tmp_path, "--method", "nlp")
    assert lines[-1] == STOPS[sig][1] + "\n" and not any("Traceback" in ln for ln in lines)


def test_a_signal_while_casadi_builds_a_solver_stops_instead_of_failing_the_solve():
    """CasADi wraps an exception raised in a Python callback during construction in a
    ``RuntimeError``; inside :func:`inside_solver` the signal only sets the flag, and
    leaving it raises the interrupt."""
    ca = pytest.importorskip("casadi")

    class Square(ca.Callback):
        def __init__(self):
            ca.Callback.__init__(self)
            self.construct("square", {})

        def get_n_in(self):
            return 1

        def get_n_out(self):
            return 1

        def get_sparsity_out(self, i):
            os.kill(os.getpid(), signal.SIGINT)  # delivered while CasADi constructs
            return ca.Sparsity.dense(1, 1)

        def eval(self, arg):
            return [arg[0] ** 2]

    try:
        with _interrupt.stop_handlers():
            with pytest.raises(RuntimeError, match="KeyboardInterrupt"):
                Square()  # outside inside_solver: CasADi's RuntimeError
            _interrupt._state["requested"] = False
            with pytest.raises(KeyboardInterrupt), _interrupt.inside_solver():
                Square()
    finally:
        _interrupt._state["requested"] = False


def test_the_runner_builds_its_solver_inside_the_solver_guard(monkeypatch):
    from fsf_opt.optimise import _nlp_runner

    def build(problem, opts, on_iteration):
        os.kill(os.getpid(), signal.SIGTERM)
        raise RuntimeError("Error calling CallbackInternal::init: KeyboardInterrupt")

    class Problem:
        mu, constraint = 0.0, None

        def value(self, z):
            return 1.0, 1.0

        def feasible(self, z):
            return True

    monkeypatch.setattr(_nlp_runner, "build_solver", build)
    runner = _nlp_runner.IpoptRunner({"tol": 1e-6, "acceptable_tol": 1e-4}, None, 0)
    try:
        with _interrupt.stop_handlers(), pytest.raises(_interrupt.Terminated):
            runner.solve(Problem(), [0.0])
    finally:
        _interrupt._state["requested"] = False


def test_an_error_provoked_by_a_signal_is_reported_as_the_stop(monkeypatch, capsys):
    import fsf_opt.commands.cli as cli

    def command(args):
        _interrupt._state["requested"] = True
        _interrupt._state["signum"] = signal.SIGTERM
        raise RuntimeError("a solve that the signal broke")

    monkeypatch.setattr(cli, "_cmd_problems", command)
    try:
        assert cli.main(["problems"]) == 143
    finally:
        _interrupt._state["requested"] = False
    assert capsys.readouterr().err == STOPS[signal.SIGTERM][1] + "\n"


def test_the_handlers_are_restored_after_a_command(capsys):
    from fsf_opt.commands.cli import main

    before = {s: signal.getsignal(s) for s in STOPS}
    assert main(["--version"]) == 0
    assert {s: signal.getsignal(s) for s in STOPS} == before
    assert not _interrupt.requested()
