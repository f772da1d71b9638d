"""The PAM step response: stick, energy, convergence and the contact-angle guard.

The Coulomb oscillator against its analytic envelope, stop time and rest position is in
test_friction.py (the same friction machinery)."""

import json
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest
from conftest import DSA150, ROOT

from panto_casadi.errors import InputError
from panto_casadi.models import pam, steady
from panto_casadi.simulation import pam_step as step


@pytest.fixture(scope="module")
def damped(dsa150):
    model = pam.build(dsa150.pam)
    return model, steady.solve(model)


@pytest.fixture(scope="module")
def undamped(dsa150):
    model = pam.build(step.undamped(dsa150.pam))
    return model, steady.solve(model)


@pytest.fixture(scope="module")
def responses(damped, undamped):
    out = {}
    for name, (model, op) in (("damped", damped), ("undamped", undamped)):
        for h in (1e-3, 5e-4):
            out[name, h] = step.simulate(model, op, -20.0, 20.0, h, undamped=name == "undamped")
    out["undamped", 2e-3] = step.simulate(*undamped, -20.0, 20.0, 2e-3, undamped=True)
    return out


def _energy(model, op, r, F_y):
    """T + V + F_y*y6 - work of T_ext: conserved when nothing dissipates."""
    p = model.config.raising_torque
    x = np.vstack([r.alpha1, r.y, r.alpha1_dot, r.y_dot])
    n = r.t.size
    T, V = (v.full().ravel() for v in model.energy.map(n)(x))
    y6 = model.positions.map(n)(alpha1=r.alpha1, y=r.y)["y6"].full().ravel()
    W = p.T0 * r.alpha1 + p.slope * 90 / np.pi * r.alpha1**2
    return T + V + F_y * y6 - W, T


def test_undamped_step_conserves_energy(undamped, responses):
    model, op = undamped
    r = responses["undamped", 1e-3]
    E, T = _energy(model, op, r, op.contact_force - 20.0)
    drift = np.max(np.abs(E - E[0])) / np.max(T)
    assert np.ptp(r.y5) > 0.3  # it swings
    assert drift <= 1e-6


def test_halving_the_step_converges_with_order_two(responses):
    u = {h: responses["undamped", h].y5 for h in (2e-3, 1e-3, 5e-4)}
    d1 = np.max(np.abs(u[2e-3] - u[1e-3][::2]))
    d2 = np.max(np.abs(u[1e-3] - u[5e-4][::2]))
    assert np.log2(d1 / d2) == pytest.approx(2.0, abs=0.25)
    # with friction the switching instants are resolved to one step, but the waveform still
    # changes by less than 0.1 mm (0.05 % of its 0.38 m swing) from 1 ms to 0.5 ms
    d = np.max(np.abs(responses["damped", 1e-3].y5 - responses["damped", 5e-4].y5[::2]))
    assert d < 1e-4


def test_damped_step_comes_to_rest_in_the_friction_band(damped, responses):
    model, op = damped
    r = responses["damped", 1e-3]
    # at rest over the last second: the frame moves by less than a micrometre at M5 (the
    # panhead, damped at a ratio of 0.001, still rings and makes it slip by fractions of that)
    last = r.t > r.t[-1] - 1.0
    assert np.ptp(r.y5[last]) < 1e-6
    # rest within the dry-friction band around the static deflection -dF / k_eq (linearized)
    mu_alpha = float(ca.Function("mu", [model.q], [model.mu[0]])(ca.DM([op.alpha1, op.y])))
    F_c = mu_alpha / op.s
    static = 20.0 / op.stiffness_eq
    assert abs(r.y5[-1] - static) <= 1.2 * F_c / op.stiffness_eq + 0.01 * static
    # and it decays: each later peak lower than the one before
    assert r.y5[(r.t > 15)].max() < r.y5[(r.t < 5)].max()


def test_step_below_breakaway_leaves_the_frame_stuck(damped):
    model, op = damped
    r = step.simulate(model, op, 0.3, 3.0, 1e-3)
    assert np.max(np.abs(r.alpha1 - op.alpha1)) <= 1e-12  # no creep at all
    assert np.max(np.abs(r.y5)) <= 1e-12
    assert np.ptp(r.y) > 1e-6  # while the panhead itself does move on its springs


def test_step_below_the_contact_angle_is_refused(damped):
    with pytest.raises(InputError,
                       match=r"step.delta_Fy: .* takes alpha1 down to .* below pam.contact.start"):
        step.simulate(*damped, 60.0, 5.0, 1e-3)


def test_step_command_writes_csv_json_and_figure(tmp_path):
    out = tmp_path / "o"
    p = subprocess.run([sys.executable, "-m", "panto_casadi.pam", str(DSA150), "--step",
                        "--out", str(out), "--quiet"],
                       capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert p.returncode == 0, p.stderr
    lines = (out / "pam_step.csv").read_text().splitlines()
    assert lines[0] == "t,alpha1_deg,y,y5"
    assert len(lines) == 20002
    s = json.loads((out / "pam.json").read_text())["step"]
    assert set(s) >= {"delta_Fy_N", "alpha1_min_deg", "alpha1_max_deg", "y5_final_m", "wall_s"}
    assert (out / "step.png").read_bytes()[:4] == b"\x89PNG"
