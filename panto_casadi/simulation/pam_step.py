"""The PAM's response to a contact-force step from its steady state (paper, Figs. 8 and 10).

From the steady state of eq. (13) the contact force at M6 jumps by ``delta_Fy`` at t = 0 and is
then held, F_y(t) = F_y0 + delta_Fy: the contact line's reaction is assumed to act throughout
(the paper's assumption), which is physical only while alpha1 stays above the contact angle; a
step that takes the arm below it is refused. The PRM is later excited by the same force.

Time stepping: implicit midpoint for the smooth forces with the joints' and the panhead's dry
friction as relaxed complementarity driven to sigma_min (see :mod:`panto_casadi.friction`).
Implicit midpoint adds no numerical damping, which matters here: the coupled panhead mode of
the dsa150 (7.7 Hz) has a physical damping ratio of about 0.0015, and implicit Euler at 1 ms
would add about omega*h/2 = 0.024, sixteen times more, and bias the identified D_c. The whole
horizon runs as one CasADi ``mapaccum`` call over compiled chunks of CHUNK steps (:func:`chunk`),
loaded on a warm run without building the step (:mod:`panto_casadi.simulation.pam_forces`).

The undamped variant (all viscous coefficients and dry-friction levels zero) feeds the first
identification stage. It is the same compiled simulator with a dissipation factor kappa = 0
(an input, kappa = 1 for the real pantograph), so the JIT compilation is paid once per model.
"""

from __future__ import annotations

import dataclasses
import time
import weakref
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..compiled import compile_function, compiler, keyed_function
from ..config import PAMConfig
from ..errors import InputError, SolverError
from ..models.pam import PAM
from ..models.steady import OperatingPoint
from . import pam_forces
from .friction import build_simulator

#: The modules whose source makes the compiled chunk's code: the step's and this module with
#: what it imports (tests/test_pam_step_cache.py checks it against a fresh interpreter).
CHUNK_SOURCES = (*pam_forces.STEP_SOURCES, "panto_casadi.models.steady",
                 "panto_casadi.simulation.pam_step")

#: Time steps per call of the compiled chunk: the time loop runs in C, CHUNK steps a call,
#: and a horizon is padded to whole chunks (the steps past its end are simulated and dropped).
#: One mapaccum over 20,000 single steps cost 2.8e8 machine instructions to build (its MX
#: graph holds a call per step), about a third of simulating them.
CHUNK = 250

#: Largest accepted convergence residual of a time step [velocity units]; see friction.py.
RES_TOL = 1e-6


def undamped(pam: PAMConfig) -> PAMConfig:
    """The same pantograph with every viscous coefficient and dry-friction level set to zero."""
    j = pam.joints
    zero = {f.name: dataclasses.replace(getattr(j, f.name), viscous=0.0, dry=0.0)
            for f in dataclasses.fields(j)}
    sp = dataclasses.replace(pam.panhead_springs, D7=0.0, dry=0.0)
    return dataclasses.replace(pam, joints=dataclasses.replace(j, **zero), panhead_springs=sp)


@dataclass(frozen=True)
class StepResponse:
    """Sampled response to the contact-force step."""

    t: np.ndarray  #: sample times from the step [s]
    alpha1: np.ndarray  #: lower-arm angle [rad]
    y: np.ndarray  #: panhead spring deflection [m]
    y5: np.ndarray  #: vertical displacement of the M5 centre from its steady state [m]
    alpha1_dot: np.ndarray  #: lower-arm rate [rad/s]
    y_dot: np.ndarray  #: panhead rate on its springs [m/s]
    delta_Fy: float  #: applied step [N]
    F_y0: float  #: static contact force before the step [N]
    undamped: bool
    wall_s: float  #: wall time of the time stepping [s]
    max_res: float  #: largest step residual [velocity units]

    def summary(self) -> dict:
        return {
            "delta_Fy_N": self.delta_Fy,
            "alpha1_min_deg": float(np.rad2deg(self.alpha1.min())),
            "alpha1_max_deg": float(np.rad2deg(self.alpha1.max())),
            "y5_final_m": float(self.y5[-1]),
            "undamped": self.undamped,
            "samples": int(self.t.size),
            "wall_s": self.wall_s,
        }


#: Each model's simulators by (n_steps, jit) (and its y5 Function), alive as long as the
#: model: a sweep's thousand variants leave nothing behind once their models are gone.
_SIMULATORS: weakref.WeakKeyDictionary[PAM, dict] = weakref.WeakKeyDictionary()


def _simulator(model: PAM, n_steps: int, jit: bool) -> ca.Function:
    """The model's simulator over n_steps, built (and compiled) once per model:
    (q0, v0, phi0, u, h) -> (Q, V, PHI, RES) as :func:`~.friction.build_simulator`'s; with
    ``jit`` the mapaccum of the compiled chunk (:func:`chunk`), the same steps."""
    sims = _SIMULATORS.setdefault(model, {})
    key = (n_steps, jit)
    if key not in sims:
        if not jit:
            sims[key] = build_simulator(pam_forces.pam_step(model), n_steps)
        else:
            n_chunks = -(-n_steps // CHUNK)
            run = chunk(model).mapaccum("pam_chunks", n_chunks, [0, 1, 2], [0, 1, 2])
            q0, v0, phi0 = (ca.MX.sym(s, 2) for s in ("q0", "v0", "phi0"))
            u, h = ca.MX.sym("u", len(pam_forces.input_names())), ca.MX.sym("h")
            out = run(q0, v0, phi0, u, h)[3:]
            sims[key] = ca.Function("simulate", [q0, v0, phi0, u, h],
                                    [o[:, :n_steps] for o in out],
                                    ["q0", "v0", "phi0", "u", "h"], ["Q", "V", "PHI", "RES"])
    return sims[key]


def chunk(model: PAM) -> ca.Function:
    """CHUNK steps of :func:`~.pam_forces.pam_step` ``(model)`` with u and h held, compiled:
    (q, v, phi, u, h) -> (q_end, v_end, phi_end, Q, V, PHI, RES) (Q, V, PHI, RES: the states
    after each step, n x CHUNK). Loaded from the cache without the symbolic build on a warm
    run, by the step's key (:func:`~.pam_forces.step_key`), CHUNK and the source of
    :data:`CHUNK_SOURCES`; any other model is built and compiled (found by its code's hash).
    """
    name = f"pam_chunk{CHUNK}"

    def build() -> ca.Function:
        step = pam_forces.pam_step(model)
        acc = step.mapaccum("acc", CHUNK, 3)
        q, v, phi = (ca.MX.sym(s, 2) for s in ("q", "v", "phi"))
        u, h = ca.MX.sym("u", step.size1_in(3)), ca.MX.sym("h")
        Q, V, PHI, RES = acc(q, v, phi, ca.repmat(u, 1, CHUNK), ca.repmat(h, 1, CHUNK))
        return ca.Function(name, [q, v, phi, u, h],
                           [Q[:, -1], V[:, -1], PHI[:, -1], Q, V, PHI, RES],
                           ["q", "v", "phi", "u", "h"],
                           ["q_end", "v_end", "phi_end", "Q", "V", "PHI", "RES"])

    key = pam_forces.step_key(model)
    if key is None:
        return compile_function(build())
    key += f"\nchunk {CHUNK}\n{pam_forces.modules_digest(CHUNK_SOURCES)}"
    return keyed_function(name, key, build)


def _height(model: PAM) -> ca.Function:
    """y5(alpha1, y) [m] of ``model.positions`` alone, once per model: mapped over a response
    it costs a fifth of the seventeen positions (the same numbers)."""
    sims = _SIMULATORS.setdefault(model, {})
    if "y5" not in sims:
        alpha1, y = ca.SX.sym("alpha1"), ca.SX.sym("y")
        y5 = model.positions(alpha1=alpha1, y=y)["y5"]
        sims["y5"] = ca.Function("pam_y5", [alpha1, y], [y5])
    return sims["y5"]


def _run(model: PAM, op: OperatingPoint, delta_Fy: float, horizon: float, sample: float,
         substeps: int, variants: tuple[bool, ...], jit: bool | None):
    """(Q, V, RES) per variant (undamped or not) and the wall time of the one call that
    simulates them all, the variants on two threads."""
    n_samples = int(round(horizon / sample))
    h = sample / substeps
    if jit is None:
        jit = compiler() is not None
    sim = _simulator(model, n_samples * substeps, jit)
    k = len(variants)
    if k > 1:
        sim = sim.map(k, "thread", 2)
    u = np.array([[op.contact_force + delta_Fy] * k, [0.0 if v else 1.0 for v in variants]])
    t0 = time.perf_counter()
    out = sim(q0=[op.alpha1, op.y], v0=[0, 0], phi0=[0, 0], u=u, h=h)
    wall = time.perf_counter() - t0
    split = [np.hsplit(out[name].full(), k) for name in ("Q", "V", "RES")]
    return [(split[0][i], split[1][i], split[2][i]) for i in range(k)], wall


def simulate(model: PAM, op: OperatingPoint, delta_Fy: float, horizon: float, sample: float,
             substeps: int = 1, undamped: bool = False, jit: bool | None = None) -> StepResponse:
    """Simulate the step ``delta_Fy`` [N] for ``horizon`` [s], sampled every ``sample`` [s].

    ``undamped`` switches every viscous and dry-friction term off. ``jit`` compiles the time
    step with the system C compiler (default: when one is present); CasADi's virtual machine is
    used otherwise.
    """
    (out,), wall = _run(model, op, delta_Fy, horizon, sample, substeps, (undamped,), jit)
    return _response(model, op, delta_Fy, sample, substeps, undamped, wall, *out)


def simulate_both(model: PAM, op: OperatingPoint, delta_Fy: float, horizon: float,
                  sample: float, substeps: int = 1,
                  jit: bool | None = None) -> tuple[StepResponse, StepResponse]:
    """The damped and the undamped step (:func:`simulate`) in one call, on two threads; each
    response's ``wall_s`` is that call's. The damped response's errors are raised first."""
    outs, wall = _run(model, op, delta_Fy, horizon, sample, substeps, (False, True), jit)
    return tuple(_response(model, op, delta_Fy, sample, substeps, undamped, wall, *out)
                 for undamped, out in zip((False, True), outs))


def _response(model: PAM, op: OperatingPoint, delta_Fy: float, sample: float, substeps: int,
              undamped: bool, wall: float, Q, V, RES) -> StepResponse:
    Q = Q[:, substeps - 1::substeps]
    V = np.hstack([np.zeros((2, 1)), V[:, substeps - 1::substeps]])
    res = RES.ravel()
    # A step can drive the arm out of the mechanism's range, where the closure (and so the
    # state) turns NaN: judge the range on the samples before that.
    bad = np.flatnonzero(~np.isfinite(Q).all(axis=0))
    n_ok = bad[0] if bad.size else Q.shape[1]
    alpha1 = np.concatenate([[op.alpha1], Q[0, :n_ok]])
    contact = model.config.contact.start_deg
    low, high = np.rad2deg(alpha1.min()), np.rad2deg(alpha1.max())
    if low < contact:
        raise InputError(
            f"step.delta_Fy: {delta_Fy:+g} N takes alpha1 down to {low:.2f} deg, "
            f"{contact - low:.2f} deg below pam.contact.start_deg = {contact:g} deg, where the "
            "contact law's force vanishes (a positive step presses the panhead down); use a "
            "smaller |step.delta_Fy|"
        )
    top = model.config.range_deg[1]
    if bad.size or high > top:
        raise InputError(f"step.delta_Fy: alpha1 rises above the working range's {top:g} deg; "
                         "use a smaller step")
    max_res = float(np.max(res))
    if max_res > RES_TOL:
        raise SolverError(f"PAM step: time stepping did not converge (residual {max_res:.2e})")
    y = np.concatenate([[op.y], Q[1]])
    y5 = _height(model).map(alpha1.size)(alpha1, y).full().ravel()
    return StepResponse(t=np.arange(alpha1.size) * sample, alpha1=alpha1, y=y, y5=y5 - op.y5,
                        alpha1_dot=V[0], y_dot=V[1],
                        delta_Fy=delta_Fy, F_y0=op.contact_force, undamped=undamped,
                        wall_s=wall, max_res=max_res)


# Taken at import, as the step's (pam_forces): the chunk's key names the code this process runs.
pam_forces.modules_digest(CHUNK_SOURCES)
