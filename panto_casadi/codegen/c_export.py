"""Export of the identified PRM and of the PAM: generated C, ``.casadi`` files, a shared library.

Public C contract (also written into the generated headers, see ``PRM_CONTRACT``)::

    prm_ode(x, u, p)     -> xdot          eq. (12), dry friction as -F_c sign(y1')
    prm_step(x, u, p, h) -> x_next        one time step of length h, stick handled exactly
    prm_linear(p)        -> A, B          friction-free x' = A x + B u + c, c = [0, 0, -g, -g]
    prm_transition(p, h) -> Phi, Gamma    prm_step's parameter-dependent part, once per (p, h)
    prm_advance(x, u, Phi, Gamma, F_c, h) -> x_next   prm_step with that part precomputed
    pam_ode(x, u)        -> xdot          eq. (7), the config's PAM built in
    pam_coeffs(alpha1)   -> J_alpha, h_alpha, k_y, h_y, D_alpha, T_g      eqs. (5), (6)

    PRM: x = [y1, y2, y1', y2'] [m, m, m/s, m/s], u = [F_ext, F_y] [N],
         p = [m_a, K_c, D_c, F_c, m_b, K_d, D_d] [kg, m/N, N s/m, N, kg, m/N, N s/m], h [s]
    PAM: x = [alpha1, y, alpha1', y'] [rad, m, rad/s, m/s], u = [T_ext, F_y] [N m, N]

``prm_step`` is the project's one discrete PRM, :func:`panto_casadi.simulation.prm_step.prm_step`:
the scheme that the identification fitted and that ``simulate_prm`` runs (Gauss-Legendre for the
smooth part, the Coulomb friction of the step solved in closed form), so the exported model is
the identified one step for step.

The builders below return CasADi Functions and plain text; only ``export_all`` touches the
file system.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import casadi as ca

from .. import G, fileio
from ..compiled import compiler as find_compiler
from ..compiled import shared_library
from ..errors import InputError
from ..models.pam import PAM
from ..models.prm import PARAM_NAMES, PRMParams, prm_linear, prm_ode
from ..models.steady import PAMSetup
from ..simulation.pam_forces import generalized_forces
from ..simulation.prm_step import prm_advance, prm_step, prm_transition

#: Default step of the exported predictor [s]: a 1 kHz controller loop.
DEFAULT_H = 1e-3
#: Longest default step the export accepts [s]: the longest at which the exported scheme
#: (Gauss-Legendre transition and the closed-form Coulomb clip) is checked against the same
#: scheme in exact rational arithmetic (tests/test_prm_step_exact.py, h up to 2 s: already
#: 15 periods of the DSA150's 7.8 Hz panhead mode and 0.6 of its 0.3 Hz frame mode). Beyond
#: it nothing vouches for the numbers, and no controller loop samples that slowly (--step 1e9
#: was exported without a word).
MAX_H = 2.0


def check_step(h: float, key: str = "--step") -> None:
    """Refuse a step ``h`` [s] that is not finite and > 0, or longer than MAX_H (InputError
    naming ``key``)."""
    if not (h > 0 and math.isfinite(h)):
        raise InputError(f"{key}: must be a finite step > 0 s, got {h}")
    if h > MAX_H:
        raise InputError(f"{key}: {h:g} s is longer than {MAX_H:g} s, the longest step the "
                         "exported scheme is checked at (a step in ms instead of s?)")

#: The generated C must also pass this strict set beside compiled.SO_FLAGS (-O2 -fPIC -shared).
STRICT_FLAGS = ("-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-Wno-unused-parameter")

PRM_CONTRACT = """\
/*
 * Pantograph Reference Model (PRM, two-mass model, eq. 12), generated C.
 *
 *   prm_ode(x, u, p)     -> xdot    eq. (12); dry friction -F_c*sign(y1') (sign(0) = 0)
 *   prm_step(x, u, p, h) -> x_next  one step of length h, for a real-time loop
 *   prm_linear(p)        -> A, B    friction-free x' = A x + B u + c, c = [0, 0, -g, -g],
 *                                   g = {g} m/s^2; A 4x4, B 4x2, column-major
 *   prm_transition(p, h) -> Phi, Gamma                 Phi 4x4, Gamma 4x3: once per (p, h)
 *   prm_advance(x, u, Phi, Gamma, F_c, h) -> x_next    the same step as prm_step, with the
 *                                   transition precomputed: the fast path of a controller
 *                                   loop whose parameters and step do not change
 *
 *   x = [y1, y2, y1', y2']                 [m, m, m/s, m/s]  y1: frame mass m_a, y2: panhead m_b,
 *                                                            both vertical, positive upwards
 *   u = [F_ext, F_y]                       [N]  F_ext raises m_a, F_y (contact) pushes m_b down
 *   p = [m_a, K_c, D_c, F_c, m_b, K_d, D_d] [kg, m/N, N s/m, N, kg, m/N, N s/m]
 *                                          compliances K_c, K_d in m/N, as in the paper
 *   h                                      [s]
 *
 * prm_step: the model the identification fitted. Springs, dampers, gravity and the inputs u
 * (held over the step) by 2-stage Gauss-Legendre collocation, x_free = Phi(p,h) x + Gamma(p,h)
 * [u; 1] (no numerical damping, fourth order in phase); Coulomb friction F_c on m_a as a force
 * f held over the step, whose law is imposed on the step-mean velocity w = (y1_next - y1)/h:
 * w = a + c f with c > 0, so f = clip(-a/c, -F_c, F_c) in closed form: {n_ops} operations
 * every call ({n_advance} in prm_advance; selects, no iteration, no
 * data-dependent loop), no allocation. A stuck step (|a| <= c F_c: friction can hold m_a)
 * leaves y1 exactly unchanged; a slipping one carries the full -F_c sign(w). First order in
 * the timing of stick/slip events. The state x is all a caller keeps.
 *
 * Calling convention (CasADi generated code): every function f has
 *   int f(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
 * arg[i] points to input i, res[j] to output j (dense, column-major; a NULL res[j] skips that
 * output). iw and w are work arrays of at least the sizes reported by
 *   int f_work(casadi_int* sz_arg, casadi_int* sz_res, casadi_int* sz_iw, casadi_int* sz_w);
 * and arg/res must have at least sz_arg/sz_res entries. Sufficient sizes (the Functions'
 * sz_*, never below what f_work reports) of this export:
{sizes}
 * f returns 0 on success; pass mem = 0. casadi_real is double, casadi_int is long long int.
 * The functions are reentrant and thread-safe when each thread has its own work arrays.
 */
"""

PAM_CONTRACT = """\
/*
 * Pantograph Articulated Model (PAM, eqs. 5-7) of "{model}", generated C; the config's masses,
 * geometry, springs and dampers are built in.
 *
 *   pam_ode(x, u)      -> xdot     eq. (7) with dry joint friction -mu(alpha1)*sign(rate)
 *                                  (sign(0) = 0: for simulation with sticking use a stepper)
 *   pam_coeffs(alpha1) -> J_alpha [kg m^2], h_alpha [kg m^2], k_y [kg m], h_y [kg m],
 *                         D_alpha [N m s/rad], T_g [N m]     the coefficients of eq. (6), the
 *                                                            gravity torque of eq. (5)
 *
 *   x = [alpha1, y, alpha1', y']   [rad, m, rad/s, m/s]  lower-arm angle; panhead displacement
 *                                                        on its springs
 *   u = [T_ext, F_y]               [N m, N]  raising torque on the lower arm, contact force
 *
 * Calling convention as in prm.h: int f(const casadi_real** arg, casadi_real** res,
 * casadi_int* iw, casadi_real* w, int mem), work sizes from f_work(). Sizes of this export:
{sizes}
 */
"""


# --------------------------------------------------------------------------------------------
# Building the Functions (no file system here)


def _dense(f: ca.Function) -> ca.Function:
    """f with every output dense: the C contract promises plain column-major arrays, while a
    Jacobian such as prm_linear's A keeps only its structural nonzeros."""
    ins = f.sx_in()
    if not all(i.sparsity().is_dense() for i in ins):
        raise ValueError(f"{f.name()}: inputs must be dense")
    outs = [ca.densify(o) for o in f.call(ins)]
    return ca.Function(f.name(), ins, outs, f.name_in(), f.name_out())


def build_prm_functions() -> list[ca.Function]:
    """The PRM Functions of the public contract, in header order, dense outputs."""
    return [_dense(f) for f in (prm_ode(), prm_step(), prm_linear(), prm_transition(),
                                prm_advance())]


def build_pam_functions(pam: PAM) -> list[ca.Function]:
    """``pam_ode(x, u)`` and ``pam_coeffs(alpha1)`` of the model, its parameters built in.

    For a controller the raising torque T_ext is an input, u[0], in place of the config's law
    (:func:`panto_casadi.simulation.pam_forces.generalized_forces`); the contact force is u[1].
    """
    u = ca.SX.sym("u", 2)
    F = ca.substitute(generalized_forces(pam, T_ext=u[0]), pam.F_y, u[1])
    friction = -pam.mu * ca.sign(pam.qd)
    qdd = ca.solve(pam.M, F + friction)
    x = ca.vertcat(pam.q, pam.qd)
    ode = ca.Function("pam_ode", [x, u], [ca.vertcat(pam.qd, qdd)], ["x", "u"], ["xdot"])

    a = ca.SX.sym("alpha1")
    names = ["J_alpha", "h_alpha", "k_y", "h_y", "D_alpha", "T_g"]
    values = {**pam.coefficients(alpha1=a), **pam.torques(alpha1=a, F_y=0)}
    coeffs = [values[n] for n in names]
    return [_dense(ode), _dense(ca.Function("pam_coeffs", [a], coeffs, ["alpha1"], names))]


def params_header(prm: PRMParams, h: float = DEFAULT_H) -> str:
    """Text of prm_params.h: the identified values in the public order and the default step."""
    vals = prm.as_vector()
    body = ",\n".join(f"    {v!r:<24}  /* {n} */" for n, v in zip(PARAM_NAMES, vals))
    return (
        "/* Identified PRM parameters, p = [m_a, K_c, D_c, F_c, m_b, K_d, D_d]\n"
        " * [kg, m/N, N s/m, N, kg, m/N, N s/m], and the default step PRM_H [s]. */\n"
        "#ifndef PRM_PARAMS_H\n#define PRM_PARAMS_H\n\n"
        f"static const double PRM_P[{len(vals)}] = {{\n{body}\n}};\n\n"
        f"static const double PRM_H = {h!r};\n\n"
        "#endif /* PRM_PARAMS_H */\n"
    )


_SIZE_KEYS = ("arg", "res", "iw", "w")


def _work_sizes(f: ca.Function) -> dict[str, int]:
    """Work sizes of ``f`` from the Function itself. They bound what the generated ``f_work``
    reports (the generated code keeps SX intermediates in local variables and often needs no w
    at all, while sz_w() is the virtual machine's need), so arrays of these sizes always do."""
    return {"arg": f.sz_arg(), "res": f.sz_res(), "iw": f.sz_iw(), "w": f.sz_w()}


def _size_lines(sizes: dict[str, dict[str, int]]) -> str:
    return "\n".join(f" *   {n:<11} " + ", ".join(f"sz_{k} {s[k]}" for k in _SIZE_KEYS)
                     for n, s in sizes.items())


def _size_macros(sizes: dict[str, dict[str, int]]) -> str:
    """Compile-time work sizes, for stack-allocated arrays in controller code."""
    out = ["", "/* Work sizes as compile-time constants: the *_work results, at least 1 "
           "(ISO C has no zero-length arrays). */"]
    for n, s in sizes.items():
        out += [f"#define {n.upper()}_SZ_{k.upper()} {max(1, s[k])}" for k in _SIZE_KEYS]
    return "\n".join(out) + "\n"


def _generate(name: str, funcs: list[ca.Function], contract: str,
              **fmt) -> dict[str, str]:
    """Generated C of funcs as {file name: text}, the contract (formatted with fmt and the work
    sizes) and size macros prepended to the header."""
    cg = ca.CodeGenerator(name, {"with_header": True, "casadi_real": "double"})
    for f in funcs:
        cg.add(f)
    with tempfile.TemporaryDirectory() as d:
        cg.generate(d + os.sep)
        c_text = Path(d, f"{name}.c").read_text()
        h_text = Path(d, f"{name}.h").read_text()
    sizes = {f.name(): _work_sizes(f) for f in funcs}
    guard = f"{name.upper()}_GENERATED_H"
    h_text = (contract.format(sizes=_size_lines(sizes), **fmt)
              + f"#ifndef {guard}\n#define {guard}\n" + _size_macros(sizes) + "\n"
              + h_text + f"\n#endif /* {guard} */\n")
    return {f"{name}.c": c_text, f"{name}.h": h_text}


def generated_sources(prm_funcs: list[ca.Function], pam_funcs: list[ca.Function] | None,
                      pam_name: str = "") -> dict[str, str]:
    """All C sources of an export as {file name: text}."""
    files = _generate("prm", prm_funcs, PRM_CONTRACT, g=G,
                      n_ops=prm_funcs[1].n_instructions(),
                      n_advance=prm_funcs[4].n_instructions())
    if pam_funcs:
        files.update(_generate("pam", pam_funcs, PAM_CONTRACT, model=pam_name))
    return files


# --------------------------------------------------------------------------------------------
# Writing (the only part that touches the file system)


class Exported(list):
    """The written paths (a list), plus ``notes``: what was left out and why."""

    def __init__(self, paths=(), notes=()):
        super().__init__(paths)
        self.notes: list[str] = list(notes)


def export_all(setup: PAMSetup | None, prm: PRMParams, out: Path, name: str = "",
               log: Callable[[str], None] = lambda m: None, h: float = DEFAULT_H) -> Exported:
    """Write the export of ``prm`` (and of the built PAM ``setup``, when given) into ``out``.

    Writes out/c/prm.c, prm.h, prm_params.h, [pam.c, pam.h], out/<function>.casadi and, when a
    C compiler is found, out/libpanto_models.so (:func:`panto_casadi.compiled.shared_library`).
    ``name``: the pantograph's, in pam.h. Returns the written paths; no PAM (a measured
    reference) or a missing compiler is not an error: it is reported through ``log`` and in the
    result's ``notes``.
    """
    out = Path(out)
    cdir = out / "c"
    cdir.mkdir(parents=True, exist_ok=True)
    prm_funcs = build_prm_functions()
    pam_funcs = build_pam_functions(setup.model) if setup is not None else None
    written = Exported()
    if pam_funcs is None:
        written.notes.append("config has no 'pam' section (measured reference): exported the "
                             "PRM only")
        log(written.notes[-1])
    sources = generated_sources(prm_funcs, pam_funcs, name)
    sources["prm_params.h"] = params_header(prm, h)
    for fname, text in sources.items():
        fileio.write_text(cdir / fname, text)
        written.append(cdir / fname)
    for f in prm_funcs + (pam_funcs or []):
        path = out / f"{f.name()}.casadi"
        with fileio.replacing(path) as tmp:
            f.save(str(tmp))
        written.append(path)
    log(f"generated the C sources (c/) and {len(prm_funcs) + len(pam_funcs or [])} .casadi files")

    compiler = find_compiler()
    if compiler is None:
        written.notes.append(
            "no C compiler (gcc/cc) found: libpanto_models.so not built; compile "
            f"{cdir}/*.c yourself, e.g. cc -O2 -fPIC -shared *.c -o libpanto_models.so -lm")
        log(written.notes[-1])
    else:
        so = out / "libpanto_models.so"
        c_files = [cdir / n for n in sources if n.endswith(".c")]
        shared_library(c_files, so)
        written.append(so)
        log(f"compiled {so.name} with {compiler}")
    return written
