"""Tests of the export: generated C against the Python Functions, prm_step against the
independent PRM simulation of ``prm_reference``, the .casadi files, the C example and the CLI."""

import ctypes
import dataclasses
import json
import re
import shutil
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest
from conftest import DSA150, ROOT, in_process
from prm_reference import TABLE2, simulate_step

from panto_casadi import export as export_cli
from panto_casadi.codegen import c_export as export
from panto_casadi.codegen.c_export import (
    STRICT_FLAGS,
    build_pam_functions,
    build_prm_functions,
    export_all,
)
from panto_casadi.models.prm import PRMParams
from panto_casadi.simulation.prm_step import simulate_prm

PRM = PRMParams(**dataclasses.asdict(TABLE2))
F_Y0 = 100.0  # static contact force of the step tests [N]
G = 9.81
GCC = shutil.which("gcc")
needs_gcc = pytest.mark.skipif(GCC is None, reason="no gcc to compile the generated code")


@pytest.fixture(scope="module")
def exported(tmp_path_factory, dsa150, dsa150_setup):
    out = tmp_path_factory.mktemp("export")
    lines = []
    paths = export_all(dsa150_setup, PRM, out, name=dsa150.name, log=lines.append)
    return out, paths, lines


@pytest.fixture(scope="module")
def functions(dsa150_model):
    """The Python CasADi Functions that the C code was generated from."""
    funcs = build_prm_functions() + build_pam_functions(dsa150_model)
    return {f.name(): f for f in funcs}


@pytest.fixture(scope="module")
def lib(exported):
    out, _, _ = exported
    so = out / "libpanto_models.so"
    if not so.exists():
        pytest.skip("no shared library (no C compiler)")
    return ctypes.CDLL(str(so))


class CFunction:
    """Call a CasADi-generated C function through its documented convention:
    int f(const double** arg, double** res, long long* iw, double* w, int mem)."""

    def __init__(self, lib, f: ca.Function):
        self.f = f
        self.fn = getattr(lib, f.name())
        self.fn.restype = ctypes.c_int
        work = getattr(lib, f.name() + "_work")
        sz = [ctypes.c_longlong() for _ in range(4)]
        assert work(*(ctypes.byref(s) for s in sz)) == 0
        n_arg, n_res, n_iw, n_w = (s.value for s in sz)
        # The generated code may need less w than CasADi's virtual machine (f.sz_w()).
        assert (n_arg, n_res) == (f.sz_arg(), f.sz_res()) and n_w <= f.sz_w()
        self.arg = (ctypes.POINTER(ctypes.c_double) * max(1, n_arg))()
        self.res = (ctypes.POINTER(ctypes.c_double) * max(1, n_res))()
        self.iw = (ctypes.c_longlong * max(1, n_iw))()
        self.w = (ctypes.c_double * max(1, n_w))()
        self.ins = [np.zeros(f.numel_in(i)) for i in range(f.n_in())]
        self.outs = [np.zeros(f.numel_out(i)) for i in range(f.n_out())]
        for i, a in enumerate(self.ins):
            self.arg[i] = a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        for i, r in enumerate(self.outs):
            self.res[i] = r.ctypes.data_as(ctypes.POINTER(ctypes.c_double))

    def __call__(self, *args):
        for buf, a in zip(self.ins, args, strict=True):
            buf[:] = np.asarray(a, dtype=float).ravel(order="F")
        assert self.fn(self.arg, self.res, self.iw, self.w, 0) == 0
        return [o.reshape(self.f.size_out(i), order="F").copy()
                for i, o in enumerate(self.outs)]


def random_inputs(name, rng, dsa150):
    """Inputs of each exported Function around its working range, with signs of all kinds."""
    p = np.array(PRM.as_vector()) * rng.uniform(0.5, 2.0, 7)
    x_prm = np.concatenate([rng.normal(0, 0.05, 2), rng.normal(0, 0.5, 2)])
    x_prm[2] *= rng.choice([0.0, 1.0])  # include rest, where sign() and stick matter
    u_prm = [(PRM.m_a + PRM.m_b) * G + rng.normal(F_Y0, 30), rng.normal(F_Y0, 30)]
    lo, hi = np.radians(dsa150.pam.range_deg)
    alpha1 = rng.uniform(lo, hi)
    return {
        "prm_ode": [x_prm, u_prm, p],
        "prm_step": [x_prm, u_prm, p, rng.choice([1e-4, 1e-3, 5e-3])],
        "prm_linear": [p],
        "prm_transition": [p, rng.choice([1e-4, 1e-3, 5e-3])],
        "prm_advance": [x_prm, u_prm, rng.normal(0, 1, (4, 4)), rng.normal(0, 1e-3, (4, 3)),
                        rng.uniform(0, 2), rng.choice([1e-4, 1e-3, 5e-3])],
        "pam_ode": [[alpha1, rng.normal(0, 0.01), rng.normal(0, 0.5), rng.normal(0, 0.1)],
                    [rng.normal(800, 200), rng.normal(F_Y0, 30)]],
        "pam_coeffs": [alpha1],
    }[name]


ALL = ["prm_ode", "prm_step", "prm_linear", "prm_transition", "prm_advance", "pam_ode",
       "pam_coeffs"]


# ------------------------------------------------------------------------------ files and build


def test_export_writes_the_contract_files(exported):
    out, paths, lines = exported
    names = {p.relative_to(out).as_posix() for p in paths}
    expected = {"c/prm.c", "c/prm.h", "c/prm_params.h", "c/pam.c", "c/pam.h",
                *(f"{n}.casadi" for n in ALL)}
    assert expected <= names
    assert all(p.exists() for p in paths)
    assert not list(out.rglob("*.tmp")), "temporary files left behind"
    header = (out / "c" / "prm.h").read_text()
    for text in ("x = [y1, y2, y1', y2']", "u = [F_ext, F_y]",
                 "p = [m_a, K_c, D_c, F_c, m_b, K_d, D_d]", "prm_step(x, u, p, h) -> x_next",
                 "prm_linear(p)        -> A, B", "_work(casadi_int* sz_arg"):
        assert text in header
    params = (out / "c" / "prm_params.h").read_text()
    values = re.search(r"PRM_P\[7\] = \{(.*?)\};", params, re.S).group(1)
    parsed = [float(v) for v in re.findall(r"^\s*([-+0-9.eE]+)", values, re.M)]
    assert parsed == PRM.as_vector()  # repr round-trips exactly
    assert "static const double PRM_H = 0.001;" in params


@needs_gcc
@pytest.mark.parametrize("source", ["prm.c", "pam.c"])
def test_generated_c_compiles_with_strict_flags(exported, source, tmp_path):
    out, _, _ = exported
    r = subprocess.run([GCC, *STRICT_FLAGS, "-c", str(out / "c" / source), "-o",
                        str(tmp_path / "x.o")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    # The headers, with prm_params.h, must pass too (included by controller code).
    probe = tmp_path / "probe.c"
    probe.write_text('#include "prm.h"\n#include "prm_params.h"\n#include "pam.h"\n'
                     "int main(void) { return (int) (PRM_P[0] * 0.0 + PRM_H * 0.0); }\n")
    r = subprocess.run([GCC, *STRICT_FLAGS, f"-I{out / 'c'}", "-c", str(probe), "-o",
                        str(tmp_path / "probe.o")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_no_compiler_is_a_message_not_a_failure(dsa150_setup, tmp_path, monkeypatch):
    monkeypatch.setattr(export, "find_compiler", lambda: None)
    lines = []
    paths = export_all(dsa150_setup, PRM, tmp_path, log=lines.append)
    assert not (tmp_path / "libpanto_models.so").exists()
    assert any("no C compiler" in n for n in paths.notes)
    assert any("no C compiler" in m for m in lines)
    assert (tmp_path / "c" / "prm.c").exists()


def test_measured_data_config_exports_the_prm_only(tmp_path, monkeypatch):
    monkeypatch.setattr(export, "find_compiler", lambda: None)  # C build tested elsewhere
    paths = export_all(None, PRM, tmp_path)
    names = {p.name for p in paths}
    assert {"prm.c", "prm.h", "prm_params.h", "prm_step.casadi"} <= names
    assert not names & {"pam.c", "pam.h", "pam_ode.casadi", "pam_coeffs.casadi"}
    assert any("PRM only" in n for n in paths.notes)


# ------------------------------------------------------------------------ C equals Python


@pytest.mark.parametrize("name", ALL)
def test_c_equals_python_functions(lib, functions, dsa150, name):
    f = functions[name]
    cf = CFunction(lib, f)
    rng = np.random.default_rng(list(functions).index(name))
    for _ in range(50):
        args = random_inputs(name, rng, dsa150)
        ref = [np.array(o) for o in f.call([ca.DM(a) for a in args])]
        for got, want in zip(cf(*args), ref, strict=True):
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())


@pytest.mark.parametrize("name", ALL)
def test_casadi_files_load_and_reproduce(exported, functions, dsa150, name):
    out, _, _ = exported
    loaded = ca.Function.load(str(out / f"{name}.casadi"))
    f = functions[name]
    assert loaded.name_in() == f.name_in() and loaded.name_out() == f.name_out()
    rng = np.random.default_rng(7)
    for _ in range(20):
        args = [ca.DM(a) for a in random_inputs(name, rng, dsa150)]
        for a, b in zip(loaded.call(args), f.call(args), strict=True):
            np.testing.assert_array_equal(np.array(a), np.array(b))


def test_pam_ode_takes_the_raising_torque_as_input(functions, dsa150_model, dsa150):
    # With the config's own law T_ext(alpha1) fed in, and at rest in the joints (sign(0) = 0,
    # no dry friction), the exported ODE is the model's friction-free ODE.
    from panto_casadi.models.pam import raising_torque

    rng = np.random.default_rng(5)
    lo, hi = np.radians(dsa150.pam.range_deg)
    for _ in range(20):
        a1, F_y = rng.uniform(lo, hi), rng.normal(F_Y0, 30)
        x = [a1, rng.normal(0, 0.01), 0.0, 0.0]
        got = functions["pam_ode"](x, [float(raising_torque(dsa150.pam, a1)), F_y])
        np.testing.assert_allclose(np.array(got), np.array(dsa150_model.ode(x, F_y)),
                                   rtol=1e-12, atol=1e-12)


def test_pam_ode_dry_friction_opposes_the_rates(functions, dsa150_model, dsa150):
    """Away from rest the exported ODE adds dry friction that opposes each rate: its
    acceleration minus the friction-free model's is -M^-1 [mu_alpha sgn(alpha1'), F_d sgn(y')],
    with mu_alpha = sum_j T_d,j |d theta_j / d alpha1| computed here from the joint angles by
    finite differences (not from the model's friction expression)."""
    from panto_casadi.models.kinematics import constraints
    from panto_casadi.models.pam import JOINT_ANGLES, raising_torque

    a = ca.SX.sym("a")
    c = constraints(dsa150.pam, a)
    angles = ca.Function("angles", [a], [ca.vertcat(*[c[k] for k in JOINT_ANGLES])])
    j = dsa150.pam.joints
    T_d = np.array([j.joint1.dry, j.joint2.dry, j.joint3.dry, j.joint4.dry, j.joint5.dry])
    rng = np.random.default_rng(11)
    lo, hi = np.radians(dsa150.pam.range_deg)
    for _ in range(10):
        a1 = rng.uniform(lo + 0.05, hi - 0.05)
        rates = rng.choice([-1.0, 1.0], 2) * rng.uniform(0.01, 0.5, 2)
        x = [a1, rng.normal(0, 0.01), *rates]
        u = [float(raising_torque(dsa150.pam, a1)), F_Y0]
        got = np.array(functions["pam_ode"](x, u)).ravel()
        free = np.array(dsa150_model.ode(x, F_Y0)).ravel()
        h = 1e-6
        dtheta = (np.array(angles(a1 + h)) - np.array(angles(a1 - h))).ravel() / (2 * h)
        mu = np.array([T_d @ np.abs(dtheta), dsa150.pam.panhead_springs.dry])
        M = np.array(dsa150_model.mass_matrix([a1, x[1]]))
        expected = free[2:] - np.linalg.solve(M, mu * np.sign(rates))
        np.testing.assert_allclose(got[2:], expected, rtol=1e-7, atol=1e-10)
        # and the friction does negative power
        assert (mu * np.sign(rates)) @ rates > 0


# ------------------------------------------------------- prm_step against the reference


def c_trajectory(lib, prm: PRMParams, delta_Fy, t_end, h):
    """States at t = 0, h, ..., t_end from the static state (eq. 15), stepping the C prm_step."""
    step = CFunction(lib, build_prm_functions()[1])
    x = np.array([0.0, -prm.K_d * (F_Y0 + prm.m_b * G), 0.0, 0.0])
    u = [(prm.m_a + prm.m_b) * G + F_Y0, F_Y0 + delta_Fy]
    n = int(round(t_end / h))
    X = np.empty((n + 1, 4))
    X[0] = x
    for k in range(n):
        X[k + 1] = step(X[k], u, prm.as_vector(), h)[0].ravel()
    return X


def trajectory_errors(lib, prm, delta_Fy, t_end, h):
    X = c_trajectory(lib, prm, delta_Fy, t_end, h)
    _, y1, y2 = simulate_step(dataclasses.replace(TABLE2, **dataclasses.asdict(prm)),
                              delta_Fy, F_Y0, t_end, h)
    return X, y1, y2, np.abs(X[:, 0] - y1).max(), np.abs(X[:, 1] - y2).max()


def test_c_step_is_the_fitted_model(lib):
    # One discrete PRM: the exported C prm_step, stepped from the static state, gives the
    # trajectory that simulate_prm (the identification's fit and polish) computes, to rounding.
    for prm, delta_Fy in ((PRM, -20.0), (PRM.replace(F_c=5.0), -20.0), (PRM, -0.3)):
        X = c_trajectory(lib, prm, delta_Fy, 20.0, 1e-3)
        t = np.arange(X.shape[0]) * 1e-3
        y1 = simulate_prm(prm, F_Y0, delta_Fy, t, dt=1e-3)
        assert np.abs(X[:, 0] - y1).max() <= 1e-12 * np.ptp(X[:, 1])


def test_c_fast_path_equals_prm_step(lib, functions, dsa150):
    # prm_transition once, then prm_advance per step: the same numbers as prm_step.
    step, trans, adv = (CFunction(lib, functions[n])
                        for n in ("prm_step", "prm_transition", "prm_advance"))
    rng = np.random.default_rng(5)
    for _ in range(50):
        x, u, p, h = random_inputs("prm_step", rng, dsa150)
        Phi, Gam = trans(p, h)
        np.testing.assert_allclose(adv(x, u, Phi, Gam, p[3], h)[0], step(x, u, p, h)[0],
                                   rtol=1e-14, atol=1e-15)


def test_step_without_friction_matches_reference_to_fourth_order(lib):
    # Frictionless: Gauss-Legendre's error is a phase error of order (omega h)^4. At 1 ms over
    # 20 s of the -20 N step, well below 1e-4 of y1's peak-to-peak, and halving h divides it
    # by about 16 (>= 8 required, where the reference's own 1e-10 tolerance starts to show).
    prm = PRM.replace(F_c=0.0)
    _, y1, _, e1, e2 = trajectory_errors(lib, prm, -20.0, 20.0, 1e-3)
    assert e1 < 1e-4 * np.ptp(y1) and e2 < 1e-4 * np.ptp(y1)
    _, _, _, e1_half, _ = trajectory_errors(lib, prm, -20.0, 20.0, 5e-4)
    assert e1_half < e1 / 8


def test_step_with_friction_matches_reference(lib):
    # Table 2's friction, 20 s: several reversals and a final stop. Event times are first order
    # in h, so the bound is looser: 2e-4 of the peak-to-peak (measured 6.6e-5) at 1 ms.
    X, y1, _, e1, e2 = trajectory_errors(lib, PRM, -20.0, 20.0, 1e-3)
    assert e1 < 2e-4 * np.ptp(y1) and e2 < 2e-4 * np.ptp(y1)
    _, _, _, e1_half, _ = trajectory_errors(lib, PRM, -20.0, 20.0, 5e-4)
    assert e1_half < e1 / 1.5


def test_step_stops_and_then_holds_exactly(lib):
    # Strong friction (5 N): the frame slips, reverses and comes to rest within 5 s, where the
    # spring force is just inside the friction band while the panhead still rings. Required:
    # the rest position agrees with the reference and, once stuck, y1 stays bit for bit (no
    # creep). The friction force is held over a step, so the velocity state of a stuck frame
    # is the step's end value of a zero-mean motion: tiny (measured 1.6e-6 m/s), not zero.
    prm = PRM.replace(F_c=5.0)
    X, y1, _, e1, _ = trajectory_errors(lib, prm, -20.0, 8.0, 1e-3)
    assert e1 < 1e-3 * np.ptp(y1)
    assert np.all(np.diff(y1[-3000:]) == 0)  # the reference is stuck over the last 3 s
    tail = X[-3000:]
    assert np.all(np.diff(tail[:, 0]) == 0.0)
    assert np.abs(tail[:, 2]).max() < 1e-5
    assert abs(tail[-1, 0] - y1[-1]) < 1e-4 * np.ptp(y1)
    assert np.ptp(tail[:, 1]) > 0  # the panhead still moves on its springs


def test_step_below_breakaway_never_moves_the_frame(lib):
    # A -0.3 N step: the panhead spring's force on m_a peaks below 2 * 0.3 N < F_c = 0.81 N,
    # so the frame stays stuck (y1 = 0 exactly) while the panhead oscillates. The panhead's
    # 5.8 Hz phase error over 5 s at 1 ms is ~1 % of its swing; the bound is 2 %.
    X, y1, y2, e1, e2 = trajectory_errors(lib, PRM, -0.3, 5.0, 1e-3)
    assert np.all(y1 == 0.0)
    assert np.all(X[:, 0] == 0.0) and np.abs(X[:, 2]).max() < 1e-6
    assert e2 < 0.02 * np.ptp(y2)


# --------------------------------------------------------------------------- example and CLI


@needs_gcc
def test_c_example_builds_and_runs(exported, tmp_path):
    if shutil.which("make") is None:
        pytest.skip("no make")
    out, _, _ = exported
    example = tmp_path / "example"
    shutil.copytree(ROOT / "examples" / "c", example)
    r = subprocess.run(["make", f"GEN={out / 'c'}"], cwd=example, capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    r = subprocess.run([str(example / "predictor")], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stderr
    rows = [line.split() for line in r.stdout.splitlines()[2:]]
    assert len(rows) == 10
    y1 = np.array([float(row[2]) for row in rows])
    assert np.all(np.isfinite(y1)) and y1.max() > 10  # the frame rises after the -20 N step


def run_cli(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "panto_casadi.export", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd)


def test_cli_missing_result_is_one_line_and_writes_nothing(tmp_path):
    missing = tmp_path / "nope" / "result.json"
    out = tmp_path / "out"
    r = run_cli(DSA150, "--out", out, "--result", missing)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and str(missing) in lines[0] and "identify" in lines[0]
    assert not out.exists()


def test_cli_help_explains_every_option():
    r = run_cli("--help")
    assert r.returncode == 0
    for opt in ("--out", "--result", "--step", "--quiet", "config"):
        assert opt in r.stdout


def test_cli_exports_from_a_result_json(tmp_path):
    result = tmp_path / "result.json"
    prm = {**dataclasses.asdict(PRM), "F_ext_N": 367.0}
    result.write_text(json.dumps({"status": "ok", "prm": prm}))
    r = run_cli(DSA150, "--out", tmp_path / "out", "--result", result, "--quiet")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "out" / "c" / "prm_params.h").exists()
    assert (tmp_path / "out" / "prm_step.casadi").exists()


@pytest.mark.parametrize("step, message", [
    ("1e9", "--step: 1e+09 s is longer than 2 s"),
    ("2.5", "--step: 2.5 s is longer than 2 s"),
    ("0", "--step: must be a finite step > 0 s"),
])
def test_cli_refuses_a_step_beyond_the_checked_scheme(tmp_path, capfd, step, message):
    # 2 s is the longest step test_prm_step_exact checks the scheme at; --step 1e9 once
    # exported a PRM_H of 1e9 s and exited 0
    result = tmp_path / "result.json"
    result.write_text(json.dumps({"status": "ok", "prm": {**dataclasses.asdict(PRM),
                                                           "F_ext_N": 367.0}}))
    out = tmp_path / "out"
    code, _, err = in_process(capfd, export_cli.main, DSA150, "--out", out, "--result", result,
                              "--step", step)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {message}"), err
    assert not out.exists()


@pytest.mark.parametrize("h", [1e9, 2.5, 0.0, float("nan")])
def test_the_library_export_refuses_a_step_the_scheme_is_not_checked_at(tmp_path, h):
    # codegen.export called as a library holds the --step bound too, before writing anything
    from panto_casadi import codegen
    from panto_casadi.errors import InputError

    with pytest.raises(InputError, match=r"^h: "):
        codegen.export(None, PRM, tmp_path / "x", h=h)
    assert not (tmp_path / "x").exists()
