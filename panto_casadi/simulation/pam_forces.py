"""The PAM's generalized forces with the extra inputs its users need, and its one time step.

Every user of the articulated model steps (or differentiates) the same equations of motion (7)
and differs only in which generalized forces are held inputs rather than built in:

* the step-response simulation: the contact force F_y at M6 and a dissipation factor kappa;
* the actuated plant of the closed loop: also an actuator's vertical force F_act at M5;
* the PAM's FMU: the config's raising-torque law T_ext(alpha1) replaced by the torque
  T_ext + k_T (alpha1 - alpha1_ref) of three inputs (a co-simulation tool drives the raising
  device);
* the exported ``pam_ode``: the raising torque itself an input, the contact force an input.

So there is one builder, :func:`generalized_forces`, and one step, :func:`pam_step`. A force
enters as the torque about axis 1 (or the force on y) that does the same virtual work: F_y
through dy6/dq (built into ``PAM.Q``), F_act through dy5/dalpha1 (CasADi's derivative of the
M5 position). In the implicit-midpoint step every one of them is evaluated at the step's
midpoint, like the forces of the model itself.

The held inputs of :func:`pam_step`, in this order (the order the FMU's C hooks and the
callers rely on)::

    u = [F_y, (T_ext, k_T, alpha1_ref)?, kappa, (F_act)?]

    F_y         [N]      contact force on the panhead M6, pushing down
    T_ext       [N m]    raising torque at alpha1_ref          (torque_input=True only)
    k_T         [N m/rad] its slope                            (torque_input=True only)
    alpha1_ref  [rad]    angle at which the torque is T_ext    (torque_input=True only)
    kappa       [-]      factor on every viscous coefficient and dry-friction level
                         (1: the config's pantograph, 0: its undamped variant)
    F_act       [N]      actuator force at M5, pushing up      (actuator=True only)

Without the optional inputs the step is the one the identification's reference comes from;
with F_act = 0 the actuated step gives the same numbers bit for bit (tested).

:func:`compiled_step` is the step compiled to machine code. On a warm run it is loaded from the
cache without being built (the symbolic build and CSE of the step and its code generation cost
~0.07 s of CPU): the library is found by a key of everything the step's code is made from, the
exact config text of the model (:func:`panto_casadi.models.pam.fingerprint`), the step's
options and the SHA-256 of the source of this module and of every module of the project it
imports (:data:`STEP_SOURCES`; the C compiler, its flags and the CasADi version are added by
:func:`panto_casadi.compiled.keyed_function`). A change of any of them builds the step again.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import sys
from pathlib import Path

import casadi as ca

from ..compiled import compile_function, keyed_function
from ..models.pam import PAM, fingerprint
from .friction import build_step

#: The modules whose source makes the step's code: this module and every module of the project
#: it imports, directly or not (tests/test_pam_step_cache.py checks the list against a fresh
#: interpreter's imports).
STEP_SOURCES = (
    "panto_casadi", "panto_casadi.compiled", "panto_casadi.config", "panto_casadi.errors",
    "panto_casadi.fileio", "panto_casadi.models", "panto_casadi.models.kinematics",
    "panto_casadi.models.pam", "panto_casadi.reading", "panto_casadi.schema",
    "panto_casadi.simulation", "panto_casadi.simulation.friction",
    "panto_casadi.simulation.pam_forces",
)


def raising_torque_input(model: PAM):
    """(T_ext, k_T, alpha1_ref) symbols and the torque T_ext + k_T (alpha1 - alpha1_ref)
    [N m] on the lower arm that replaces the config's law."""
    T_ext, k_T, alpha1_ref = ca.SX.sym("T_ext"), ca.SX.sym("k_T"), ca.SX.sym("alpha1_ref")
    return (T_ext, k_T, alpha1_ref), T_ext + k_T * (model.q[0] - alpha1_ref)


def actuator_torque(model: PAM, F_act):
    """The torque about axis 1 [N m] of a vertical force ``F_act`` [N, up] at M5:
    F_act dy5/dalpha1, the same virtual work."""
    alpha1 = model.q[0]
    y5 = model.positions(alpha1=alpha1, y=model.q[1])["y5"]
    return F_act * ca.jacobian(y5, alpha1)


def generalized_forces(model: PAM, T_ext=None, kappa=None, F_act=None) -> ca.SX:
    """Every smooth generalized force on q = (alpha1, y) but dry friction [N m, N]:
    Q - C - kappa D q_dot (+ the actuator's torque), an SX expression in model.q, model.qd,
    model.F_y and the given inputs.

    ``T_ext`` (an SX expression) replaces the config's raising-torque law on the lower arm
    (None: the law of ``model.config``); ``kappa`` scales the viscous terms (None: 1);
    ``F_act`` adds an actuator force at M5 [N, up] (None: none).
    """
    Q = model.Q if T_ext is None else model.Q_passive + ca.vertcat(T_ext, 0)
    damping = ca.mtimes(model.D, model.qd)
    F = Q - model.C - (damping if kappa is None else kappa * damping)
    if F_act is not None:
        F = F + ca.vertcat(actuator_torque(model, F_act), 0)
    return F


def input_names(torque_input: bool = False, actuator: bool = False) -> tuple[str, ...]:
    """The names of :func:`pam_step`'s held inputs u, in order."""
    return (("F_y",) + (("T_ext", "k_T", "alpha1_ref") if torque_input else ()) + ("kappa",)
            + (("F_act",) if actuator else ()))


def pam_step(model: PAM, *, torque_input: bool = False, actuator: bool = False,
             name: str = "pam_step", **friction_options) -> ca.Function:
    """One implicit-midpoint step of the PAM with complementarity dry friction
    (:func:`panto_casadi.simulation.friction.build_step`).

    ``name(q, v, phi, u, h) -> (q_next, v_next, phi_next, res)`` with u as in the module
    docstring (:func:`input_names`); q [rad, m], v [rad/s, m/s], h [s]. ``friction_options``
    go to ``build_step`` (default ``inline=False``: the PAM's Newton iteration is ~10^4
    instructions, kept a called Function).
    """
    kappa = ca.SX.sym("kappa")
    u = [model.F_y]
    T_ext = None
    if torque_input:
        law_inputs, T_ext = raising_torque_input(model)
        u += list(law_inputs)
    u.append(kappa)
    F_act = None
    if actuator:
        F_act = ca.SX.sym("F_act")
        u.append(F_act)
    F = generalized_forces(model, T_ext=T_ext, kappa=kappa, F_act=F_act)
    friction_options.setdefault("inline", False)
    return build_step(model.q, model.qd, ca.vertcat(*u), model.M, F, kappa * model.mu,
                      name=name, **friction_options)


def sources_digest(paths: tuple[Path, ...]) -> str:
    """SHA-256 of the files ``paths``, each with its name and length."""
    h = hashlib.sha256()
    for p in paths:
        data = Path(p).read_bytes()
        h.update(f"{Path(p).name} {len(data)}\n".encode())
        h.update(data)
    return h.hexdigest()


@functools.cache
def modules_digest(modules: tuple[str, ...]) -> str:
    """:func:`sources_digest` of the (imported) ``modules``, taken once per process: their
    source as this process imported it."""
    return sources_digest(tuple(Path(_source_file(m)) for m in modules))


def _source_file(module: str) -> str:
    """The file of ``module``: the one imported, else the one an import would load."""
    path = getattr(sys.modules.get(module), "__file__", None)
    return path or importlib.util.find_spec(module).origin


def step_sources_digest() -> str:
    """:func:`modules_digest` of :data:`STEP_SOURCES`."""
    return modules_digest(STEP_SOURCES)


def step_key(model: PAM, **options) -> str | None:
    """The text that determines the code of :func:`pam_step` ``(model, **options)`` (module
    docstring), None for a model not made by :func:`panto_casadi.models.pam.build`."""
    fp = fingerprint(model)
    if fp is None:
        return None
    return "\n".join([fp, repr(sorted(options.items())), step_sources_digest()])


def compiled_step(model: PAM, flags: tuple[str, ...] = ("-O2",), **options) -> ca.Function:
    """:func:`pam_step` ``(model, **options)`` as an external Function compiled with ``flags``
    (the same library, hence the same numbers bit for bit), loaded from the cache without
    building the step when its key (:func:`step_key`) was recorded; a model not made by
    :func:`panto_casadi.models.pam.build` is always built.

    Raises CompilerMissing if there is no C compiler, SolverError if the compilation fails.
    """
    key = step_key(model, **options)
    if key is None:
        return compile_function(pam_step(model, **options), flags)
    return keyed_function(options.get("name", "pam_step"), key,
                          lambda: pam_step(model, **options), flags)


# The digest of the sources as they stand when this process imports them: a file edited (or
# checked out) later in a long-lived process must not name a library built from the code this
# process runs. Reading the few files costs well under a millisecond.
step_sources_digest()
