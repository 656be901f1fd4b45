"""CasADi callbacks of the output-feedback NLP, all made by one factory.

IPOPT sees the index ``f(z)`` and the constraint hook ``g(z)`` as black-box
``casadi.Callback`` functions of the scaled free gain entries ``z``, each with an exact
Jacobian supplied by a second callback (the adjoint-Lyapunov gradient,
:mod:`fsf_opt.realised.performance`).  Andersson et al., *CasADi*, Math. Program.
Comput. 11, 2019, Sec. 5 (external functions).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np


def dense_callback(name: str, in_shapes: Sequence[tuple[int, int]], out_shape: tuple[int, int],
                   evaluate: Callable[[np.ndarray], np.ndarray], *,
                   jacobian: Callable[[np.ndarray], np.ndarray] | None = None,
                   opts: dict | None = None):
    """A ``casadi.Callback`` with dense inputs/one dense output, ``evaluate(x0)`` of the
    first input; with ``jacobian`` also an exact Jacobian (``out_size x in_size``)."""
    import casadi as ca

    n_out, n_in = out_shape[0] * out_shape[1], in_shapes[0][0] * in_shapes[0][1]

    class _Dense(ca.Callback):
        def __init__(self):
            ca.Callback.__init__(self)
            self.construct(name, dict(opts or {}))

        def get_n_in(self):
            return len(in_shapes)

        def get_n_out(self):
            return 1

        def get_sparsity_in(self, i):
            return ca.Sparsity.dense(*in_shapes[i])

        def get_sparsity_out(self, i):
            return ca.Sparsity.dense(*out_shape)

        def eval(self, arg):
            return [evaluate(np.asarray(arg[0]).ravel())]

        def has_jacobian(self):
            return jacobian is not None

        def get_jacobian(self, jac_name, inames, onames, jac_opts):
            # inputs of the Jacobian: (x, nominal output); keep a reference: CasADi does not
            self._jac = dense_callback(jac_name, [(n_in, 1), (n_out, 1)], (n_out, n_in),
                                       jacobian, opts=jac_opts)
            return self._jac

    return _Dense()


def objective_callback(problem):
    """``f(z)`` of an :class:`~fsf_opt.optimise._nlp_problem.NlpProblem` with its gradient."""
    nv = problem.rows.size

    def gradient(z):
        g = problem.evaluate(z)[1]
        if g is None:  # IPOPT only asks for gradients at accepted (finite) points
            g = np.full(nv, np.nan)
        return g.reshape(1, nv)

    return dense_callback("fsf_J", [(nv, 1)], (1, 1), lambda z: problem.value(z)[0],
                          jacobian=gradient)


def constraint_callback(problem):
    """The constraint hook ``g(z)`` of an NLP problem with its exact Jacobian."""
    nv, nc = problem.rows.size, int(problem.constraint.size)
    return dense_callback("fsf_g", [(nv, 1)], (nc, 1), lambda z: problem.constraints(z)[0],
                          jacobian=lambda z: problem.constraints(z)[1])


def iteration_callback(nv: int, nc: int, on_iteration: Callable[[np.ndarray], None]):
    """IPOPT's per-iteration callback: ``on_iteration(z)`` at every accepted iterate; it
    asks IPOPT to stop (``User_Requested_Stop``) once a SIGINT arrived."""
    import casadi as ca

    from fsf_opt._interrupt import requested

    class _Iteration(ca.Callback):
        def __init__(self):
            ca.Callback.__init__(self)
            self.construct("fsf_iter", {})

        def get_n_in(self):
            return ca.nlpsol_n_out()

        def get_n_out(self):
            return 1

        def get_name_in(self, i):
            return ca.nlpsol_out(i)

        def get_name_out(self, i):
            return "ret"

        def get_sparsity_in(self, i):
            rows = {"f": 1, "x": nv, "lam_x": nv, "g": nc, "lam_g": nc}
            return ca.Sparsity.dense(rows.get(ca.nlpsol_out(i), 0), 1)

        def eval(self, arg):
            if requested():
                return [1]
            on_iteration(np.asarray(arg[0]).ravel())
            return [0]

    return _Iteration()


def build_solver(problem, ipopt_opts: dict, on_iteration: Callable) -> tuple:
    """IPOPT solver over ``z`` with the objective (and constraint) callbacks; returns the
    solver and the callbacks, which must outlive it."""
    import casadi as ca

    nv = problem.rows.size
    nc = 0 if problem.constraint is None else int(problem.constraint.size)
    objective = objective_callback(problem)
    iteration = iteration_callback(nv, nc, on_iteration)
    z = ca.MX.sym("z", nv)
    nlp = {"x": z, "f": objective(z)}
    keep = [objective, iteration]
    if nc:
        con = constraint_callback(problem)
        nlp["g"] = con(z)
        keep.append(con)
    solver = ca.nlpsol("fsf_sof", "ipopt", nlp,
                       {"ipopt": ipopt_opts, "print_time": False, "show_eval_warnings": False,
                        "iteration_callback": iteration, "error_on_fail": False})
    return solver, tuple(keep)
