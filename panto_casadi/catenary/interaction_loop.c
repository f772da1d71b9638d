/*
 * The pantograph-catenary time loop of panto_casadi/catenary/solver.py (CatenaryStepper.step
 * and simulate's loop), in C, for P contact points.
 *
 * One call runs a range of time steps; all state lives in arrays the caller owns (the Newmark
 * history, the displacement, the slack set, the pantographs' states), so consecutive calls
 * continue one run and the caller can report progress between them. Per step:
 *
 *   1. u0 = K_eff^-1 b, b = M p + C q      the Newmark history and the base solve, in one pass
 *      of blocks (below). With Rayleigh damping C = alpha M + beta K (the catenary's) the step
 *      needs M alone: K_eff = (1 + a1 beta) K + (a0 + a1 alpha) M gives K in terms of K_eff and
 *      M, so u0 = K_eff^-1 M (p + c1 q) + gamma q, gamma = beta / (1 + a1 beta),
 *      c1 = alpha - gamma (a0 + a1 alpha): one product by M instead of two.
 *   2. per contact point i: when it enters a new element, G4_i = K_eff^-1 on the element's four
 *      DOFs (4 solves), and the columns the droppers need of it and of (K_eff^-1 B)^T are
 *      gathered; then the wire at i is w_i = wc0_i + sum_l F_l g_il (+ slack terms),
 *      with g_il = N_i^T G4_l N_l, and the droppers' elongations respond by h_l = B^T G4_l N_l
 *   3. the dropper active set: for a trial slack set S the correction tensions are
 *      T_S = T0 + sum_l F_l T1_l from (I - k_S A_SS) [T0 T1_1 ..] = [f0_S + k_S d0_S, k_S h_S];
 *      the contact forces F_i >= 0 solve the penalty law F = k_c max(0, gap0 + z(F) - w(F))
 *      (the secant/bisection of coupling.solve_contact, the same sequence of trials), one
 *      point after another until none moves (CatenaryStepper._contact's Gauss-Seidel, one pass
 *      for P = 1); S is updated to the droppers
 *      whose elongation is below their slack threshold until it repeats (at most max_iter)
 *   4. u1 = u0 + sum_l F_l G4_l N_l + sum_S T_j D_j,  p <- 4 a0 u1 - p - 2 a1 q,
 *      q <- 2 a1 u1 - q (and p + c1 q for the next step's product, in the same pass); each
 *      pantograph keeps the state of its last trial (at its final F)
 *
 * The solve. K_eff = U^T U (banded Cholesky, half-bandwidth kb) is taken by blocks of bs DOFs,
 * bs a multiple of 8 with bs >= kb (n padded to nb bs with an identity): U is then block upper
 * bidiagonal with diagonal blocks D_I and super-diagonal blocks E_I, and with A_I = D_I^-T the
 * forward sweep is y_I = A_I b_I - W_I y_{I-1}, W_I = A_I E_I^T, the back sweep
 * x_I = A_I^T y_I - Z_I x_{I+1}, Z_I = A_I^T E_{I+1}. W_I reads only the last kb entries of
 * y_{I-1} and Z_I the first kb of x_{I+1}: the recursion from block to block is kb
 * multiply-adds of vectors (the latency of a few operations per bs DOFs, where a
 * scalar sweep chains two per DOF), and everything else in a block (its share of the product
 * b, A_I b_I) does not wait for the previous block, so the processor overlaps it with the
 * recursion. A block is held in the processor's own vectors (GCC's vector extension), VW
 * doubles each: on x86-64 Linux the kernels (the sweeps, and cat_run, cat_solve, cat_column
 * around them: the part of the file after CAT_PASS) are built three times from this one
 * file, which includes itself once per instruction set: x86-64-v4 (AVX-512, VW = 8), v3
 * (AVX2 and FMA, VW = 4) and the SSE2 baseline (VW = 2), and cat_run picks the one this
 * processor runs on its first call, so the cached library moves between machines
 * (cat_run_v4 / _v3 / _v1 are each one, for tests; cat_levels says which run here).
 * Elsewhere (another processor or compiler, or -DCAT_ONE_BUILD) it is built once, VW from the
 * compiler's target (clang included). Each lane sees the same operations in the same order
 * whatever VW is, and it is compiled with -ffp-contract=off: no a*b+c becomes a fused
 * multiply-add, so the builds round alike (bit-identical results), and a result does not
 * depend on how a loop was split between vector and scalar code (the alignment of the
 * arrays it got).
 *
 * A pantograph is a CasADi-generated function (x, F, p) -> (x_next, z, res) called through its
 * pointer: x its state at the start of the step, F the contact force at the end of the step
 * [N], p its constant parameters; z the panhead displacement at the end [m, up], res a
 * convergence residual (0 for the closed-form steps) that must stay <= res_tol.
 *
 * K_eff^-1 of a point load decays along the line (the mass term 4/dt^2 M dominates K_eff), so
 * the columns G4 and D are zero beyond some distance except for subnormal numbers, whose
 * arithmetic is some hundred times slower: the loop runs with subnormals flushed to zero (x86
 * MXCSR FTZ/DAZ, restored on return; a change below 2.2e-308 in any value) and loops over each
 * column's nonzero range only (exactly the same sums then).
 *
 * Return value of cat_run: 0 done, 1 a pantograph's step failed (err_* fields say where),
 * 2 out of memory, 3 a band wider than the blocks hold (kb > bs or bs > BMAX).
 */

#ifndef CAT_PASS /* ---- the part built once ---- */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#if defined(__SSE__) || defined(__x86_64__)
#include <xmmintrin.h>
#define HAVE_MXCSR 1
#endif
/* GCC 11 is the first to know the x86-64-v3/v4 levels its per-build pragmas name */
#if defined(__GNUC__) && !defined(__clang__) && __GNUC__ >= 11 && defined(__x86_64__) \
    && defined(__linux__) && !defined(CAT_ONE_BUILD)
#define CLONES 1                  /* the kernels per instruction set, chosen at run time */
#else
#define CLONES 0
#endif
#pragma GCC diagnostic ignored "-Wpsabi"

#define AI static inline __attribute__((always_inline))
#define BU 8                      /* the block size is a multiple of BU doubles ... */
#define BMAX 32                   /* ... and at most BMAX */
#ifdef __FILE_NAME__              /* this file, for its kernels' passes */
#define CAT_SELF __FILE_NAME__
#else
#define CAT_SELF __FILE__
#endif
#define CAT_CAT_(a, b) a##b
#define CAT_CAT(a, b) CAT_CAT_(a, b)

typedef long long cint; /* casadi_int of CasADi's generated code */
typedef int (*casadi_fn)(const double **arg, double **res, cint *iw, double *w, int mem);

typedef struct {
    casadi_fn trial;             /* (x, F, p) -> (x_next, z, res) */
    cint sz_arg, sz_res, sz_iw, sz_w;
    cint nx;
    double *x;                   /* state at the start of the next step, updated per step */
    const double *p;
    double res_tol;
} Panto;

typedef struct {
    /* catenary: n DOFs, K_eff = U^T U with half-bandwidth kb, by nb blocks of bs DOFs */
    cint n, kb, bs, nb;
    const double *BA;            /* (nb, bs, bs): column c of A_I at BA[(I bs + c) bs] */
    const double *BAT;           /* (nb, bs, bs): column c of A_I^T */
    const double *BW;            /* (nb, kb, bs): column bs - kb + j of W_I */
    const double *BZ;            /* (nb, kb, bs): column j of Z_I */
    cint n_src;                  /* the forward sweep's A_I b_I, b = M p + C q, by blocks: */
    const double *FB;            /* (nb, n_src, bs + 2 kb, bs) the columns of A_I M_I and
                                    A_I C_I, M_I the rows of block I, columns I bs - kb ..
                                    I bs + bs + kb - 1 (0 outside the matrix); n_src = 1: the
                                    Rayleigh step's A_I M_I on p + c1 q */
    cint rayleigh;               /* 1: the terms are M's, on p + c1 q; u0 += gamma q */
    double gamma, c1;
    double a0, a1;               /* 4/dt^2, 2/dt */
    double *pq;                  /* Newmark history [p; q] (2n) */
    double *u;                   /* displacement (nb bs, zero beyond n) */
    /* droppers */
    cint nd;
    const cint *mw, *cw;         /* DOF of each end */
    const double *f, *c, *k;     /* static tension, damping, step stiffness k + a1 c */
    const double *thr;           /* -f / k: slack threshold of the undamped droppers */
    cint damped;
    const double *A;             /* B^T K_eff^-1 B (nd x nd) */
    const double *DT;            /* (K_eff^-1 B)^T (nd x n) */
    const cint *D_lo, *D_hi;     /* nonzero range of each row of DT (normal numbers) */
    cint max_iter;
    cint *S;                     /* slack set, ascending (nd), and its size */
    cint *nS;
    /* contact */
    cint P;
    double kc, dt;
    const cint *elem;            /* (steps + 1, P) element under each contact point */
    const cint *dofs;            /* (steps + 1, P, 4) its DOFs (a pinned one: any, weight 0) */
    const double *N;             /* (steps + 1, P, 4) Hermite weights */
    const double *gap0;          /* (steps + 1, P) static penetration [m] */
    cint *cur;                   /* (P) element whose G4 is loaded, -1 none */
    double *G4;                  /* (P, 4, nb bs) K_eff^-1 columns of the element's DOFs */
    cint *G_lo, *G_hi;           /* (P, 4) nonzero range of each */
    double *HE, *DE;             /* (P, nd, 4): G4[a][mw_j] - G4[a][cw_j] and DT[j, dof_a] */
    double *F;                   /* (P) contact forces of the last step [N] */
    Panto *panto;                /* (P) */
    /* records, row k for step k */
    cint n_sup;
    const cint *sup;             /* DOF of the contact wire at each mast */
    double *force, *panhead, *wire;   /* (steps + 1, P) */
    double *uplift;              /* (steps + 1, n_sup) */
    cint *n_slack;               /* (steps + 1) */
    /* counters and the first failure */
    cint unsettled, max_passes, uncoupled;
    cint err_step, err_panto;
    double err_res, err_F;
} Loop;

static int all_zero(const double *v, cint m)
{
    for (cint j = 0; j < m; ++j) if (v[j] != 0.0) return 0;
    return 1;
}

/* Solve the m x m system Mx X = R for nr right-hand sides (columns of R, leading dim m),
 * Gaussian elimination with partial pivoting; Mx and R are overwritten, X in R. */
static void dense_solve(double *Mx, double *R, cint m, cint nr)
{
    for (cint c = 0; c < m; ++c) {
        cint piv = c;
        for (cint r = c + 1; r < m; ++r)
            if (fabs(Mx[r * m + c]) > fabs(Mx[piv * m + c])) piv = r;
        if (piv != c) {
            for (cint j = 0; j < m; ++j) {
                double t = Mx[c * m + j]; Mx[c * m + j] = Mx[piv * m + j]; Mx[piv * m + j] = t;
            }
            for (cint j = 0; j < nr; ++j) {
                double t = R[j * m + c]; R[j * m + c] = R[j * m + piv]; R[j * m + piv] = t;
            }
        }
        for (cint r = c + 1; r < m; ++r) {
            double l = Mx[r * m + c] / Mx[c * m + c];
            if (l == 0.0) continue;
            for (cint j = c + 1; j < m; ++j) Mx[r * m + j] -= l * Mx[c * m + j];
            for (cint j = 0; j < nr; ++j) R[j * m + r] -= l * R[j * m + c];
        }
    }
    for (cint j = 0; j < nr; ++j)
        for (cint r = m - 1; r >= 0; --r) {
            double s = R[j * m + r];
            for (cint q = r + 1; q < m; ++q) s -= Mx[r * m + q] * R[j * m + q];
            R[j * m + r] = s / Mx[r * m + r];
        }
}

static int bad_blocks(const Loop *L)
{
    return L->bs % BU || L->bs < BU || L->bs > BMAX || L->kb > L->bs;
}

typedef struct {                /* one pantograph's call buffers */
    const double **arg;
    double **res;
    cint *iw;
    double *w;
    double *x_next;
    double z, r;
} Call;

/* Panhead displacement for end-of-step force F; x_next stays in the call buffers. */
static int trial(Loop *L, cint i, Call *cl, double F, cint step)
{
    Panto *pa = &L->panto[i];
    double Fv = F;
    cl->arg[0] = pa->x; cl->arg[1] = &Fv; cl->arg[2] = pa->p;
    cl->res[0] = cl->x_next; cl->res[1] = &cl->z; cl->res[2] = &cl->r;
    pa->trial(cl->arg, cl->res, cl->iw, cl->w, 0);
    if (!(cl->r <= pa->res_tol) || !isfinite(cl->z)) {
        if (L->err_step < 0) {
            L->err_step = step; L->err_panto = i; L->err_res = cl->r; L->err_F = F;
        }
        return 1;
    }
    return 0;
}

/* coupling.solve_contact: F >= 0 with F = kc max(0, gap0 + z(F) - w0 - F w1). */
static int contact(Loop *L, cint i, Call *cl, double gap0, double w0, double w1, double guess,
                   double *F_out, cint step)
{
    const double kc = L->kc, tol = 1e-10;
    const int max_iter = 60;
#define PSI(Fx, out) do { if (trial(L, i, cl, (Fx), step)) return 1; \
        (out) = (Fx) - kc * (gap0 + cl->z - w0 - (Fx) * w1); } while (0)
    double p0, p;
    PSI(0.0, p0);
    if (p0 >= 0.0) { *F_out = 0.0; return 0; }
    double lo = 0.0, hi = -p0 * (1.0 + 1e-12) + 1e-12;
    double F_prev = 0.0, p_prev = p0;
    double F = (lo < guess && guess < hi) ? guess : hi;
    for (int it = 2; it <= max_iter; ++it) {
        PSI(F, p);
        if (fabs(p) <= tol * (F > 1.0 ? F : 1.0)) { *F_out = F; return 0; }
        if (p < 0) lo = F; else hi = F;
        double F_new = (p != p_prev) ? F - p * (F - F_prev) / (p - p_prev) : lo;
        F_prev = F; p_prev = p;
        F = (lo < F_new && F_new < hi) ? F_new : 0.5 * (lo + hi);
    }
    F = 0.5 * (lo + hi);
    PSI(F, p);
    *F_out = F;
    return 0;
#undef PSI
}

/* The kernels: VW the doubles per vector, CAT_SUF the suffix of their names, CAT_BASE the pass
 * that also builds the sweeps for blocks wider than BU (for the baseline processor only). */
#define CAT_PASS 1
#if CLONES
#define VW 8
#define CAT_SUF _v4
#pragma GCC push_options
#pragma GCC target("arch=x86-64-v4")
#include CAT_SELF
#pragma GCC pop_options
#undef VW
#undef CAT_SUF
#define VW 4
#define CAT_SUF _v3
#pragma GCC push_options
#pragma GCC target("arch=x86-64-v3")
#include CAT_SELF
#pragma GCC pop_options
#undef VW
#undef CAT_SUF
#define VW 2
#define CAT_SUF _v1
#define CAT_BASE 1
#include CAT_SELF

/* The level of this processor: 4 (x86-64-v4), 3 (v3) or 1 (the baseline). */
static int level(void)
{
    static int lv = 0;
    if (!lv) {
        __builtin_cpu_init();
#if __GNUC__ >= 12
        const int v4 = __builtin_cpu_supports("x86-64-v4");
        const int v3 = __builtin_cpu_supports("x86-64-v3");
#else
        const int v3 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")
                       && __builtin_cpu_supports("bmi") && __builtin_cpu_supports("bmi2");
        const int v4 = v3 && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl")
                       && __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512dq")
                       && __builtin_cpu_supports("avx512cd");
#endif
        lv = v4 ? 4 : v3 ? 3 : 1;
    }
    return lv;
}

/* Bit l set: cat_run_vl runs on this processor (bit 0: a single build, no such entries). */
int cat_levels(void)
{
    const int lv = level();
    return 2 | (lv >= 3 ? 8 : 0) | (lv >= 4 ? 16 : 0);
}

#define CAT_PICK(f, args) \
    switch (level()) { case 4: return f##_v4 args; case 3: return f##_v3 args; \
                       default: return f##_v1 args; }
int cat_run(Loop *L, cint k_begin, cint k_end) { CAT_PICK(cat_run, (L, k_begin, k_end)) }
int cat_solve(const Loop *L, double *x) { CAT_PICK(cat_solve, (L, x)) }
int cat_column(const Loop *L, double *x, cint first, cint *lo, cint *hi)
{
    CAT_PICK(cat_column, (L, x, first, lo, hi))
}
#else
#if defined(__AVX512F__)
#define VW 8
#elif defined(__AVX__)
#define VW 4
#else
#define VW 2
#endif
#define CAT_SUF
#define CAT_BASE 1
#include CAT_SELF
int cat_levels(void) { return 1; }
#endif

#else /* ---- CAT_PASS: the kernels, once per instruction set ---- */

/* Every name defined here carries the pass's suffix (fwd is fwd_v4 in the AVX-512 pass...). */
#define recur CAT_CAT(recur, CAT_SUF)
#define recur1 CAT_CAT(recur1, CAT_SUF)
#define block_mv CAT_CAT(block_mv, CAT_SUF)
#define advance CAT_CAT(advance, CAT_SUF)
#define fwd CAT_CAT(fwd, CAT_SUF)
#define bwd CAT_CAT(bwd, CAT_SUF)
#define unit_solve CAT_CAT(unit_solve, CAT_SUF)
#define base_solve CAT_CAT(base_solve, CAT_SUF)
#define column_solve CAT_CAT(column_solve, CAT_SUF)
#define cat_run CAT_CAT(cat_run, CAT_SUF)
#define cat_solve CAT_CAT(cat_solve, CAT_SUF)
#define cat_column CAT_CAT(cat_column, CAT_SUF)
#define vd CAT_CAT(vd, CAT_SUF)
#define vi CAT_CAT(vi, CAT_SUF)
#define ld CAT_CAT(ld, CAT_SUF)

#define NS (BU / VW)                 /* vectors per BU doubles */
#define NVMAX (BMAX / VW)            /* vectors per block at most */
typedef double vd __attribute__((vector_size(VW * sizeof(double))));
typedef long long vi __attribute__((vector_size(VW * sizeof(long long))));

AI vd ld(const double *p) { vd v; memcpy(&v, p, sizeof v); return v; }
#undef st
#define st(p, v) do { vd st_ = (v); memcpy((p), &st_, sizeof st_); } while (0)

/* The sweeps take NV as a constant 1 (blocks of BU = 8 DOFs, the blocks of a catenary's band,
 * kb <= 8: everything unrolls and the recursion stays in registers) or 0 (the block size read
 * from L->bs at run time, any bs <= BMAX); nv the vectors per block. */
#define NVS(NV) ((NV) ? NS : (int)(L->bs / VW))

/* The recursion's kb multiply-adds, t - sum_j C_j prev_j, C_j the columns (bs each) at C:
 * in two interleaved sums (even and odd j), which halves the chain of dependent operations. */
AI void recur(vd *t, const double *C, const double *prev, cint kb, int nv)
{
    const int bs = VW * nv;
    vd o[NVMAX];
    for (int s = 0; s < nv; ++s) o[s] = (vd){0};
    for (cint j = 0; j + 1 < kb; j += 2)
        for (int s = 0; s < nv; ++s) {
            t[s] -= ld(C + j * bs + s * VW) * prev[j];
            o[s] += ld(C + (j + 1) * bs + s * VW) * prev[j + 1];
        }
    if (kb & 1)
        for (int s = 0; s < nv; ++s) t[s] -= ld(C + (kb - 1) * bs + s * VW) * prev[kb - 1];
    for (int s = 0; s < nv; ++s) t[s] -= o[s];
}

/* The same for a block of BU DOFs with the previous block in registers (pv, NS vectors):
 * prev_j is its lane first + j, broadcast by a permutation (a store and reloads would wait
 * for the store). The loop runs over the BU lanes, so that every permutation is a constant
 * one (which each instruction set has an instruction for); the two sums split by the lane's
 * parity, as in recur. */
AI void recur1(vd *t, const double *C, const vd *pv, cint first, cint kb)
{
    vd o[NS];
    for (int s = 0; s < NS; ++s) o[s] = (vd){0};
    for (int l = 0; l < BU; ++l) {
        const cint j = l - first;
        if (j < 0 || j >= kb) continue;
#ifdef __clang__                          /* no __builtin_shuffle: the lane, splat */
        const vd b = (vd){0} + pv[l / VW][l % VW];
#else
        const vd b = __builtin_shuffle(pv[l / VW], (vi){0} + (l % VW));
#endif
        for (int s = 0; s < NS; ++s) {
            const vd c = ld(C + j * BU + s * VW) * b;
            if (l & 1) o[s] += c; else t[s] -= c;
        }
    }
    for (int s = 0; s < NS; ++s) t[s] -= o[s];
}

/* t = sum_c Ab_c x[c], c < m (Ab the columns, bs each), in four interleaved sums (sum q
 * takes the columns c = q mod 4; the loop steps by four, so that the sums stay in registers) */
AI void block_mv(vd *t, const double *Ab, const double *x, cint m, int nv)
{
    const int bs = VW * nv;
    vd a0[NVMAX], a1[NVMAX], a2[NVMAX], a3[NVMAX];
    for (int s = 0; s < nv; ++s) a0[s] = a1[s] = a2[s] = a3[s] = (vd){0};
    cint c = 0;
    for (; c + 3 < m; c += 4)
        for (int s = 0; s < nv; ++s) {
            a0[s] += ld(Ab + c * bs + s * VW) * x[c];
            a1[s] += ld(Ab + (c + 1) * bs + s * VW) * x[c + 1];
            a2[s] += ld(Ab + (c + 2) * bs + s * VW) * x[c + 2];
            a3[s] += ld(Ab + (c + 3) * bs + s * VW) * x[c + 3];
        }
    for (int s = 0; s < nv; ++s) {
        if (c < m) a0[s] += ld(Ab + c * bs + s * VW) * x[c];
        if (c + 1 < m) a1[s] += ld(Ab + (c + 1) * bs + s * VW) * x[c + 1];
        if (c + 2 < m) a2[s] += ld(Ab + (c + 2) * bs + s * VW) * x[c + 2];
        t[s] = (a0[s] + a1[s]) + (a2[s] + a3[s]);
    }
}

/* One block of a sweep: t - C prev, stored to x and kept as the next block's prev. */
AI void advance(vd *t, const double *C, double *prev, vd *pv, cint first, cint kb, double *x,
                int nv, const int NV)
{
    if (NV == 1) {
        recur1(t, C, pv, first, kb);
        for (int s = 0; s < NS; ++s) pv[s] = t[s];
    } else {
        recur(t, C, prev + first, kb, nv);
        for (int s = 0; s < nv; ++s) st(prev + s * VW, t[s]);
    }
    for (int s = 0; s < nv; ++s) st(x + s * VW, t[s]);
}

/* Forward sweep y = U^-T b in place of x. fused: A_I b_I is the history product's, by the
 * columns of FB on the padded vectors src0 (p, or p + c1 q) and src1 (q) (read only: no
 * store waits to be read back); else b is x on entry. */
AI void fwd(const Loop *L, double *x, const double *src0, const double *src1, const int NV,
            const int fused)
{
    const cint nb = L->nb, kb = L->kb, ns = L->n_src;
    const int nv = NVS(NV), bs = VW * nv;
    const cint wd = bs + 2 * kb;               /* the window of columns of a block row */
    double prev[BMAX] = {0};
    vd pv[NS] = {0};
    for (cint I = 0; I < nb; ++I) {
        vd t[NVMAX];
        if (fused) {
            vd u[NVMAX];
            const double *Fb = L->FB + I * ns * wd * bs;
            block_mv(t, Fb, src0 + I * bs - kb, wd, nv);
            if (ns > 1) {
                block_mv(u, Fb + wd * bs, src1 + I * bs - kb, wd, nv);
                for (int s = 0; s < nv; ++s) t[s] += u[s];
            }
        } else {
            block_mv(t, L->BA + I * bs * bs, x + I * bs, bs, nv);
        }
        advance(t, L->BW + I * kb * bs, prev, pv, bs - kb, kb, x + I * bs, nv, NV);
    }
}

/* Back sweep x = U^-1 y in place; with g, x + gamma g is stored (the recursion carries x). */
AI void bwd(const Loop *L, double *x, const double *g, double gamma, const int NV)
{
    const cint nb = L->nb, kb = L->kb;
    const int nv = NVS(NV), bs = VW * nv;
    double prev[BMAX] = {0}, xg[BMAX];
    vd pv[NS] = {0};
    for (cint I = nb - 1; I >= 0; --I) {
        vd t[NVMAX];
        block_mv(t, L->BAT + I * bs * bs, x + I * bs, bs, nv);
        advance(t, L->BZ + I * kb * bs, prev, pv, 0, kb, g ? xg : x + I * bs, nv, NV);
        if (g)
            for (int s = 0; s < nv; ++s)
                st(x + I * bs + s * VW, t[s] + gamma * ld(g + I * bs + s * VW));
    }
}

/* e_first <- K_eff^-1 e_first for the unit vector e_first (x zero on entry but x[first] = 1),
 * visiting only the blocks where the result is nonzero: the forward sweep stops at the first
 * block after first's whose last kb entries (all the next block reads) are exact zeros (all
 * later blocks are then zero), the back sweep at the first block before first's whose first
 * kb entries are zeros (all earlier ones are then zero: subnormals are flushed). The nonzero
 * range is [*lo, *hi). The same numbers as the full sweeps (fwd unfused, then bwd). */
AI void unit_solve(const Loop *L, double *x, cint first, cint *lo, cint *hi, const int NV)
{
    const cint nb = L->nb, kb = L->kb;
    const int nv = NVS(NV), bs = VW * nv;
    const cint I0 = first / bs;
    double prev[BMAX] = {0};
    vd pv[NS] = {0};
    cint I, top = nb - 1;
    for (I = I0; I < nb; ++I) {
        vd t[NVMAX];
        if (I == I0) block_mv(t, L->BA + I * bs * bs, x + I * bs, bs, nv);
        else for (int s = 0; s < nv; ++s) t[s] = (vd){0};
        advance(t, L->BW + I * kb * bs, prev, pv, bs - kb, kb, x + I * bs, nv, NV);
        if (I > I0 && all_zero(x + I * bs + bs - kb, kb)) { top = I; break; }
    }
    *hi = (top + 1) * bs;
    memset(prev, 0, sizeof prev);
    for (int s = 0; s < NS; ++s) pv[s] = (vd){0};
    for (I = top; I >= 0; --I) {
        vd t[NVMAX];
        if (I >= I0) block_mv(t, L->BAT + I * bs * bs, x + I * bs, bs, nv);
        else for (int s = 0; s < nv; ++s) t[s] = (vd){0};
        advance(t, L->BZ + I * kb * bs, prev, pv, 0, kb, x + I * bs, nv, NV);
        if (I < I0 && all_zero(x + I * bs, kb)) break;
    }
    *lo = (I < 0 ? 0 : I) * bs;
}

#ifdef CAT_BASE
/* The sweeps for blocks wider than BU (bands wider than 8), built in the baseline pass alone
 * and called from every pass (only the blocks of the catenaries' bands are built per
 * processor: this keeps the library's compile time down). */
static __attribute__((noinline)) void solve_any(const Loop *L, double *x, const double *src0,
                                                const double *src1, const double *g,
                                                double gamma, int fused)
{
    if (fused) fwd(L, x, src0, src1, 0, 1); else fwd(L, x, 0, 0, 0, 0);
    bwd(L, x, g, gamma, 0);
}

static __attribute__((noinline)) void unit_any(const Loop *L, double *x, cint first, cint *lo,
                                               cint *hi)
{
    unit_solve(L, x, first, lo, hi, 0);
}
#else
static void solve_any(const Loop *L, double *x, const double *src0, const double *src1,
                      const double *g, double gamma, int fused);
static void unit_any(const Loop *L, double *x, cint first, cint *lo, cint *hi);
#endif

AI void base_solve(const Loop *L, double *x, const double *src0, const double *src1,
                   const double *g, double gamma, int fused)
{
    if (L->bs == BU) {
        if (fused) fwd(L, x, src0, src1, 1, 1); else fwd(L, x, 0, 0, 1, 0);
        bwd(L, x, g, gamma, 1);
    } else {
        solve_any(L, x, src0, src1, g, gamma, fused);
    }
}

AI void column_solve(const Loop *L, double *x, cint first, cint *lo, cint *hi)
{
    if (L->bs == BU) unit_solve(L, x, first, lo, hi, 1);
    else unit_any(L, x, first, lo, hi);
}

/* x <- K_eff^-1 x (x of length nb bs, zero beyond n): the loop's solve alone, for tests. */
int cat_solve(const Loop *L, double *x)
{
    if (bad_blocks(L)) return 3;
    base_solve(L, x, 0, 0, 0, 0.0, 0);
    return 0;
}

/* x <- K_eff^-1 e_first (x zero on entry) and its nonzero range: the loop's column solve. */
int cat_column(const Loop *L, double *x, cint first, cint *lo, cint *hi)
{
    if (bad_blocks(L)) return 3;
#ifdef HAVE_MXCSR
    unsigned int csr = _mm_getcsr();
    _mm_setcsr(csr | 0x8040);
#endif
    x[first] = 1.0;
    column_solve(L, x, first, lo, hi);
#ifdef HAVE_MXCSR
    _mm_setcsr(csr);
#endif
    return 0;
}

int cat_run(Loop *L, cint k_begin, cint k_end)
{
    const cint n = L->n, nd = L->nd, P = L->P, bs = L->bs, NP = L->nb * L->bs;
    if (bad_blocks(L)) return 3;
    int status = 0;
#ifdef HAVE_MXCSR
    unsigned int csr = _mm_getcsr();
    _mm_setcsr(csr | 0x8040);   /* FTZ (bit 15) and DAZ (bit 6) */
#endif
    /* work: p, q, p + c1 q padded by bs zeros each side (the product reads up to kb beyond);
     * d0, f0, thr, dlt, TS; per point h, dc (nd each), g (P x P), wc0, T1 (nd) */
    double *u0 = L->u;               /* the step builds the new displacement in place */
    double *pad = calloc(3 * (size_t)(NP + 2 * bs), sizeof(double));
    double *vec = malloc(sizeof(double) * ((size_t)nd * (6 + 3 * P) + (size_t)P * (2 * P + 5)));
    double *Mx = malloc(sizeof(double) * ((size_t)nd * nd + 1));   /* + 1: no malloc(0) */
    cint *Snew = malloc(sizeof(cint) * (nd + 1));
    Call *calls = calloc((size_t)P, sizeof(Call));
    double *p = pad + bs, *q = p + NP + 2 * bs, *wr = q + NP + 2 * bs;
    if (!pad || !vec || !Mx || !Snew || !calls) { status = 2; goto done; }
    memcpy(p, L->pq, sizeof(double) * n);
    memcpy(q, L->pq + n, sizeof(double) * n);
    for (cint r = 0; r < n; ++r) wr[r] = p[r] + L->c1 * q[r];
    double *d0 = vec, *f0 = d0 + nd, *thr = f0 + nd, *dlt = thr + nd, *TS = dlt + nd;
    double *h = TS + nd, *dc = h + nd * P, *R = dc + nd * P;   /* R: (1 + P) x nd */
    double *g = R + nd * (1 + P), *wc0 = g + P * P, *w0 = wc0 + P, *w1 = w0 + P;
    double *Fk = w1 + P, *used = Fk + P, *Wp = used + P;   /* Wp: P x P */
    for (cint i = 0; i < P; ++i) {
        Panto *pa = &L->panto[i];
        Call *cl = &calls[i];
        cl->arg = malloc(sizeof(double *) * (pa->sz_arg > 3 ? pa->sz_arg : 3));
        cl->res = malloc(sizeof(double *) * (pa->sz_res > 3 ? pa->sz_res : 3));
        cl->iw = malloc(sizeof(cint) * (pa->sz_iw + 1));
        cl->w = malloc(sizeof(double) * (pa->sz_w + 1));
        cl->x_next = malloc(sizeof(double) * (pa->nx + 1));
        if (!cl->arg || !cl->res || !cl->iw || !cl->w || !cl->x_next) { status = 2; goto done; }
    }

    for (cint k = k_begin; k < k_end; ++k) {
        /* 1. the base solve: no contact force, no slack correction (the product and the
         * padding's zeros are written over u0 block by block) */
        if (L->rayleigh) base_solve(L, u0, wr, q, q, L->gamma, 1);
        else base_solve(L, u0, p, q, 0, 0.0, 1);
        for (cint j = 0; j < nd; ++j) {
            d0[j] = u0[L->mw[j]] - u0[L->cw[j]];
            if (L->damped) {
                f0[j] = L->f[j] - L->c[j] * (q[L->mw[j]] - q[L->cw[j]]);
                thr[j] = -f0[j] / L->k[j];
            } else {
                f0[j] = L->f[j];
                thr[j] = L->thr[j];
            }
        }
        /* 2. the contact points */
        for (cint i = 0; i < P; ++i) {
            const cint *dof = L->dofs + (k * P + i) * 4;
            const double *N = L->N + (k * P + i) * 4;
            double *G = L->G4 + i * 4 * NP;
            double *HE = L->HE + i * nd * 4, *DE = L->DE + i * nd * 4;
            if (L->elem[k * P + i] != L->cur[i]) {
                for (int a = 0; a < 4; ++a) {
                    double *col = G + a * NP;
                    cint *lo = &L->G_lo[i * 4 + a], *hi = &L->G_hi[i * 4 + a];
                    if (*hi > *lo) memset(col + *lo, 0, sizeof(double) * (*hi - *lo));
                    col[dof[a]] = 1.0;
                    column_solve(L, col, dof[a], lo, hi);
                }
                for (cint j = 0; j < nd; ++j)    /* the dropper rows the steps read */
                    for (int a = 0; a < 4; ++a) {
                        HE[j * 4 + a] = G[a * NP + L->mw[j]] - G[a * NP + L->cw[j]];
                        DE[j * 4 + a] = L->DT[j * n + dof[a]];
                    }
                L->cur[i] = L->elem[k * P + i];
            }
            double s = 0.0;
            for (int a = 0; a < 4; ++a) s += N[a] * u0[dof[a]];
            wc0[i] = s;
            for (cint j = 0; j < nd; ++j) {
                double hj = 0.0, dj = 0.0;
                for (int a = 0; a < 4; ++a) {
                    hj += N[a] * HE[j * 4 + a];
                    dj += N[a] * DE[j * 4 + a];
                }
                h[i * nd + j] = hj;
                dc[i * nd + j] = dj;
            }
        }
        for (cint i = 0; i < P; ++i) {          /* g_il = N_i^T G4_l N_l */
            const cint *dof = L->dofs + (k * P + i) * 4;
            const double *Ni = L->N + (k * P + i) * 4;
            for (cint l = 0; l < P; ++l) {
                const double *Nl = L->N + (k * P + l) * 4;
                const double *G = L->G4 + l * 4 * NP;
                double s = 0.0;
                for (int a = 0; a < 4; ++a)
                    for (int b = 0; b < 4; ++b) s += Ni[a] * G[b * NP + dof[a]] * Nl[b];
                g[i * P + l] = s;
            }
        }
        /* 3. the active set, with the contact solved for each trial set */
        cint *S = L->S, m = *L->nS, passes = 0;
        for (;;) {
            ++passes;
            if (m) {
                for (cint a = 0; a < m; ++a) {
                    cint ja = S[a];
                    for (cint b = 0; b < m; ++b)
                        Mx[a * m + b] = (a == b) - L->k[ja] * L->A[ja * nd + S[b]];
                    R[a] = f0[ja] + L->k[ja] * d0[ja];
                    for (cint l = 0; l < P; ++l) R[(1 + l) * m + a] = L->k[ja] * h[l * nd + ja];
                }
                dense_solve(Mx, R, m, 1 + P);      /* R: T0, then T1 of each point */
            }
            /* the wire at point i: w0s_i + sum_l Wp_il F_l, slack corrections included */
            for (cint i = 0; i < P; ++i) {
                const double *dci = dc + i * nd;
                double a0 = wc0[i];
                for (cint a = 0; a < m; ++a) a0 += dci[S[a]] * R[a];
                w0[i] = a0;
                for (cint l = 0; l < P; ++l) {
                    double gl = g[i * P + l];
                    for (cint a = 0; a < m; ++a) gl += dci[S[a]] * R[(1 + l) * m + a];
                    Wp[i * P + l] = gl;
                }
                Fk[i] = L->F[i];          /* every pass starts from the last step's forces */
                used[i] = NAN;
            }
            /* Gauss-Seidel over the points (CatenaryStepper._contact): point i is solved again
             * only when the others' forces moved its input by more than the tolerance */
            cint sweep;
            for (sweep = 0; sweep < 50; ++sweep) {
                int moved = 0;
                for (cint i = 0; i < P; ++i) {
                    double w0i = w0[i];
                    for (cint l = 0; l < P; ++l)
                        if (l != i) w0i += Wp[i * P + l] * Fk[l];
                    if (sweep && fabs(w0i - used[i]) * L->kc
                                 <= 1e-10 * (fabs(Fk[i]) > 1.0 ? fabs(Fk[i]) : 1.0))
                        continue;
                    if (contact(L, i, &calls[i], L->gap0[k * P + i], w0i, Wp[i * P + i],
                                L->F[i], &Fk[i], k))
                        { status = 1; goto done; }
                    used[i] = w0i;
                    moved = 1;
                }
                if (!moved || P == 1) break;
            }
            if (sweep == 50) ++L->uncoupled;
            for (cint j = 0; j < nd; ++j) {
                double s = d0[j];
                for (cint l = 0; l < P; ++l) s += Fk[l] * h[l * nd + j];
                dlt[j] = s;
            }
            for (cint a = 0; a < m; ++a) {
                double t = R[a];
                for (cint l = 0; l < P; ++l) t += Fk[l] * R[(1 + l) * m + a];
                TS[a] = t;
                const double *Arow = L->A + S[a];   /* column S[a] of A */
                for (cint j = 0; j < nd; ++j) dlt[j] += Arow[j * nd] * t;
            }
            cint mn = 0, same = 1;
            for (cint j = 0; j < nd; ++j)
                if (dlt[j] < thr[j]) Snew[mn++] = j;
            if (mn != m) same = 0;
            else for (cint a = 0; a < m; ++a) if (Snew[a] != S[a]) { same = 0; break; }
            if (same) break;
            if (passes == L->max_iter) { ++L->unsettled; break; }   /* keep the last solve */
            m = mn;
            memcpy(S, Snew, sizeof(cint) * mn);
        }
        *L->nS = m;
        if (passes > L->max_passes) L->max_passes = passes;
        /* 4. the new displacement and the Newmark update */
        for (cint l = 0; l < P; ++l) {      /* the four columns in one pass (zero outside) */
            const double *Nl = L->N + (k * P + l) * 4;
            const double *G = L->G4 + l * 4 * NP;
            const double c0 = Fk[l] * Nl[0], c1 = Fk[l] * Nl[1], c2 = Fk[l] * Nl[2],
                         c3 = Fk[l] * Nl[3];
            if (c0 == 0.0 && c1 == 0.0 && c2 == 0.0 && c3 == 0.0) continue;
            cint lo = NP, hi = 0;
            for (int a = 0; a < 4; ++a) {
                if (L->G_lo[l * 4 + a] < lo) lo = L->G_lo[l * 4 + a];
                if (L->G_hi[l * 4 + a] > hi) hi = L->G_hi[l * 4 + a];
            }
            const double *restrict g0 = G, *restrict g1 = G + NP, *restrict g2 = G + 2 * NP,
                         *restrict g3 = G + 3 * NP;
            double *restrict ur = u0;
            for (cint r = lo; r < hi; ++r)
                ur[r] = ur[r] + c0 * g0[r] + c1 * g1[r] + c2 * g2[r] + c3 * g3[r];
        }
        for (cint a = 0; a < m; ++a) {
            const double *restrict D = L->DT + S[a] * n;
            double *restrict ur = u0;
            double t = TS[a];
            for (cint r = L->D_lo[S[a]]; r < L->D_hi[S[a]]; ++r) ur[r] += t * D[r];
        }
        {
            const double a0 = 4.0 * L->a0, a1 = 2.0 * L->a1, c1 = L->c1;
            double *restrict pr = p, *restrict qr = q, *restrict wrr = wr;
            const double *restrict ur = u0;
            for (cint r = 0; r < n; ++r) {
                double pn = a0 * ur[r] - pr[r] - a1 * qr[r], qn = a1 * ur[r] - qr[r];
                pr[r] = pn;
                qr[r] = qn;
                wrr[r] = pn + c1 * qn;
            }
        }
        for (cint i = 0; i < P; ++i) {
            Panto *pa = &L->panto[i];
            memcpy(pa->x, calls[i].x_next, sizeof(double) * pa->nx);
            L->F[i] = Fk[i];
            L->force[k * P + i] = Fk[i];
            L->panhead[k * P + i] = calls[i].z;
            double wi = w0[i];
            for (cint l = 0; l < P; ++l) wi += Wp[i * P + l] * Fk[l];
            L->wire[k * P + i] = wi;
        }
        for (cint s = 0; s < L->n_sup; ++s) L->uplift[k * L->n_sup + s] = u0[L->sup[s]];
        L->n_slack[k] = m;
    }
done:
    if (pad) {
        memcpy(L->pq, p, sizeof(double) * n);
        memcpy(L->pq + n, q, sizeof(double) * n);
    }
    if (calls)
        for (cint i = 0; i < P; ++i) {
            free(calls[i].arg); free(calls[i].res); free(calls[i].iw); free(calls[i].w);
            free(calls[i].x_next);
        }
    free(calls); free(Snew); free(Mx); free(vec); free(pad);
#ifdef HAVE_MXCSR
    _mm_setcsr(csr);
#endif
    return status;
}


#undef recur
#undef recur1
#undef block_mv
#undef advance
#undef fwd
#undef bwd
#undef unit_solve
#undef base_solve
#undef column_solve
#undef cat_run
#undef cat_solve
#undef cat_column
#undef vd
#undef vi
#undef ld
#undef NS
#undef NVMAX
#undef NVS
#undef CAT_BASE
#endif /* CAT_PASS */
