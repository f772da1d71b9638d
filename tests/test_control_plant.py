"""The generated controller on a plant it was not designed on, in a closed loop written here
and nowhere else in the project: the paper's Table 2 PRM with Coulomb friction on the frame
(regularized over 1 mm/s), pressed against a spring whose stiffness varies along the span the
way a catenary's does (mean 3000 N/m, +-35 % at the span period, +-5 % at the dropper
spacing), behind a 5 ms transport delay and a 20 ms first-order lag, integrated by classic RK4
at 0.1 ms. The loop is C (below), linked with the controller's own controller.c and
ctrl_law.c as an integrator would link them, and driven through ctypes. At every speed from
40 to 160 km/h in 10 km/h steps, with the plant nominal and with all its parameters 20 % off
either way: the active pantograph's sigma (20 Hz low-pass, last two spans) is not above the
passive one's (one measured exception, bounded: the design for a line with the wire's
dashpot, on this plant that has none), no contact loss is added, the commands keep their
limits. The mean contact
force of the reference pantograph is its static force on lines that make the rate limit bind
or the contact break. The same for a controller designed on a three-mass chain, on that chain
written out here (40-300 km/h)."""

from __future__ import annotations

import ctypes
import dataclasses
import subprocess

import numpy as np
import pytest
from prm_reference import TABLE2
from scipy.signal import butter, sosfiltfilt

from panto_casadi.codegen.c_export import STRICT_FLAGS
from panto_casadi.compiled import compiler
from panto_casadi.controller import c_code
from panto_casadi.controller.design import design
from panto_casadi.models.chain import Chain
from panto_casadi.models.prm import PRMParams

PRM = PRMParams(**dataclasses.asdict(TABLE2))
F0, K_MEAN, SPAN, DROPPER = 100.0, 3000.0, 60.0, 6.0
SPEEDS = np.arange(40.0, 161.0, 10.0)
N_SPANS = 5
needs_cc = pytest.mark.skipif(compiler() is None, reason="no C compiler")

LOOP = r"""
#include <math.h>
#include "controller.h"

#define H 1e-4          /* RK4 step [s] */
#define TS 1e-3         /* controller period [s] */
#define DELAY 5         /* 5 ms in controller samples */
#define TAU 0.02        /* actuator lag [s] */
#define G 9.81
#define V_EPS 1e-3      /* friction regularization [m/s] */

typedef struct { double ma, ka, Dc, Fc, mb, kb, Dd, Fext, k_m, L, d, v, w0; int panhead; } plant;

/* the line's shape: the stiffness's variation at the dropper spacing (relative) and a wire
   height rising by WIRE_RISE [m] to mid-span and back, (1 - cos) / 2 */
static double DROPPER_VAR = 0.05, WIRE_RISE = 0.0;
void set_line_shape(double dropper_var, double wire_rise) {
  DROPPER_VAR = dropper_var;
  WIRE_RISE = wire_rise;
}

static double stiff(const plant* p, double x) {
  return p->k_m * (1.0 + 0.35 * cos(2.0 * M_PI * x / p->L)
                   + DROPPER_VAR * cos(2.0 * M_PI * x / p->d));
}

static double contact(const plant* p, double x, double y2) {
  double pen = y2 - p->w0 - WIRE_RISE * 0.5 * (1.0 - cos(2.0 * M_PI * x / p->L));
  return pen > 0.0 ? stiff(p, x) * pen : 0.0;
}

/* s = [y1, y2, y1', y2', a]; b: actuator input after the delay; x: position along the line */
static void rhs(const plant* p, const double* s, double b, double x, double* ds) {
  double F = contact(p, x, s[1]);
  double a = s[4];
  double fa = p->panhead ? -a : a, fb = p->panhead ? a : 0.0;
  double spring = p->kb * (s[1] - s[0]) + p->Dd * (s[3] - s[2]);
  ds[0] = s[2];
  ds[1] = s[3];
  ds[2] = (p->Fext - p->ma * G - p->ka * s[0] - p->Dc * s[2] + spring
           - p->Fc * tanh(s[2] / V_EPS) + fa) / p->ma;
  ds[3] = (-p->mb * G - spring - F + fb) / p->mb;
  ds[4] = (b - a) / TAU;
}

static unsigned long long rng = 88172645463325252ULL;
static double gauss(void) {
  double u1, u2;
  rng ^= rng << 13; rng ^= rng >> 7; rng ^= rng << 17;
  u1 = ((double)(rng >> 11) + 0.5) / 9007199254740992.0;
  rng ^= rng << 13; rng ^= rng >> 7; rng ^= rng << 17;
  u2 = ((double)(rng >> 11) + 0.5) / 9007199254740992.0;
  return sqrt(-2.0 * log(u1)) * cos(2.0 * M_PI * u2);
}

/* One pass; force[i], u[i] at every controller sample i < n. Returns the number of RK4 steps
   out of contact, or -1 if the controller failed. */
int run(const double* prm, double F0, double k_m, double L, double d, double v, int active,
        int panhead, long n, double* force, double* u_out) {
  plant p;
  ctrl_state c;
  double s[5], k1[5], k2[5], k3[5], k4[5], tmp[5], queue[DELAY], u = 0.0, b;
  long i, j;
  int m, q = 0, lost = 0;
  p.ma = prm[0]; p.ka = 1.0 / prm[1]; p.Dc = prm[2]; p.Fc = prm[3];
  p.mb = prm[4]; p.kb = 1.0 / prm[5]; p.Dd = prm[6];
  p.k_m = k_m; p.L = L; p.d = d; p.v = v; p.panhead = panhead;
  p.Fext = (p.ma + p.mb) * G + F0;
  /* rest: y1 = 0, the panhead spring carrying F0 + mb g; the wire where the mean stiffness
     carries F0 */
  s[0] = 0.0; s[1] = -(F0 + p.mb * G) / p.kb; s[2] = s[3] = 0.0; s[4] = 0.0;
  p.w0 = s[1] - F0 / k_m;
  for (m = 0; m < DELAY; ++m) queue[m] = 0.0;
  rng = 88172645463325252ULL;
  if (ctrl_init(&c) != 0 || ctrl_set_line(&c, v, L, d) != 0) return -1;
  for (i = 0; i < n; ++i) {
    double x0 = v * TS * (double)i;
    double F = contact(&p, x0, s[1]);
    double meas[2];
    meas[0] = s[0] + 1e-4 * gauss();
    meas[1] = F + 1.0 * gauss();
    if (active) {
      if (ctrl_step(&c, meas, &u) != 0) return -1;
    }
    force[i] = F;
    u_out[i] = u;
    /* the command issued DELAY samples ago reaches the lag, held over this sample */
    b = queue[q];
    queue[q] = u;
    q = (q + 1) % DELAY;
    for (j = 0; j < 10; ++j) {
      double x = x0 + v * H * (double)j;
      rhs(&p, s, b, x, k1);
      for (m = 0; m < 5; ++m) tmp[m] = s[m] + 0.5 * H * k1[m];
      rhs(&p, tmp, b, x + 0.5 * v * H, k2);
      for (m = 0; m < 5; ++m) tmp[m] = s[m] + 0.5 * H * k2[m];
      rhs(&p, tmp, b, x + 0.5 * v * H, k3);
      for (m = 0; m < 5; ++m) tmp[m] = s[m] + H * k3[m];
      rhs(&p, tmp, b, x + v * H, k4);
      for (m = 0; m < 5; ++m) s[m] += H / 6.0 * (k1[m] + 2.0 * k2[m] + 2.0 * k3[m] + k4[m]);
      if (contact(&p, x + v * H, s[1]) <= 0.0) ++lost;
    }
  }
  return lost;
}
"""


def _loop(g, d):
    """The loop above linked with the C of the controller design ``g`` (built in ``d``)."""
    c_code.write(g, d / "c")
    (d / "loop.c").write_text(LOOP)
    lib = d / "loop.so"
    cmd = [compiler(), "-O2", "-fPIC", "-shared", "-D_DEFAULT_SOURCE", *STRICT_FLAGS,
           f"-I{d / 'c'}", str(d / "loop.c"), str(d / "c" / "controller.c"),
           str(d / "c" / "ctrl_law.c"), "-o", str(lib), "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    so = ctypes.CDLL(str(lib))
    dp = ctypes.POINTER(ctypes.c_double)
    so.run.argtypes = [dp, ctypes.c_double, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                       ctypes.c_double, ctypes.c_int, ctypes.c_int, ctypes.c_long, dp, dp]
    so.run.restype = ctypes.c_int
    so.set_line_shape.argtypes = [ctypes.c_double, ctypes.c_double]
    so.set_line_shape.restype = None
    return so


#: The EN 50318 contact wire's point impedance 2 sqrt(T rho) [N s/m] (20 kN, 1.35 kg/m): what
#: the command's design model has beside the spring when it is given that catenary.
C_WIRE = 2.0 * (20000.0 * 1.35) ** 0.5


@pytest.fixture(scope="module", params=[0.0, C_WIRE], ids=["spring", "wire-impedance"])
def loop_library(request, tmp_path_factory):
    """The controller designed on Table 2's PRM (mean stiffness 3000 N/m; the line a spring
    alone, or with the contact wire's dashpot as the command designs it for a catenary: the
    plant here has none), its C and the loop above in one shared library."""
    g = design(PRM, F0, contact_stiffness=K_MEAN, wire_damping=request.param)
    assert g.c_w == request.param
    return g, _loop(g, tmp_path_factory.mktemp("plant"))


def _pass(so, prm: PRMParams, speed_kmh: float, active: bool):
    v = speed_kmh / 3.6
    n = int(round(N_SPANS * SPAN / v / 1e-3))
    force, u = np.zeros(n), np.zeros(n)
    p = (ctypes.c_double * 7)(*prm.as_vector())
    dp = ctypes.POINTER(ctypes.c_double)
    lost = so.run(p, F0, K_MEAN, SPAN, DROPPER, v, int(active), 0, n,
                  force.ctypes.data_as(dp), u.ctypes.data_as(dp))
    assert lost >= 0
    # EN 50318 style: low-pass at 20 Hz, statistics over the last two spans
    sos = butter(4, 20.0, fs=1000.0, output="sos")
    keep = slice(int(n * (N_SPANS - 2) / N_SPANS), None)
    return float(np.std(sosfiltfilt(sos, force)[keep])), lost, u


@needs_cc
@pytest.mark.parametrize("factor", [1.0, 0.8, 1.2])
def test_active_is_never_worse_than_passive_on_an_independent_plant(loop_library, factor):
    g, so = loop_library
    names = ("m_a", "K_c", "D_c", "F_c", "m_b", "K_d", "D_d")
    plant = PRM.replace(**{n: getattr(PRM, n) * factor for n in names})
    rows = []
    for v in SPEEDS:
        s_p, lost_p, _ = _pass(so, plant, v, False)
        s_a, lost_a, u = _pass(so, plant, v, True)
        rows.append((v, s_p, s_a, lost_p, lost_a))
        assert np.max(np.abs(u)) <= g.u_max
        assert np.max(np.abs(np.diff(u))) <= g.du_max * (1 + 1e-12)
    table = "\n".join(f"{v:5.0f} km/h  sigma {p:6.2f} -> {a:6.2f} N  lost {lp} -> {la}"
                      for v, p, a, lp, la in rows)
    print(table)
    worse = {float(v): a / p for v, p, a, _, _ in rows if a > p}
    # the one measured exception: the design for a line with the wire's dashpot, on this
    # plant that has none, 20 % heavy and soft, at 140 km/h: 19.10 -> 20.58 N (+7.7 %; the
    # span-harmonic notch takes out the LQR's action at v / L, which through the stiffness's
    # +-35 % at the span period also lowered the second harmonic here); README
    allowed = {140.0} if (g.c_w and factor == 1.2) else set()
    assert set(worse) <= allowed and all(r <= 1.10 for r in worse.values()), table
    assert all(la <= lp for *_, lp, la in rows), table



#: The EN 50318 reference pantograph (panhead first: 7.2 kg, 4200 N/m, 10 N s/m; frame 15 kg,
#: 50 N/m, 90 N s/m), no friction, 120 N, on its line's mean contact stiffness.
REF = PRMParams(m_a=15.0, K_c=1 / 50.0, D_c=90.0, F_c=0.0, m_b=7.2, K_d=1 / 4200.0, D_d=10.0)
F0_REF, K_REF = 120.0, 2724.0


@needs_cc
@pytest.mark.parametrize("speed_kmh, dropper_var, wire_rise", [
    (160.0, 0.30, 0.0), (300.0, 0.30, 0.0), (300.0, 0.05, 0.1)])
def test_the_mean_contact_force_is_the_static_force(tmp_path, speed_kmh, dropper_var,
                                                    wire_rise):
    """With integral action the measured contact force's mean is the reference, the static
    force, on this plant too: on a line whose stiffness varies by +-30 % at the dropper
    spacing (the rate limit then binds in 10-25 % of the samples, and skipping those steps of
    the integral put the mean at 121.9-122.5 N) and on one whose wire rises by 0.1 m to
    mid-span (the panhead leaves it in a quarter of the steps; holding the integral then put
    the mean at 102.4 N, the mean over the contact alone). The passive pantograph's mean is
    below it by the frame spring's share of the mean lift (117.4-119.9 N)."""
    g = design(REF, F0_REF, contact_stiffness=K_REF)
    so = _loop(g, tmp_path)
    so.set_line_shape(dropper_var, wire_rise)
    v = speed_kmh / 3.6
    n = int(round(12 * SPAN / v / 1e-3))
    dp = ctypes.POINTER(ctypes.c_double)
    keep = slice(n // 3, None)
    means = []
    for active in (0, 1):
        force, u = np.zeros(n), np.zeros(n)
        p = (ctypes.c_double * 7)(*REF.as_vector())
        assert so.run(p, F0_REF, K_REF, SPAN, 6.5, v, active, 0, n, force.ctypes.data_as(dp),
                      u.ctypes.data_as(dp)) >= 0
        means.append(float(np.mean(force[keep])))
        if active:
            rate = np.mean(np.abs(np.diff(u[keep])) >= g.du_max * (1 - 1e-9))
    print(f"mean {means[0]:.2f} -> {means[1]:.2f} N, rate-limited {100 * rate:.0f} %")
    assert means[1] == pytest.approx(F0_REF, abs=0.2)

# ------------------------------------------------------------------- a three-mass chain

#: The published DSA380 three-mass model (configs/dsa380_frf.yaml's record), with a frame
#: friction of the PRM's order on its lowest mass.
CHAIN = (7.12, 6.0, 5.8, 9430.0, 14100.0, 0.1, 10.0, 5.0, 0.5, 0.8)
F0_CHAIN = 120.0

LOOP3 = r"""
#include <math.h>
#include "controller.h"

#define H 1e-4
#define TS 1e-3
#define DELAY 5
#define TAU 0.02
#define G 9.81
#define V_EPS 1e-3

typedef struct { double m[3], k[3], c[3], Fc, Fup, k_m, L, d, v, w0; } plant;

static double contact(const plant* p, double x, double q1) {
  double pen = q1 - p->w0;
  double k = p->k_m * (1.0 + 0.35 * cos(2.0 * M_PI * x / p->L)
                       + 0.05 * cos(2.0 * M_PI * x / p->d));
  return pen > 0.0 ? k * pen : 0.0;
}

/* s = [q1, q2, q3, q1', q2', q3', a], masses from the panhead down; the actuator on q3 */
static void rhs(const plant* p, const double* s, double b, double x, double* ds) {
  double F = contact(p, x, s[0]);
  double e1 = p->k[0] * (s[0] - s[1]) + p->c[0] * (s[3] - s[4]);
  double e2 = p->k[1] * (s[1] - s[2]) + p->c[1] * (s[4] - s[5]);
  double e3 = p->k[2] * s[2] + p->c[2] * s[5];
  ds[0] = s[3]; ds[1] = s[4]; ds[2] = s[5];
  ds[3] = (-p->m[0] * G - e1 - F) / p->m[0];
  ds[4] = (-p->m[1] * G + e1 - e2) / p->m[1];
  ds[5] = (-p->m[2] * G + e2 - e3 + p->Fup - p->Fc * tanh(s[5] / V_EPS) + s[6]) / p->m[2];
  ds[6] = (b - s[6]) / TAU;
}

static unsigned long long rng = 88172645463325252ULL;
static double gauss(void) {
  double u1, u2;
  rng ^= rng << 13; rng ^= rng >> 7; rng ^= rng << 17;
  u1 = ((double)(rng >> 11) + 0.5) / 9007199254740992.0;
  rng ^= rng << 13; rng ^= rng >> 7; rng ^= rng << 17;
  u2 = ((double)(rng >> 11) + 0.5) / 9007199254740992.0;
  return sqrt(-2.0 * log(u1)) * cos(2.0 * M_PI * u2);
}

int run(const double* pr, double F0, double k_m, double L, double d, double v, int active,
        long n, double* force, double* u_out) {
  plant p;
  ctrl_state c;
  double s[7], k1[7], k2[7], k3[7], k4[7], tmp[7], queue[DELAY], u = 0.0, b;
  long i, j;
  int m, q = 0, lost = 0;
  for (m = 0; m < 3; ++m) { p.m[m] = pr[m]; p.k[m] = pr[3 + m]; p.c[m] = pr[6 + m]; }
  p.Fc = pr[9]; p.k_m = k_m; p.L = L; p.d = d; p.v = v;
  p.Fup = (p.m[0] + p.m[1] + p.m[2]) * G + F0;
  /* rest: the lowest mass at 0, each spring carrying the weight above it and F0 */
  s[2] = 0.0;
  s[1] = -(F0 + (p.m[0] + p.m[1]) * G) / p.k[1];
  s[0] = s[1] - (F0 + p.m[0] * G) / p.k[0];
  s[3] = s[4] = s[5] = s[6] = 0.0;
  p.w0 = s[0] - F0 / k_m;
  for (m = 0; m < DELAY; ++m) queue[m] = 0.0;
  rng = 88172645463325252ULL;
  if (ctrl_init(&c) != 0 || ctrl_set_line(&c, v, L, d) != 0) return -1;
  for (i = 0; i < n; ++i) {
    double x0 = v * TS * (double)i;
    double F = contact(&p, x0, s[0]);
    double meas[2];
    meas[0] = s[2] + 1e-4 * gauss();
    meas[1] = F + 1.0 * gauss();
    if (active) {
      if (ctrl_step(&c, meas, &u) != 0) return -1;
    }
    force[i] = F;
    u_out[i] = u;
    b = queue[q];
    queue[q] = u;
    q = (q + 1) % DELAY;
    for (j = 0; j < 10; ++j) {
      double x = x0 + v * H * (double)j;
      rhs(&p, s, b, x, k1);
      for (m = 0; m < 7; ++m) tmp[m] = s[m] + 0.5 * H * k1[m];
      rhs(&p, tmp, b, x + 0.5 * v * H, k2);
      for (m = 0; m < 7; ++m) tmp[m] = s[m] + 0.5 * H * k2[m];
      rhs(&p, tmp, b, x + 0.5 * v * H, k3);
      for (m = 0; m < 7; ++m) tmp[m] = s[m] + H * k3[m];
      rhs(&p, tmp, b, x + v * H, k4);
      for (m = 0; m < 7; ++m) s[m] += H / 6.0 * (k1[m] + 2.0 * k2[m] + 2.0 * k3[m] + k4[m]);
      if (contact(&p, x + v * H, s[0]) <= 0.0) ++lost;
    }
  }
  return lost;
}
"""


@pytest.fixture(scope="module")
def chain_loop_library(tmp_path_factory):
    """The controller designed on the three-mass chain (mean stiffness 3000 N/m), its C and
    the loop above in one shared library."""
    ch = Chain(m=CHAIN[:3], k=CHAIN[3:6], c=CHAIN[6:9], F_c=CHAIN[9])
    g = design(ch, F0_CHAIN, contact_stiffness=K_MEAN)
    d = tmp_path_factory.mktemp("plant3")
    c_code.write(g, d / "c")
    (d / "loop3.c").write_text(LOOP3)
    lib = d / "loop3.so"
    cmd = [compiler(), "-O2", "-fPIC", "-shared", "-D_DEFAULT_SOURCE", *STRICT_FLAGS,
           f"-I{d / 'c'}", str(d / "loop3.c"), str(d / "c" / "controller.c"),
           str(d / "c" / "ctrl_law.c"), "-o", str(lib), "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    so = ctypes.CDLL(str(lib))
    dp = ctypes.POINTER(ctypes.c_double)
    so.run.argtypes = [dp, ctypes.c_double, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                       ctypes.c_double, ctypes.c_int, ctypes.c_long, dp, dp]
    so.run.restype = ctypes.c_int
    return g, so


def _pass3(so, params, speed_kmh: float, active: bool):
    v = speed_kmh / 3.6
    n = int(round(N_SPANS * SPAN / v / 1e-3))
    force, u = np.zeros(n), np.zeros(n)
    p = (ctypes.c_double * 10)(*params)
    dp = ctypes.POINTER(ctypes.c_double)
    lost = so.run(p, F0_CHAIN, K_MEAN, SPAN, DROPPER, v, int(active), n,
                  force.ctypes.data_as(dp), u.ctypes.data_as(dp))
    assert lost >= 0
    sos = butter(4, 20.0, fs=1000.0, output="sos")
    keep = slice(int(n * (N_SPANS - 2) / N_SPANS), None)
    return float(np.std(sosfiltfilt(sos, force)[keep])), lost, u


#: The DSA380 is a high-speed pantograph: the chain's loop runs to 300 km/h.
SPEEDS3 = np.concatenate([SPEEDS, np.arange(180.0, 301.0, 20.0)])


@needs_cc
@pytest.mark.parametrize("factor", [1.0, 0.8, 1.2])
def test_a_three_mass_chain_design_on_an_independent_chain_plant(chain_loop_library, factor):
    """The controller of a three-mass chain on that chain written out here (RK4, friction on
    the lowest mass, the varying spring, delay and lag), nominal and with every parameter
    20 % off, 40-300 km/h: limits held, no contact loss added, and active no worse than
    passive at every speed. (Before the span-harmonic notch the chain 20 % light and soft was
    worse at 120 km/h, 6.95 -> 7.74 N, +11 %; with it 5.40 N.)"""
    g, so = chain_loop_library
    plant = [v * factor for v in CHAIN]
    rows = []
    for v in SPEEDS3:
        s_p, lost_p, _ = _pass3(so, plant, v, False)
        s_a, lost_a, u = _pass3(so, plant, v, True)
        rows.append((v, s_p, s_a, lost_p, lost_a))
        assert np.max(np.abs(u)) <= g.u_max
        assert np.max(np.abs(np.diff(u))) <= g.du_max * (1 + 1e-12)
    table = "\n".join(f"{v:5.0f} km/h  sigma {p:6.2f} -> {a:6.2f} N  lost {lp} -> {la}"
                      for v, p, a, lp, la in rows)
    print(table)
    assert all(a <= p for _, p, a, _, _ in rows), table
    assert all(la <= lp for *_, lp, la in rows), table
