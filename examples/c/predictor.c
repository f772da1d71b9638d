/*
 * Controller-style use of the exported PRM: a 1 kHz loop that, at every tick, advances the
 * model state with prm_step (the "plant model" of an observer or feed-forward) and predicts
 * the panhead position 20 ms ahead from it (a short MPC-like rollout).
 *
 * All work arrays are on the stack with the compile-time sizes from prm.h; nothing is
 * allocated in the loop. Build with the Makefile next to this file:
 *     make GEN=path/to/export/c && ./predictor
 *
 * Scenario: the PRM rests at its static state (eq. 15) under the contact force F_Y0; at
 * t = 0.1 s the contact force drops by 20 N (the paper's step test), at t = 1.5 s it is
 * restored. Units: SI, x = [y1, y2, y1', y2'] (m, m/s), u = [F_ext, F_y] (N).
 */
#include <stdio.h>

#include "prm.h"
#include "prm_params.h"

#ifndef F_Y0
#define F_Y0 100.0 /* static contact force [N] */
#endif
#define G 9.81     /* as in the model [m/s^2] */
#define N_TICKS 2000
#define N_AHEAD 20 /* prediction horizon in steps */

/* One step x <- prm_step(x, u, p, h), with the caller's work arrays. */
static int step(double x[4], const double u[2], casadi_int* iw, casadi_real* w) {
  const casadi_real* arg[PRM_STEP_SZ_ARG];
  casadi_real* res[PRM_STEP_SZ_RES];
  double x_next[4];
  int k;
  arg[0] = x;
  arg[1] = u;
  arg[2] = PRM_P;
  arg[3] = &PRM_H;
  res[0] = x_next;
  if (prm_step(arg, res, iw, w, 0)) return 1;
  for (k = 0; k < 4; ++k) x[k] = x_next[k];
  return 0;
}

int main(void) {
  casadi_int iw[PRM_STEP_SZ_IW];
  casadi_real w[PRM_STEP_SZ_W];
  casadi_int n_arg, n_res, n_iw, n_w;
  const double m_a = PRM_P[0], m_b = PRM_P[4], K_d = PRM_P[5];
  double x[4], u[2], xp[4];
  int i, k;

  /* The compile-time sizes must cover what the generated code asks for. */
  prm_step_work(&n_arg, &n_res, &n_iw, &n_w);
  if (n_arg > PRM_STEP_SZ_ARG || n_res > PRM_STEP_SZ_RES || n_iw > PRM_STEP_SZ_IW ||
      n_w > PRM_STEP_SZ_W) {
    fprintf(stderr, "work arrays too small\n");
    return 1;
  }

  /* Static state of eq. (15): y1 = 0, y2 = -K_d (F_y + m_b g), F_ext = (m_a + m_b) g + F_y. */
  x[0] = 0.0;
  x[1] = -K_d * (F_Y0 + m_b * G);
  x[2] = 0.0;
  x[3] = 0.0;
  u[0] = (m_a + m_b) * G + F_Y0;

  printf("PRM predictor, h = %g s, F_c = %g N\n", PRM_H, PRM_P[3]);
  printf("%8s %9s %12s %12s %14s\n", "t [s]", "F_y [N]", "y1 [mm]", "y2 [mm]",
         "y2(t+20ms) [mm]");
  for (i = 1; i <= N_TICKS; ++i) {
    double t = i * PRM_H;
    u[1] = (t > 0.1 && t <= 1.5) ? F_Y0 - 20.0 : F_Y0;
    if (step(x, u, iw, w)) return 1;
    /* Rollout from the current state with the input held: the same arrays, no allocation. */
    for (k = 0; k < 4; ++k) xp[k] = x[k];
    for (k = 0; k < N_AHEAD; ++k)
      if (step(xp, u, iw, w)) return 1;
    if (i % 200 == 0)
      printf("%8.3f %9.1f %12.4f %12.4f %14.4f\n", t, u[1], 1e3 * x[0], 1e3 * x[1],
             1e3 * xp[1]);
  }
  return 0;
}
