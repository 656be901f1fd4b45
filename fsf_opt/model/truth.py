"""Truth models: the same structure modelled more finely (``[uncertainty] truth``).

A design is made on the problem's model; the *truth model* is a better model of the
same structure on which its loops are certified too:

* ``truth = {elements = 40}`` (beams): the same beam with the element count multiplied
  by ``k = 40 / elements``.  DOF labels map by position: node ``i`` of the coarse mesh
  is node ``(i - 1) k + 1`` of the fine one (``y5 -> y17`` for ``k = 4``), for
  ``y``, ``th``, actuators, sensor candidates and baseline sensors alike.  Fields the
  coarse model calibrated keep their calibrated values (taken from the nominal
  calibration, not re-calibrated), so the truth model differs only by discretisation.
  The ``[uncertainty]`` box (without ``truth``) carries over.
* ``truth = {file = "other.toml", labels = {y5 = "y17", ...}}``: another problem file
  (relative to this one); design DOFs not in ``labels`` keep their label, which must
  then exist in the truth model.
"""

from __future__ import annotations

import copy
import dataclasses
import re
from pathlib import Path

from fsf_opt._errors import FsfError, ProblemFileError
from fsf_opt.model.problem import CALIBRATE, Problem, load_problem, problem_from_dict

_NODE = re.compile(r"^(y|th)(\d+)$")


def _fine_label(label: str, k: int) -> str:
    m = _NODE.match(str(label))
    if not m:
        raise ProblemFileError(f"`uncertainty.truth`: label {label!r} is not a beam node "
                               "label (y<i> or th<i>)")
    return f"{m.group(1)}{(int(m.group(2)) - 1) * k + 1}"


def truth_problem(problem: Problem) -> tuple[Problem, dict[str, str]]:
    """The truth model of ``problem`` and the map of its DOF labels (coarse -> truth).

    The truth model keeps ``problem``'s realisation (Oustaloup band, sections, roll-off):
    the controller is the same, only the structure differs.

    Raises
    ------
    ProblemFileError
        No truth model declared, or labels that do not map (``uncertainty.truth...``).
    """
    unc = problem.uncertainty
    spec = None if unc is None else unc.truth
    if spec is None:
        raise ProblemFileError(f"problem {problem.name!r} declares no `uncertainty.truth`")
    if "elements" in spec:
        truth, labels = _refined(problem, spec["factor"])
    else:
        truth, labels = _from_file(problem, unc, spec)
    return dataclasses.replace(truth, band=problem.band, sections=problem.sections,
                               rolloff=problem.rolloff), labels


def _from_file(problem: Problem, unc, spec: dict) -> tuple[Problem, dict[str, str]]:
    base = Path(unc.path).parent if unc.path else Path.cwd()
    try:
        truth = load_problem(str(base / spec["file"]))
    except FsfError as exc:
        raise ProblemFileError(f"`uncertainty.truth.file`: {exc}") from None
    labels = {lab: spec["labels"].get(lab, lab) for lab in problem.structure.dof_labels}
    labels.update(spec["labels"])
    return truth, labels


def _refined(problem: Problem, k: int) -> tuple[Problem, dict[str, str]]:
    data = copy.deepcopy(problem.uncertainty.source)
    ssec = data["structure"]
    cal = problem.calibration
    for name, val in zip(cal.names if cal else (), cal.parameters if cal else (), strict=True):
        if ssec.get(name) == CALIBRATE:
            ssec[name] = float(val)
    data.pop("calibration", None)
    ssec["elements"] = int(ssec["elements"]) * k
    fmt = lambda labels: [_fine_label(v, k) for v in labels]  # noqa: E731
    if "actuators" in ssec:
        ssec["actuators"] = fmt(ssec["actuators"])
    for sec, key in (("sensors", "candidates"), ("baseline", "sensors"),
                     ("baseline", "reduced_sensors")):
        if isinstance(data.get(sec, {}).get(key), list):
            data[sec][key] = fmt(data[sec][key])
    x0 = data.get("weights", {}).get("X0")
    if isinstance(x0, dict) and isinstance(x0.get("impulse"), list):
        x0["impulse"] = fmt(x0["impulse"])
    data.get("uncertainty", {}).pop("truth", None)
    name = f"{problem.name}-truth{ssec['elements']}"
    data["name"] = name
    truth = problem_from_dict(data, name=name, path=problem.path)
    labels = {lab: _fine_label(lab, k) for lab in problem.structure.dof_labels}
    return truth, labels


def truth_design(design, labels: dict[str, str], truth: Problem):
    """``design`` with its channel DOFs renamed to the truth model's labels.

    Raises
    ------
    ProblemFileError
        A channel DOF has no label in the truth model (``uncertainty.truth.labels``).
    """
    chans = []
    for c in design.channels:
        fine = labels.get(c.dof, c.dof)
        if fine not in truth.structure.dof_labels:
            raise ProblemFileError(f"`uncertainty.truth.labels`: design DOF {c.dof!r} maps to "
                                   f"{fine!r}, which the truth model does not have")
        chans.append((fine, c.order))
    if truth.structure.n_inputs != design.gain.shape[0]:
        raise ProblemFileError(f"`uncertainty.truth`: the truth model has "
                               f"{truth.structure.n_inputs} actuators, the design "
                               f"{design.gain.shape[0]}")
    return design.with_(channels=tuple(chans))
