/*
 * The QP of one real-time iteration, built and solved in C on HPIPM's OCP interface.
 *
 * sloshless, controller/nmpc/native/rti_hpipm.c -- compiled at first use by
 * controller/nmpc/hpipm_native.py against an HPIPM + BLASFEO installation and loaded with ctypes.
 *
 * Per control tick: evaluate the CasADi-generated stage function at every shooting node (it
 * returns the dense blocks A, B, b, Q, S, R, q, r, C, D, g of the Gauss-Newton QP of that stage),
 * hand them to HPIPM stage by stage, solve with the persistent interior-point workspace and write
 * the step dw back in the layout of the multiple-shooting vector
 *     w = [x_0, u_0, x_1, u_1, ..., x_N].
 * The measured initial state is eliminated (HPIPM's stage 0 has no state): dx_0 = x0 - w_x0 is
 * folded into b_0, r_0 and the path-constraint bounds of stage 0.
 * A tick comes in two phases, as acados' real-time iteration does: sl_rti_prepare evaluates the
 * stage functions and loads the QP from the linearisation point and the parameters alone (no
 * measurement), keeping stage 0's blocks; sl_rti_feedback folds the measured state into stage 0
 * and solves (RtiSolver.solve calls the two back to back).
 * Box bounds of the state and of the input are those with a finite side; an infinite side is
 * masked out (HPIPM's bound masks), so it costs nothing.
 * All memory is allocated once in sl_rti_create; a prepare or a feedback allocates nothing.
 */
#define _POSIX_C_SOURCE 200809L /* clock_gettime */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "hpipm_d_ocp_qp.h"
#include "hpipm_d_ocp_qp_dim.h"
#include "hpipm_d_ocp_qp_ipm.h"
#include "hpipm_d_ocp_qp_sol.h"

typedef long long int casadi_int; /* CasADi's generated code uses long long (its default) */
typedef int (*casadi_fn)(const double **arg, double **res, casadi_int *iw, double *w, int mem);
typedef int (*casadi_work_fn)(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw,
                              casadi_int *sz_w);

enum { N_STAGE_OUT = 11, N_TERM_OUT = 2 };

typedef struct {
    int N, nx, nu, ng, np, nz;
    casadi_fn stage, terminal;
    const double **arg;
    double **res;
    casadi_int *iw;
    double *cw;
    /* stage blocks (column-major), reused at every node */
    double *A, *B, *b, *Q, *S, *R, *q, *r, *C, *D, *g;
    double *dx0;
    /* stage 0's blocks and linearisation point, kept by sl_rti_prepare for sl_rti_feedback */
    double *A0, *S0, *C0, *D0, *b0, *r0, *g0, *u0, *x0_lin;
    int prepared;                 /* 1 between a prepare and its feedback */
    double prepare_ms;            /* how long the last prepare took */
    int masked_prepare;           /* rows the last prepare masked (stages 1..N-1) */
    /* bounds: constant per node type; indices of the finite boxes */
    int nbx, nbu;
    int *idxbx, *idxbu;
    double *xlo, *xhi, *ulo, *uhi, *glo, *ghi; /* full vectors (nx, nu, ng) */
    double *lbm_x, *ubm_x, *lbm_u, *ubm_u, *lbm_g, *ubm_g; /* masks (1: side is finite) */
    double *lb, *ub;                                       /* scratch, max(nbx, nbu, ng) */
    double *row_lm, *row_um;      /* scratch (ng): the path rows' masks at the current node */
    int mask_redundant;           /* mask the rows no step can make active (sl_rti_create) */
    int masked;                   /* how many rows the last solve masked, all nodes */
    /* HPIPM */
    int *nx_v, *nu_v, *nbx_v, *nbu_v, *ng_v, *zero_v;
    void *mem_dim, *mem_qp, *mem_sol, *mem_arg, *mem_ws;
    struct d_ocp_qp_dim dim;
    struct d_ocp_qp qp;
    struct d_ocp_qp_sol sol;
    struct d_ocp_qp_ipm_arg ipm_arg;
    struct d_ocp_qp_ipm_ws ws;
} sl_rti;

static double now_ms(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

static void *alloc64(size_t size) {
    size_t rounded = (size + 63) / 64 * 64;
    void *p = aligned_alloc(64, rounded > 0 ? rounded : 64);
    if (p) memset(p, 0, rounded > 0 ? rounded : 64);
    return p;
}

void sl_rti_free(sl_rti *s);

/* the interior-point arguments HPIPM takes as int (the others are double) */
static int is_int_arg(const char *name) {
    static const char *ints[] = {"iter_max", "stat_max", "pred_corr", "cond_pred_corr",
                                 "itref_pred_max", "itref_corr_max", "lq_fact", "warm_start",
                                 "abs_form", "comp_res_exit", "comp_res_pred", "split_step",
                                 "var_init_scheme", "t_lam_min", "ric_alg", "comp_dual_sol_eq"};
    for (size_t i = 0; i < sizeof(ints) / sizeof(ints[0]); ++i)
        if (strcmp(name, ints[i]) == 0) return 1;
    return 0;
}

static int is_double_arg(const char *name) {
    static const char *dbls[] = {"mu0", "alpha_min", "tol_stat", "tol_eq", "tol_ineq",
                                 "tol_comp", "reg_prim", "lam_min", "t_min", "tau_min"};
    for (size_t i = 0; i < sizeof(dbls) / sizeof(dbls[0]); ++i)
        if (strcmp(name, dbls[i]) == 0) return 1;
    return 0;
}

/*
 * Create the solver.
 *   N, nx, nu, ng, np: horizon and sizes (np: parameters per node).
 *   stage, stage_work, terminal, terminal_work: the CasADi-generated functions
 *       stage(x, u, x_next, p) -> (A, B, b, Q, S, R, q, r, C, D, g), all dense;
 *       terminal(x, p) -> (Q, q).
 *   xlo, xhi (nx), ulo, uhi (nu), glo, ghi (ng): bounds, +-inf where absent.
 *   mode: HPIPM mode (0 speed_abs, 1 speed, 2 balance, 3 robust); iter_max; tol_comp (mu).
 *   mask_redundant: at each node, leave out of the QP (HPIPM's masks) every path row that no
 *       step within the input box can make active: a row independent of the state (its C row
 *       zero, as an obstacle slot beyond the clearance cap or an empty one) whose range of
 *       D du over the input box lies within its bounds. The QP's solution is the same; the
 *       interior-point method has fewer complementarity pairs to drive to zero.
 *   n_opt, opt_names, opt_values: further interior-point arguments by HPIPM's own names
 *       (d_ocp_qp_ipm_arg_set: "mu0", "warm_start", "pred_corr", ...), applied over the mode's
 *       defaults; the integer ones (is_int_arg) are rounded.
 * Returns NULL when memory runs out or an option name is unknown.
 */
sl_rti *sl_rti_create(int N, int nx, int nu, int ng, int np, void *stage, void *stage_work,
                      void *terminal, void *terminal_work, const double *xlo, const double *xhi,
                      const double *ulo, const double *uhi, const double *glo, const double *ghi,
                      int mode, int iter_max, double tol_comp, int mask_redundant, int n_opt,
                      const char *const *opt_names, const double *opt_values) {
    for (int i = 0; i < n_opt; ++i)
        if (!is_int_arg(opt_names[i]) && !is_double_arg(opt_names[i])) return NULL;
    sl_rti *s = calloc(1, sizeof(sl_rti));
    if (!s) return NULL;
    s->N = N; s->nx = nx; s->nu = nu; s->ng = ng; s->np = np; s->nz = nx + nu;
    s->mask_redundant = mask_redundant;
    s->stage = (casadi_fn)stage;
    s->terminal = (casadi_fn)terminal;

    casadi_int a1, r1, i1, w1, a2, r2, i2, w2;
    ((casadi_work_fn)stage_work)(&a1, &r1, &i1, &w1);
    ((casadi_work_fn)terminal_work)(&a2, &r2, &i2, &w2);
    s->arg = calloc((size_t)(a1 > a2 ? a1 : a2), sizeof(double *));
    s->res = calloc((size_t)(r1 > r2 ? r1 : r2), sizeof(double *));
    s->iw = calloc((size_t)(i1 > i2 ? i1 : i2) + 1, sizeof(casadi_int));
    s->cw = calloc((size_t)(w1 > w2 ? w1 : w2) + 1, sizeof(double));

    s->A = calloc((size_t)nx * nx, sizeof(double));
    s->B = calloc((size_t)nx * nu, sizeof(double));
    s->b = calloc((size_t)nx, sizeof(double));
    s->Q = calloc((size_t)nx * nx, sizeof(double));
    s->S = calloc((size_t)nu * nx, sizeof(double));
    s->R = calloc((size_t)nu * nu, sizeof(double));
    s->q = calloc((size_t)nx, sizeof(double));
    s->r = calloc((size_t)nu, sizeof(double));
    s->C = calloc((size_t)ng * nx + 1, sizeof(double));
    s->D = calloc((size_t)ng * nu + 1, sizeof(double));
    s->g = calloc((size_t)ng + 1, sizeof(double));
    s->dx0 = calloc((size_t)nx, sizeof(double));
    s->A0 = calloc((size_t)nx * nx, sizeof(double));
    s->S0 = calloc((size_t)nu * nx, sizeof(double));
    s->C0 = calloc((size_t)ng * nx + 1, sizeof(double));
    s->D0 = calloc((size_t)ng * nu + 1, sizeof(double));
    s->b0 = calloc((size_t)nx, sizeof(double));
    s->r0 = calloc((size_t)nu, sizeof(double));
    s->g0 = calloc((size_t)ng + 1, sizeof(double));
    s->u0 = calloc((size_t)nu, sizeof(double));
    s->x0_lin = calloc((size_t)nx, sizeof(double));

    int nmax = nx > nu ? nx : nu;
    nmax = nmax > ng ? nmax : ng;
    s->idxbx = calloc((size_t)nx + 1, sizeof(int));
    s->idxbu = calloc((size_t)nu + 1, sizeof(int));
    s->xlo = malloc(sizeof(double) * nx); s->xhi = malloc(sizeof(double) * nx);
    s->ulo = malloc(sizeof(double) * nu); s->uhi = malloc(sizeof(double) * nu);
    s->glo = malloc(sizeof(double) * (ng + 1)); s->ghi = malloc(sizeof(double) * (ng + 1));
    s->lbm_x = calloc((size_t)nx + 1, sizeof(double)); s->ubm_x = calloc((size_t)nx + 1, sizeof(double));
    s->lbm_u = calloc((size_t)nu + 1, sizeof(double)); s->ubm_u = calloc((size_t)nu + 1, sizeof(double));
    s->lbm_g = calloc((size_t)ng + 1, sizeof(double)); s->ubm_g = calloc((size_t)ng + 1, sizeof(double));
    s->lb = calloc((size_t)nmax + 1, sizeof(double));
    s->ub = calloc((size_t)nmax + 1, sizeof(double));
    s->row_lm = calloc((size_t)ng + 1, sizeof(double));
    s->row_um = calloc((size_t)ng + 1, sizeof(double));
    if (!s->arg || !s->res || !s->iw || !s->cw || !s->A || !s->B || !s->b || !s->Q || !s->S ||
        !s->R || !s->q || !s->r || !s->C || !s->D || !s->g || !s->dx0 || !s->idxbx ||
        !s->idxbu || !s->xlo || !s->xhi || !s->ulo || !s->uhi || !s->glo || !s->ghi ||
        !s->lbm_x || !s->ubm_x || !s->lbm_u || !s->ubm_u || !s->lbm_g || !s->ubm_g || !s->lb ||
        !s->ub || !s->row_lm || !s->row_um || !s->A0 || !s->S0 || !s->C0 || !s->D0 || !s->b0 ||
        !s->r0 || !s->g0 || !s->u0 || !s->x0_lin) {
        sl_rti_free(s);
        return NULL;
    }
    memcpy(s->xlo, xlo, sizeof(double) * nx); memcpy(s->xhi, xhi, sizeof(double) * nx);
    memcpy(s->ulo, ulo, sizeof(double) * nu); memcpy(s->uhi, uhi, sizeof(double) * nu);
    memcpy(s->glo, glo, sizeof(double) * ng); memcpy(s->ghi, ghi, sizeof(double) * ng);

    s->nbx = 0;
    for (int i = 0; i < nx; ++i) {
        if (isfinite(xlo[i]) || isfinite(xhi[i])) {
            s->lbm_x[s->nbx] = isfinite(xlo[i]) ? 1.0 : 0.0;
            s->ubm_x[s->nbx] = isfinite(xhi[i]) ? 1.0 : 0.0;
            s->idxbx[s->nbx++] = i;
        }
    }
    s->nbu = 0;
    for (int i = 0; i < nu; ++i) {
        if (isfinite(ulo[i]) || isfinite(uhi[i])) {
            s->lbm_u[s->nbu] = isfinite(ulo[i]) ? 1.0 : 0.0;
            s->ubm_u[s->nbu] = isfinite(uhi[i]) ? 1.0 : 0.0;
            s->idxbu[s->nbu++] = i;
        }
    }
    for (int i = 0; i < ng; ++i) {
        s->lbm_g[i] = isfinite(glo[i]) ? 1.0 : 0.0;
        s->ubm_g[i] = isfinite(ghi[i]) ? 1.0 : 0.0;
    }

    /* dimensions: stage 0 has no state (x0 is eliminated), stage N no input */
    s->nx_v = calloc((size_t)N + 1, sizeof(int)); s->nu_v = calloc((size_t)N + 1, sizeof(int));
    s->nbx_v = calloc((size_t)N + 1, sizeof(int)); s->nbu_v = calloc((size_t)N + 1, sizeof(int));
    s->ng_v = calloc((size_t)N + 1, sizeof(int)); s->zero_v = calloc((size_t)N + 1, sizeof(int));
    if (!s->nx_v || !s->nu_v || !s->nbx_v || !s->nbu_v || !s->ng_v || !s->zero_v) {
        sl_rti_free(s);
        return NULL;
    }
    for (int k = 0; k <= N; ++k) {
        s->nx_v[k] = k == 0 ? 0 : nx;
        s->nu_v[k] = k == N ? 0 : nu;
        s->nbx_v[k] = k == 0 ? 0 : s->nbx;
        s->nbu_v[k] = k == N ? 0 : s->nbu;
        s->ng_v[k] = k == N ? 0 : ng;
    }
    s->mem_dim = alloc64(d_ocp_qp_dim_memsize(N));
    if (!s->mem_dim) { sl_rti_free(s); return NULL; }
    d_ocp_qp_dim_create(N, &s->dim, s->mem_dim);
    d_ocp_qp_dim_set_all(s->nx_v, s->nu_v, s->nbx_v, s->nbu_v, s->ng_v, s->zero_v, s->zero_v,
                         s->zero_v, &s->dim);
    s->mem_qp = alloc64(d_ocp_qp_memsize(&s->dim));
    s->mem_sol = alloc64(d_ocp_qp_sol_memsize(&s->dim));
    s->mem_arg = alloc64(d_ocp_qp_ipm_arg_memsize(&s->dim));
    if (!s->mem_qp || !s->mem_sol || !s->mem_arg) { sl_rti_free(s); return NULL; }
    d_ocp_qp_create(&s->dim, &s->qp, s->mem_qp);
    d_ocp_qp_sol_create(&s->dim, &s->sol, s->mem_sol);
    d_ocp_qp_ipm_arg_create(&s->dim, &s->ipm_arg, s->mem_arg);
    d_ocp_qp_ipm_arg_set_default((enum hpipm_mode)mode, &s->ipm_arg);
    d_ocp_qp_ipm_arg_set_iter_max(&iter_max, &s->ipm_arg);
    d_ocp_qp_ipm_arg_set_tol_comp(&tol_comp, &s->ipm_arg);
    for (int i = 0; i < n_opt; ++i) {
        if (is_int_arg(opt_names[i])) {
            int v = (int)lround(opt_values[i]);
            d_ocp_qp_ipm_arg_set((char *)opt_names[i], &v, &s->ipm_arg);
        } else {
            double v = opt_values[i];
            d_ocp_qp_ipm_arg_set((char *)opt_names[i], &v, &s->ipm_arg);
        }
    }
    s->mem_ws = alloc64(d_ocp_qp_ipm_ws_memsize(&s->dim, &s->ipm_arg));
    if (!s->mem_ws) { sl_rti_free(s); return NULL; }
    d_ocp_qp_ipm_ws_create(&s->dim, &s->ipm_arg, &s->ws, s->mem_ws);

    for (int k = 0; k <= N; ++k) {
        if (k > 0) d_ocp_qp_set_idxbx(k, s->idxbx, &s->qp);
        if (k < N) d_ocp_qp_set_idxbu(k, s->idxbu, &s->qp);
    }
    return s;
}

void sl_rti_free(sl_rti *s) {
    if (!s) return;
    void *ptrs[] = {
        s->arg, s->res, s->iw, s->cw, s->A, s->B, s->b, s->Q, s->S, s->R, s->q, s->r, s->C, s->D,
        s->g, s->dx0, s->idxbx, s->idxbu, s->xlo, s->xhi, s->ulo, s->uhi, s->glo, s->ghi,
        s->lbm_x, s->ubm_x, s->lbm_u, s->ubm_u, s->lbm_g, s->ubm_g, s->lb, s->ub, s->row_lm,
        s->row_um, s->A0, s->S0, s->C0, s->D0, s->b0, s->r0, s->g0, s->u0, s->x0_lin, s->nx_v,
        s->nu_v, s->nbx_v, s->nbu_v, s->ng_v, s->zero_v, s->mem_dim, s->mem_qp, s->mem_sol,
        s->mem_arg, s->mem_ws,
    };
    for (size_t i = 0; i < sizeof(ptrs) / sizeof(ptrs[0]); ++i) free(ptrs[i]);
    free(s);
}

/* y += M x, M (m x n) column-major */
static void gemv_add(int m, int n, const double *M, const double *x, double *y) {
    for (int j = 0; j < n; ++j) {
        const double xj = x[j];
        const double *col = M + (size_t)j * m;
        for (int i = 0; i < m; ++i) y[i] += col[i] * xj;
    }
}

/* bounds of dw = bound - w on the finite boxes; the masked side gets 0 (unused) */
static void box_bounds(int nb, const int *idx, const double *lo, const double *hi,
                       const double *lbm, const double *ubm, const double *v, double *lb,
                       double *ub) {
    for (int i = 0; i < nb; ++i) {
        const int j = idx[i];
        lb[i] = lbm[i] > 0.0 ? lo[j] - v[j] : 0.0;
        ub[i] = ubm[i] > 0.0 ? hi[j] - v[j] : 0.0;
    }
}

/*
 * Whether path row i of the current node is redundant in the QP: independent of the state
 * step (its C row zero; check_state 0 at node 0, whose state is eliminated) and, over the input
 * box du in [ulo - u, uhi - u], lo <= D_i du <= hi on the finite sides of its bounds.
 */
static int row_redundant(const sl_rti *s, const double *C, const double *D, int i,
                         const double *u, int check_state, double lo, double hi) {
    const int ng = s->ng, nx = s->nx, nu = s->nu;
    if (check_state)
        for (int j = 0; j < nx; ++j)
            if (C[i + (size_t)j * ng] != 0.0) return 0;
    double dmin = 0.0, dmax = 0.0; /* range of D_i du over the input box */
    for (int j = 0; j < nu; ++j) {
        const double d = D[i + (size_t)j * ng];
        if (d == 0.0) continue;
        const double a = d * (s->ulo[j] - u[j]), b = d * (s->uhi[j] - u[j]);
        dmin += a < b ? a : b; /* -inf where the side is open */
        dmax += a < b ? b : a;
    }
    if (s->lbm_g[i] > 0.0 && !(dmin >= lo)) return 0;
    if (s->ubm_g[i] > 0.0 && !(dmax <= hi)) return 0;
    return 1;
}

/* the state box of node k (k >= 1) around the linearisation point xk */
static void set_state_box(sl_rti *s, int k, const double *xk) {
    box_bounds(s->nbx, s->idxbx, s->xlo, s->xhi, s->lbm_x, s->ubm_x, xk, s->lb, s->ub);
    d_ocp_qp_set_lbx(k, s->lb, &s->qp);
    d_ocp_qp_set_ubx(k, s->ub, &s->qp);
    d_ocp_qp_set_lbx_mask(k, s->lbm_x, &s->qp);
    d_ocp_qp_set_ubx_mask(k, s->ubm_x, &s->qp);
}

/*
 * The path rows of stage k (blocks C, D and values g at its linearisation point, input u):
 * bounds of the step on the finite sides, and their masks (the redundant rows masked out where
 * asked). Returns how many rows it masked.
 */
static int set_path_rows(sl_rti *s, int k, const double *C, const double *D, const double *g,
                         const double *u) {
    const int ng = s->ng;
    int masked = 0;
    for (int i = 0; i < ng; ++i) {
        s->lb[i] = s->lbm_g[i] > 0.0 ? s->glo[i] - g[i] : 0.0;
        s->ub[i] = s->ubm_g[i] > 0.0 ? s->ghi[i] - g[i] : 0.0;
    }
    d_ocp_qp_set_lg(k, s->lb, &s->qp);
    d_ocp_qp_set_ug(k, s->ub, &s->qp);
    const double *lm = s->lbm_g, *um = s->ubm_g;
    if (s->mask_redundant) {
        for (int i = 0; i < ng; ++i) {
            const int off = row_redundant(s, C, D, i, u, k > 0, s->lb[i], s->ub[i]);
            s->row_lm[i] = off ? 0.0 : s->lbm_g[i];
            s->row_um[i] = off ? 0.0 : s->ubm_g[i];
            masked += off;
        }
        lm = s->row_lm;
        um = s->row_um;
    }
    d_ocp_qp_set_lg_mask(k, lm, &s->qp);
    d_ocp_qp_set_ug_mask(k, um, &s->qp);
    return masked;
}

/*
 * The preparation phase of one RTI QP: linearise at w (n_w = N*(nx+nu) + nx) with stage
 * parameters P (np x (N+1), column-major: the parameters of node k are contiguous) and load
 * every stage of the QP but stage 0's measured-state terms, which sl_rti_feedback adds.
 * Returns 0, or -1 when a stage function failed (nothing is then prepared).
 */
int sl_rti_prepare(sl_rti *s, const double *w, const double *P) {
    const int N = s->N, nx = s->nx, nu = s->nu, ng = s->ng, np = s->np, nz = s->nz;
    const double t0 = now_ms();
    s->prepared = 0;
    s->masked_prepare = 0;
    memcpy(s->x0_lin, w, sizeof(double) * nx);

    for (int k = 0; k < N; ++k) {
        const double *xk = w + (size_t)k * nz;
        const double *uk = xk + nx;
        s->arg[0] = xk;
        s->arg[1] = uk;
        s->arg[2] = w + (size_t)(k + 1) * nz;
        s->arg[3] = P + (size_t)k * np;
        double *outs[N_STAGE_OUT] = {s->A, s->B, s->b, s->Q, s->S, s->R, s->q, s->r, s->C, s->D,
                                     s->g};
        for (int i = 0; i < N_STAGE_OUT; ++i) s->res[i] = outs[i];
        if (s->stage(s->arg, s->res, s->iw, s->cw, 0)) return -1;
        if (k == 0) {  /* kept: the measured state enters b_0, r_0 and g_0 in the feedback */
            memcpy(s->A0, s->A, sizeof(double) * nx * nx);
            memcpy(s->S0, s->S, sizeof(double) * nu * nx);
            memcpy(s->C0, s->C, sizeof(double) * ng * nx);
            memcpy(s->D0, s->D, sizeof(double) * ng * nu);
            memcpy(s->b0, s->b, sizeof(double) * nx);
            memcpy(s->r0, s->r, sizeof(double) * nu);
            memcpy(s->g0, s->g, sizeof(double) * ng);
            memcpy(s->u0, uk, sizeof(double) * nu);
        } else {
            d_ocp_qp_set_A(k, s->A, &s->qp);
            d_ocp_qp_set_Q(k, s->Q, &s->qp);
            d_ocp_qp_set_S(k, s->S, &s->qp);
            d_ocp_qp_set_q(k, s->q, &s->qp);
            if (ng > 0) d_ocp_qp_set_C(k, s->C, &s->qp);
            set_state_box(s, k, xk);
            d_ocp_qp_set_b(k, s->b, &s->qp);
            d_ocp_qp_set_r(k, s->r, &s->qp);
        }
        d_ocp_qp_set_B(k, s->B, &s->qp);
        d_ocp_qp_set_R(k, s->R, &s->qp);
        box_bounds(s->nbu, s->idxbu, s->ulo, s->uhi, s->lbm_u, s->ubm_u, uk, s->lb, s->ub);
        d_ocp_qp_set_lbu(k, s->lb, &s->qp);
        d_ocp_qp_set_ubu(k, s->ub, &s->qp);
        d_ocp_qp_set_lbu_mask(k, s->lbm_u, &s->qp);
        d_ocp_qp_set_ubu_mask(k, s->ubm_u, &s->qp);
        if (ng > 0) {
            d_ocp_qp_set_D(k, s->D, &s->qp);
            if (k > 0) s->masked_prepare += set_path_rows(s, k, s->C, s->D, s->g, uk);
        }
    }
    /* terminal node */
    const double *xN = w + (size_t)N * nz;
    s->arg[0] = xN;
    s->arg[1] = P + (size_t)N * np;
    s->res[0] = s->Q;
    s->res[1] = s->q;
    if (s->terminal(s->arg, s->res, s->iw, s->cw, 0)) return -1;
    d_ocp_qp_set_Q(N, s->Q, &s->qp);
    d_ocp_qp_set_q(N, s->q, &s->qp);
    set_state_box(s, N, xN);
    s->prepare_ms = now_ms() - t0;
    s->prepared = 1;
    return 0;
}

/*
 * The feedback phase: the measured state x0 (nx) folded into the prepared QP's stage 0, the QP
 * solved and the step dw (n_w) written; the QP stays prepared (another x0 may be fed back).
 * stats (out, 5): HPIPM status (0 converged, 1 iteration cap, 2 minimum step, 3 NaN), iterations,
 * milliseconds of the preparation, milliseconds of the feedback (stage 0 and the solve), path
 * rows masked as redundant. Returns 0, or -2 when nothing is prepared.
 */
int sl_rti_feedback(sl_rti *s, const double *x0, double *dw, double *stats) {
    const int N = s->N, nx = s->nx, nu = s->nu, ng = s->ng, nz = s->nz;
    if (!s->prepared) return -2;
    const double t1 = now_ms();
    for (int i = 0; i < nx; ++i) s->dx0[i] = x0[i] - s->x0_lin[i];
    memcpy(s->b, s->b0, sizeof(double) * nx);
    memcpy(s->r, s->r0, sizeof(double) * nu);
    memcpy(s->g, s->g0, sizeof(double) * ng);
    gemv_add(nx, nx, s->A0, s->dx0, s->b);  /* b_0 += A_0 dx_0 */
    gemv_add(nu, nx, s->S0, s->dx0, s->r);  /* r_0 += S_0 dx_0 */
    gemv_add(ng, nx, s->C0, s->dx0, s->g);  /* C_0 dx_0 moves into the bounds */
    d_ocp_qp_set_b(0, s->b, &s->qp);
    d_ocp_qp_set_r(0, s->r, &s->qp);
    s->masked = s->masked_prepare;
    if (ng > 0) s->masked += set_path_rows(s, 0, s->C0, s->D0, s->g, s->u0);
    d_ocp_qp_ipm_solve(&s->qp, &s->sol, &s->ipm_arg, &s->ws);
    int status = 0, iters = 0;
    d_ocp_qp_ipm_get_status(&s->ws, &status);
    d_ocp_qp_ipm_get_iter(&s->ws, &iters);
    const double t2 = now_ms();

    memcpy(dw, s->dx0, sizeof(double) * nx);
    for (int k = 0; k < N; ++k) {
        d_ocp_qp_sol_get_u(k, &s->sol, dw + (size_t)k * nz + nx);
        d_ocp_qp_sol_get_x(k + 1, &s->sol, dw + (size_t)(k + 1) * nz);
    }
    stats[0] = status;
    stats[1] = iters;
    stats[2] = s->prepare_ms;
    stats[3] = t2 - t1;
    stats[4] = s->masked;
    return 0;
}
