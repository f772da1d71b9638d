"""The lumped pantograph a controller is designed on, or runs against in the linear analysis:
the two-mass PRM (eq. 12) or an identified N-mass chain (:class:`~panto_casadi.models.chain.
Chain`, e.g. the three-mass fit of a test-stand receptance, ``configs/dsa380_frf.yaml``), in
one view.

Each keeps its own coordinates and its own one discrete step, so a two-mass design is the PRM's
(``prm_linear``, ``prm_transition``, ``prm_advance``) to the last bit:

- PRM: x = [y1, y2, y1', y2'], the frame m_a (y1) first, the panhead m_b (y2);
- chain: x = [q; q'], from the panhead (mass 0) down to the lowest mass (mass N - 1), which
  carries the uplift and the dry friction (``chain_affine``, ``chain_transition``,
  ``chain_advance``).

The roles are the same in both: the **frame** is the lowest mass (the PRM's m_a, the chain's
mass N - 1): its displacement is the measured y1, the frame actuator and the unmodelled frame
force act on it, and it carries the friction; the **panhead** (m_b, mass 0) takes the contact
force; the mass **below the panhead** (m_a, mass 1) takes the reaction of an active panhead's
force. A chain's frame displacement is the lowest mass's (the lower frame, where a frame
actuator at the base acts), not the upper frame's.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..models.chain import Chain, chain_affine
from ..models.prm import F_ext_eq15, PRMParams, prm_linear, y2_static_eq15
from ..simulation.chain_step import chain_advance, chain_transition
from ..simulation.chain_step import static_state as chain_static_state
from ..simulation.prm_step import coulomb_step, gauss_legendre, prm_transition

#: What a controller can be designed on.
Model = PRMParams | Chain

#: The PRM's parameters varied in the robustness checks (F_c is left out: the checks are on
#: the friction-free linear loop).
PRM_ROBUST = ("m_a", "K_c", "D_c", "m_b", "K_d", "D_d")


@dataclass(frozen=True)
class Layout:
    """Where the roles sit in a model's state x."""

    n_x: int
    """Length of x (2 per mass)."""
    i_frame: int
    """Position index of the frame (lowest) mass: y1, the frame actuator, the friction."""
    i_head: int
    """Position index of the panhead: the contact force."""
    i_sub: int
    """Position index of the mass below the panhead (an active panhead's reaction)."""

    @property
    def n_q(self) -> int:
        return self.n_x // 2


def is_chain(model: Model) -> bool:
    return isinstance(model, Chain)


def layout(model: Model) -> Layout:
    if is_chain(model):
        return Layout(n_x=2 * model.n, i_frame=model.n - 1, i_head=0, i_sub=1)
    return Layout(n_x=4, i_frame=0, i_head=1, i_sub=0)


def friction(model: Model) -> float:
    """The dry friction on the frame [N]."""
    return float(model.F_c)


def without_friction(model: Model) -> Model:
    return (dataclasses.replace(model, F_c=0.0) if is_chain(model)
            else model.replace(F_c=0.0))


def with_head_mass(model: Model, dm: float) -> Model:
    """The model with ``dm`` [kg] added to the panhead (a wire mass moving with it)."""
    if is_chain(model):
        return dataclasses.replace(model, m=(model.m[0] + dm, *model.m[1:]))
    return model.replace(m_b=model.m_b + dm)


def robust_names(model: Model) -> tuple[str, ...]:
    """The parameters the +-20 % checks vary: masses, stiffnesses, dampers."""
    if is_chain(model):
        return tuple(n for n in model.names if n != "F_c")
    return PRM_ROBUST


def scaled(model: Model, factors: dict[str, float]) -> Model:
    """The model with the named parameters multiplied by their factors."""
    if is_chain(model):
        p = dict(zip(model.names, model.as_vector()))
        for n, s in factors.items():
            p[n] *= s
        return Chain.from_vector([p[n] for n in model.names], F_up=model.F_up)
    return model.replace(**{n: getattr(model, n) * s for n, s in factors.items()})


def describe(model: Model) -> str:
    if is_chain(model):
        return (f"{model.n}-mass chain m = {list(model.m)} kg, k = {list(model.k)} N/m, "
                f"c = {list(model.c)} N s/m, F_c = {model.F_c:g} N")
    return "PRM " + ", ".join(f"{k} = {v!r}" for k, v in model.__dict__.items())


def as_json(model: Model) -> dict:
    if is_chain(model):
        return {"order": model.n, "masses_kg": list(model.m),
                "stiffness_N_per_m": list(model.k), "damping_Ns_per_m": list(model.c),
                "dry_friction_N": model.F_c}
    return dict(model.__dict__)


def continuous(model: Model) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the friction-free model in deviations, x' = A x + B w with w = [force up on
    the frame, contact force down on the panhead, force up on the mass below the panhead]."""
    if is_chain(model):
        lin = chain_affine(model.n)(p=model.as_vector())
        A, B = np.asarray(lin["A"]), np.asarray(lin["B"])
        b_sub = np.zeros(A.shape[0])
        b_sub[model.n + 1] = 1.0 / model.m[1]  # M is diagonal: the force on mass 1 over m1
        return A, np.column_stack([B, b_sub])
    lin = prm_linear()(p=model.as_vector())
    A, B = np.asarray(lin["A"]), np.asarray(lin["B"])
    return A, np.column_stack([B, B[:, 0]])


def discretize(model: Model, A: np.ndarray, B: np.ndarray, Ts: float):
    """(Phi, Gamma) of x' = A x + B w (B from :func:`continuous`, A possibly with a spring
    added) with w held over Ts, by the project's Gauss-Legendre transition. For the PRM the
    third input is the first one (the frame is the mass below the panhead), so only the two
    distinct columns are discretized (as before chains existed: the same numbers)."""
    if is_chain(model):
        Phi, Gam = gauss_legendre(ca.DM(A), ca.DM(B), Ts)
        return np.asarray(ca.evalf(Phi)), np.asarray(ca.evalf(Gam))
    Phi, Gam = gauss_legendre(ca.DM(A), ca.DM(B[:, :2]), Ts)
    Gam = np.asarray(ca.evalf(Gam))
    return np.asarray(ca.evalf(Phi)), np.column_stack([Gam, Gam[:, 0]])


def transition(model: Model, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Gamma) of the model's own exported transition over Ts: x[k+1] = Phi x + Gamma
    [force up on the frame, contact force, 1] (``prm_transition`` or ``chain_transition``)."""
    if is_chain(model):
        tr = chain_transition(model.n)(p=model.as_vector(), h=Ts)
    else:
        tr = prm_transition()(p=model.as_vector(), h=Ts)
    return np.asarray(tr["Phi"]), np.asarray(tr["Gamma"])


def sub_column(model: Model, Ts: float) -> np.ndarray:
    """The end state's response to a unit force up on the mass below the panhead held over
    Ts, in the model's own transition (for a chain: from ``chain_affine`` discretized as
    ``chain_transition`` is; for the PRM that mass is the frame, Gamma's column 0)."""
    A, B = continuous(model)
    _, Gam = gauss_legendre(ca.DM(A), ca.DM(B[:, 2:3]), Ts)
    return np.asarray(ca.evalf(Gam)).ravel()


def static(model: Model, F_ref: float) -> tuple[np.ndarray, float]:
    """(x at rest under the contact force F_ref [N], the constant raising force on the frame
    [N]): eq. (15) for the PRM (y1 = 0), the chain's rest with the lowest mass at 0."""
    if is_chain(model):
        x0, u0 = chain_static_state(model, F_ref)
        return np.asarray(x0, dtype=float), float(u0[0])
    return (np.array([0.0, y2_static_eq15(model.m_b, model.K_d, F_ref), 0.0, 0.0]),
            F_ext_eq15(model.m_a, model.m_b, F_ref))


def chain_prediction(chain: Chain, x, F_frame, F, F_sub, Phi, Gam, gam_sub, F_c, Ts):
    """One step of the chain's own scheme with the dry friction F_c [N] on the lowest mass:
    ``chain_advance`` for the held forces F_frame (up on the lowest mass) and F (contact, down
    on the panhead), and F_sub up on mass 1 (an active panhead's reaction) through
    ``gam_sub`` before the friction's closed-form solve
    (:func:`~panto_casadi.simulation.prm_step.coulomb_step`, the step ``chain_advance`` is
    made of)."""
    n = chain.n
    if isinstance(F_sub, (int, float)) and F_sub == 0:
        return chain_advance(n)(x, ca.vertcat(F_frame, F), ca.DM(Phi), ca.DM(Gam), F_c, Ts)
    Phi, Gam = ca.DM(Phi), ca.DM(Gam)
    x_free = Phi @ x + Gam @ ca.vertcat(F_frame, F, 1) + ca.DM(gam_sub) * F_sub
    return coulomb_step(x, x_free, Gam[:, 0], F_c, Ts, i=n - 1)
