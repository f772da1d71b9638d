"""Export of the identified PRM and of the PAM: generated C, ``.casadi`` files, a shared library.

Public C contract (also written into the generated headers, see ``PRM_CONTRACT``)::

    prm_ode(x, u, p)     -> xdot          eq. (12), dry friction as -F_c sign(y1')
    prm_step(x, u, p, h) -> x_next        one time step of length h, stick handled exactly
    prm_linear(p)        -> A, B          friction-free x' = A x + B u + c, c = [0, 0, -g, -g]
    pam_ode(x, u)        -> xdot          eq. (7), the config's PAM built in
    pam_coeffs(alpha1)   -> J_alpha, h_alpha, k_y, h_y, D_alpha, T_g      eqs. (5), (6)

    PRM: x = [y1, y2, y1', y2'] [m, m, m/s, m/s], u = [F_ext, F_y] [N],
         p = [m_a, K_c, D_c, F_c, m_b, K_d, D_d] [kg, m/N, N s/m, N, kg, m/N, N s/m], h [s]
    PAM: x = [alpha1, y, alpha1', y'] [rad, m, rad/s, m/s], u = [T_ext, F_y] [N m, N]

``prm_step`` is the midpoint/Moreau scheme of :mod:`panto_casadi.friction` (its module docstring
is the full description). The PRM is linear with friction on one coordinate, so the step's
complementarity problem is solved in closed form (``_exact_step``) instead of by that module's
fixed interior-point iterations: the same discrete equations, 114 operations instead of 1548,
~25 ns instead of ~700 ns per C call (``benchmarks/bench_prm_step_c.py --tradeoff``: 8 or
fewer iterations lose accuracy, and even 2 iterations take ~120-140 ns). The interior-point
variant stays available as ``build_prm_step("interior")`` and the tests compare the two.

The builders below return CasADi Functions and plain text; only ``export_all`` and ``main``
touch the file system.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path

import casadi as ca

from . import G, fileio
from .compiled import compiler as find_compiler
from .config import PAMConfig
from .errors import InputError
from .friction import build_step
from .prm import PARAM_NAMES, PRMParams, prm_linear, prm_mechanics, prm_ode

#: Default step of the exported predictor [s]: a 1 kHz controller loop.
DEFAULT_H = 1e-3

#: How prm_step solves its per-step friction law: "exact" (closed form) or "interior"
#: (friction.build_step's fixed Newton iterations). Chosen by ``benchmarks/bench_prm_step_c.py
#: --tradeoff``: see the README's export section for the measurements.
STEP_METHOD = "exact"

#: Options of friction.build_step for method "interior".
STEP_OPTIONS = {"n_iter": 14}

_TINY = 1e-300  # guards -a/c when F_c = 0 (then c = 0 and phi does not matter)

#: Compiler flags of the shared library; the generated C must also pass the strict set below.
SO_FLAGS = ("-O2", "-fPIC", "-shared")
STRICT_FLAGS = ("-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-Wno-unused-parameter")

PRM_CONTRACT = """\
/*
 * Pantograph Reference Model (PRM, two-mass model, eq. 12), generated C.
 *
 *   prm_ode(x, u, p)     -> xdot    eq. (12); dry friction -F_c*sign(y1') (sign(0) = 0)
 *   prm_step(x, u, p, h) -> x_next  one step of length h, for a real-time loop
 *   prm_linear(p)        -> A, B    friction-free x' = A x + B u + c, c = [0, 0, -g, -g],
 *                                   g = {g} m/s^2; A 4x4, B 4x2, column-major
 *
 *   x = [y1, y2, y1', y2']                 [m, m, m/s, m/s]  y1: frame mass m_a, y2: panhead m_b,
 *                                                            both vertical, positive upwards
 *   u = [F_ext, F_y]                       [N]  F_ext raises m_a, F_y (contact) pushes m_b down
 *   p = [m_a, K_c, D_c, F_c, m_b, K_d, D_d] [kg, m/N, N s/m, N, kg, m/N, N s/m]
 *                                          compliances K_c, K_d in m/N, as in the paper
 *   h                                      [s]
 *
 * prm_step: implicit midpoint for springs, dampers and inputs; Coulomb friction F_c on m_a
 * imposed on the end velocity (Moreau):
 *     q1 = q0 + h (v0 + v1)/2,  M (v1 - v0) = h F((q0 + q1)/2, (v0 + v1)/2, u) + h [F_c phi, 0],
 *     phi in -Sgn(y1'(end))
 * The PRM being linear, v1 = v_free + g phi and the friction law is solved in closed form
 * (phi = clip(-a/c, -1, 1)): {n_ops} operations every call (fmin/fmax, no iteration, no
 * data-dependent loop), no allocation. A stuck step (|a| <= c: friction can hold m_a) ends
 * with y1' = 0 exactly and y1 unchanged; a slipping one carries the full -F_c sign(y1').
 * Second order in h for smooth motion (no numerical damping), first order in the timing of
 * stick/slip events. u is held constant over the step; the state x is all a caller keeps.
 *
 * Calling convention (CasADi generated code): every function f has
 *   int f(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
 * arg[i] points to input i, res[j] to output j (dense, column-major; a NULL res[j] skips that
 * output). iw and w are work arrays of at least the sizes reported by
 *   int f_work(casadi_int* sz_arg, casadi_int* sz_res, casadi_int* sz_iw, casadi_int* sz_w);
 * and arg/res must have at least sz_arg/sz_res entries. The compile-time sizes of this export:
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


def _warm_phi(v1):
    """Start of the friction multiplier phi in [-1, 1] from the incoming velocity y1' [m/s].

    The public state has no slot for the stepper's phi, so it is rebuilt each step: -1 while
    sliding up, +1 while sliding down, 0 at rest (the stepper pulls it strictly inside).
    """
    return -ca.sign(v1)


def _interior_step(opts: dict):
    """(x, u, p, h) -> x_next expression via friction.build_step's fixed Newton iterations."""
    mech = prm_mechanics()
    up = ca.vertcat(mech.u, mech.p)  # build_step has one parameter input: inputs and params
    core = build_step(mech.q, mech.v, up, mech.M, mech.F, mech.mu, name="prm_core",
                      inline=True, **opts)
    x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 2)
    p, h = ca.SX.sym("p", len(PARAM_NAMES)), ca.SX.sym("h")
    phi0 = ca.vertcat(_warm_phi(x[2]), 0)
    q1, v1, _, _ = core(x[:2], x[2:], phi0, ca.vertcat(u, p), h)
    return [x, u, p, h], ca.vertcat(q1, v1)


def _exact_step():
    """(x, u, p, h) -> x_next expression: the same discrete equations solved in closed form.

    Step equations (friction.py's scheme): R(w, phi) = M (w - v) - h F(qm, vm) - h mu phi = 0,
    qm = q + h (v + w) / 4, vm = (v + w) / 2, phi in -Sgn(w1). The PRM's M is constant and F
    affine, so R is affine in w: w = w_free + g phi with g = h J^-1 mu, J = dR/dw (positive
    definite). Friction sits on y1 only, so w1 = a + c phi with c = g1 >= 0 and the Coulomb law
    is a scalar complementarity problem with the closed-form solution phi = clip(-a/c, -1, 1):
    the sigma -> 0 limit that the interior-point iteration approaches. The end velocity is
    written as a soft threshold so that a stuck step gives w1 = 0 and y1_next = y1 exactly
    (a + c * (-a/c) would leave a rounding residue).
    """
    mech = prm_mechanics()
    q, v, u, p = mech.q, mech.v, mech.u, mech.p
    w, h = ca.SX.sym("w", 2), ca.SX.sym("h")
    qm = q + h / 4 * (v + w)
    R = ca.mtimes(mech.M, w - v) - h * ca.substitute(mech.F, ca.vertcat(q, v),
                                                      ca.vertcat(qm, (v + w) / 2))
    J = ca.jacobian(R, w)
    if ca.depends_on(J, w) or ca.depends_on(mech.mu, ca.vertcat(q, v)):
        raise ValueError("closed-form PRM step needs a model affine in w with constant mu")
    R0 = ca.substitute(R, w, ca.DM.zeros(2))
    w_free = -ca.solve(J, R0)
    g = ca.solve(J, h * mech.mu)
    a, c = w_free[0], g[0]
    phi = ca.fmin(1, ca.fmax(-1, -a / ca.fmax(c, _TINY)))  # c = 0 when F_c = 0: phi unused
    w1 = ca.fmax(a - c, 0) + ca.fmin(a + c, 0)
    w2 = w_free[1] + g[1] * phi
    x = ca.vertcat(q, v)
    q1 = q + h / 2 * (v + ca.vertcat(w1, w2))
    return [x, u, p, h], ca.cse(ca.vertcat(q1, w1, w2))


def build_prm_step(method: str | None = None, **step_options) -> ca.Function:
    """``prm_step(x, u, p, h) -> x_next`` as one flat SX algorithm.

    method "exact" (default, see ``STEP_METHOD``) solves the step's friction law in closed
    form; "interior" runs friction.build_step's fixed interior-point iterations (options such
    as n_iter, sigma0, sigma_min passed through). Both solve the same discrete equations.
    """
    method = method or STEP_METHOD
    if method == "exact":
        if step_options:
            raise ValueError(f"method 'exact' takes no stepper options, got {step_options}")
        ins, x_next = _exact_step()
    elif method == "interior":
        ins, x_next = _interior_step({**STEP_OPTIONS, **step_options})
        x_next = ca.cse(x_next)
    else:
        raise ValueError(f"method must be 'exact' or 'interior', got {method!r}")
    return ca.Function("prm_step", ins, [x_next], ["x", "u", "p", "h"], ["x_next"])


def _dense(f: ca.Function) -> ca.Function:
    """f with every output dense: the C contract promises plain column-major arrays, while a
    Jacobian such as prm_linear's A keeps only its structural nonzeros."""
    ins = f.sx_in()
    if not all(i.sparsity().is_dense() for i in ins):
        raise ValueError(f"{f.name()}: inputs must be dense")
    outs = [ca.densify(o) for o in f.call(ins)]
    return ca.Function(f.name(), ins, outs, f.name_in(), f.name_out())


def build_prm_functions(**step_options) -> list[ca.Function]:
    """The three PRM Functions of the public contract, in header order, dense outputs."""
    return [_dense(f) for f in (prm_ode(), build_prm_step(**step_options), prm_linear())]


def build_pam_functions(pam_config: PAMConfig) -> list[ca.Function]:
    """``pam_ode(x, u)`` and ``pam_coeffs(alpha1)`` with the config's parameters built in.

    The model's own generalized force contains the config's raising-torque law T_ext(alpha1);
    for a controller T_ext is an input instead, so that law is taken out and u[0] put in.
    """
    from .pam import build, raising_torque

    pam = build(pam_config)
    u = ca.SX.sym("u", 2)
    alpha1 = pam.q[0]
    Q = pam.Q - ca.vertcat(raising_torque(pam_config, alpha1), 0) + ca.vertcat(u[0], 0)
    Q = ca.substitute(Q, pam.F_y, u[1])
    friction = -pam.mu * ca.sign(pam.qd)
    qdd = ca.solve(pam.M, Q - pam.C - ca.mtimes(pam.D, pam.qd) + friction)
    x = ca.vertcat(pam.q, pam.qd)
    ode = ca.Function("pam_ode", [x, u], [ca.vertcat(pam.qd, qdd)], ["x", "u"], ["xdot"])

    a = ca.SX.sym("alpha1")
    coeffs = list(pam.coefficients(a)) + [pam.torques(a, 0)[1]]
    names = ["J_alpha", "h_alpha", "k_y", "h_y", "D_alpha", "T_g"]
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


def _work_sizes(c_text: str, name: str) -> dict[str, int]:
    """The sizes that the generated ``name_work`` reports. These, not the Function's sz_w(), are
    the C contract: the generated code keeps SX intermediates in local variables and often
    needs no w at all, while sz_w() is the virtual machine's need."""
    body = re.search(rf"int {name}_work\(.*?\{{(.*?)\}}", c_text, re.S).group(1)
    return {k: int(re.search(rf"\*sz_{k} = (\d+);", body).group(1)) for k in _SIZE_KEYS}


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
    sizes = {f.name(): _work_sizes(c_text, f.name()) for f in funcs}
    guard = f"{name.upper()}_GENERATED_H"
    h_text = (contract.format(sizes=_size_lines(sizes), **fmt)
              + f"#ifndef {guard}\n#define {guard}\n" + _size_macros(sizes) + "\n"
              + h_text + f"\n#endif /* {guard} */\n")
    return {f"{name}.c": c_text, f"{name}.h": h_text}


def generated_sources(prm_funcs: list[ca.Function], pam_funcs: list[ca.Function] | None,
                      pam_name: str = "") -> dict[str, str]:
    """All C sources of an export as {file name: text}."""
    files = _generate("prm", prm_funcs, PRM_CONTRACT, g=G,
                      n_ops=prm_funcs[1].n_instructions())
    if pam_funcs:
        files.update(_generate("pam", pam_funcs, PAM_CONTRACT, model=pam_name))
    return files


# --------------------------------------------------------------------------------------------
# Writing (the only part that touches the file system)


def _compile_so(c_files: list[Path], target: Path, compiler: str) -> None:
    """Compile into a temporary name next to target, then rename: never a half-written .so."""
    with fileio.replacing(target, executable=True) as tmp:
        cmd = [compiler, *SO_FLAGS, *map(str, c_files), "-o", str(tmp), "-lm"]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed:\n{r.stderr}")


class Exported(list):
    """The written paths (a list), plus ``notes``: what was left out and why."""

    def __init__(self, paths=(), notes=()):
        super().__init__(paths)
        self.notes: list[str] = list(notes)


def export_all(cfg, prm: PRMParams, out: Path, log: Callable[[str], None] = lambda m: None,
               h: float = DEFAULT_H) -> Exported:
    """Write the export of ``prm`` (and of cfg's PAM, when it has one) into ``out``.

    Writes out/c/prm.c, prm.h, prm_params.h, [pam.c, pam.h], out/<function>.casadi and, when a
    C compiler is found, out/libpanto_models.so. Returns the written paths; a config without a
    PAM or a missing compiler is not an error: it is reported through ``log`` and in the
    result's ``notes``.
    """
    out = Path(out)
    cdir = out / "c"
    cdir.mkdir(parents=True, exist_ok=True)
    prm_funcs = build_prm_functions()
    pam_funcs = build_pam_functions(cfg.pam) if cfg.pam is not None else None
    written = Exported()
    if pam_funcs is None:
        written.notes.append("config has no 'pam' section (measured reference): exported the "
                             "PRM only")
        log(written.notes[-1])
    sources = generated_sources(prm_funcs, pam_funcs, cfg.name or "")
    sources["prm_params.h"] = params_header(prm, h)
    for fname, text in sources.items():
        fileio.write_text(cdir / fname, text)
        written.append(cdir / fname)
    for f in prm_funcs + (pam_funcs or []):
        path = out / f"{f.name()}.casadi"
        with fileio.replacing(path) as tmp:
            f.save(str(tmp))
        written.append(path)
    log(f"wrote C sources to {cdir} and {len(prm_funcs) + len(pam_funcs or [])} .casadi files "
        f"to {out}")

    compiler = find_compiler()
    if compiler is None:
        written.notes.append(
            "no C compiler (gcc/cc) found: libpanto_models.so not built; compile "
            f"{cdir}/*.c yourself, e.g. cc -O2 -fPIC -shared *.c -o libpanto_models.so -lm")
        log(written.notes[-1])
    else:
        so = out / "libpanto_models.so"
        c_files = [cdir / n for n in sources if n.endswith(".c")]
        _compile_so(c_files, so, compiler)
        written.append(so)
        log(f"compiled {so} with {compiler}")
    return written


def read_result(path: Path, config_path: Path | str = "CONFIG") -> PRMParams:
    """PRM parameters from an ``identify`` result.json; InputError names the file if unusable."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no identification result; run "
                         f"'python -m panto_casadi.identify {config_path}' first "
                         "(or pass --result)")
    try:
        result = json.loads(path.read_text())
    except ValueError as e:
        raise InputError(f"{path}: not JSON ({e})") from None
    if isinstance(result, dict) and result.get("status") == "failed":
        raise InputError(f"{path}: the identification failed ({result.get('message', '?')}); "
                         "nothing to export")
    try:
        prm = result["prm"]
        return PRMParams(**{k: float(prm[k]) for k in PARAM_NAMES})
    except (ValueError, KeyError, TypeError) as e:
        raise InputError(f"{path}: not an identify result with a 'prm' section ({e})") from None


DESCRIPTION = """\
Export the identified two-mass PRM (eq. 12) and the articulated PAM of CONFIG for use outside
Python (controllers, observers, MPC). The PRM values are read from the result.json that
'python -m panto_casadi.identify CONFIG' wrote. Writes to DIR:
  c/prm.c, c/prm.h      prm_ode(x,u,p), prm_step(x,u,p,h), prm_linear(p): C needing only libm
  c/prm_params.h        the identified p as PRM_P[7] and the default step PRM_H [s]
  c/pam.c, c/pam.h      pam_ode(x,u), pam_coeffs(alpha1) (not for a config without 'pam')
  *.casadi              the same Functions for casadi.Function.load (Python, C++, MATLAB)
  libpanto_models.so    the C compiled with -O2 -fPIC -shared (when a C compiler is present)
PRM: x = [y1, y2, y1', y2'] (m, m/s), u = [F_ext, F_y] (N),
     p = [m_a, K_c, D_c, F_c, m_b, K_d, D_d] (SI, compliances in m/N), h (s).
PAM: x = [alpha1, y, alpha1', y'] (rad, m, rad/s, m/s), u = [T_ext, F_y] (N m, N).
Exit status: 0 ok, 2 bad input (missing result.json, bad config)."""


def main(argv=None) -> int:
    from . import config as config_mod
    from .cli import Progress, default_out, parser

    p = parser("python -m panto_casadi.export", DESCRIPTION)
    p.add_argument("--result", type=Path, default=None,
                   help="identify's result.json with the PRM values "
                        "(default: DIR/result.json)")
    p.add_argument("--step", type=float, default=DEFAULT_H,
                   help=f"default step PRM_H written to prm_params.h [s] (default: {DEFAULT_H:g})")
    args = p.parse_args(argv)
    if not args.step > 0:
        raise InputError(f"--step: must be > 0 s, got {args.step}")
    log = Progress(args.quiet)
    cfg = config_mod.load(args.config)
    out = args.out or default_out(args.config, cfg.name)
    result = args.result or out / "result.json"
    prm = read_result(result, args.config)  # before anything is written
    written = export_all(cfg, prm, out, log=log, h=args.step)
    print(f"exported the PRM of {result}" + (" and the PAM" if cfg.pam is not None else "")
          + f" of {cfg.name}: {len(written)} files in {out}")
    for path in written:
        print(f"  {path}")
    for note in written.notes:
        print(f"note: {note}")
    return 0


if __name__ == "__main__":
    from .cli import run

    run(main)
