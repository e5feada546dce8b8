/* TOPP-RA (Pham & Pham, T-RO 2018), reachability analysis on the interpolation
 * discretisation, for the retimer's rows (controller/retime/constraints.py):
 *
 *   at every grid point i:  a[i][r] u + b[i][r] x + c[i][r] <= 0   (r < m)
 *                           0 <= x <= xmax[i],  |u| <= ubound
 *
 * with u = s'' (constant on [s_i, s_{i+1}]) and x = s'^2; the interpolation scheme also holds
 * stage i's u against the rows at s_{i+1} with x_{i+1} = x_i + 2 delta_i u.  The same algorithm
 * as toppra's TOPPRA with its Seidel solver wrapper (backward pass: the controllable sets K_i =
 * [min, max] x over stage i's 2-D LP with x_{i+1} in K_{i+1}; forward pass: the greatest u at
 * each x_i, the next x clipped into K_{i+1}, a failed step retried from a slightly lower x),
 * here in C because toppra's per-stage Python calls cost 25-35 ms a round at 200 points.
 *
 * The 2-D LPs are solved by Seidel's incremental algorithm (the rows in a fixed pseudo-random
 * order, the box first): the optimum so far is kept while a new row holds it; else the new
 * optimum lies on that row's line, a 1-D LP over the rows before it.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define SL_TINY 1e-8
#define SL_EPS 1e-10
#define SL_MAX_TRIES 10

typedef struct {
    int n;          /* rows */
    int rest_ok;    /* every row holds at rest (u = x = 0) */
    double *al, *be, *ga; /* al u + be x <= ga */
    int *src;       /* each row's index among the stage's 2 m (-1: the next stage's bounds) */
} rows_t;

/* Rows active at the last stage's optima, tried first at the next (a warm start: the optimum
 * moves little from stage to stage, so the rest of the rows rarely need a 1-D LP). */
#define SL_HINTS 4

/* 1-D LP on the line {z : al u + be x = ga}: maximise g . z over the box and rows[0..k). */
static int lp1d_on_line(const rows_t *R, int k, double al, double be, double ga,
                        const double box[4], const double g[2], double z[2]) {
    double nn = al * al + be * be;
    double p0u = al * ga / nn, p0x = be * ga / nn; /* closest point to the origin */
    double du = -be, dx = al;                       /* direction along the line */
    double tlo = -INFINITY, thi = INFINITY;
    /* the box: ulo <= u <= uhi, xlo <= x <= xhi */
    double cu[4] = {-1.0, 1.0, 0.0, 0.0}, cx[4] = {0.0, 0.0, -1.0, 1.0};
    double cg[4] = {-box[0], box[1], -box[2], box[3]};
    for (int j = 0; j < 4 + k; j++) {
        double aj, bj, gj;
        if (j < 4) {
            aj = cu[j]; bj = cx[j]; gj = cg[j];
        } else {
            aj = R->al[j - 4]; bj = R->be[j - 4]; gj = R->ga[j - 4];
        }
        double num = gj - (aj * p0u + bj * p0x);
        double den = aj * du + bj * dx;
        double scale = fabs(aj) + fabs(bj);
        if (fabs(den) <= 1e-14 * scale * sqrt(nn)) {
            if (num < -SL_EPS * (1.0 + fabs(gj))) return 0; /* parallel and violated */
            continue;
        }
        double t = num / den;
        if (den > 0) {
            if (t < thi) thi = t;
        } else if (t > tlo) {
            tlo = t;
        }
    }
    if (tlo > thi) {
        double tol = 1e-9 * (1.0 + fabs(tlo) + fabs(thi));
        if (tlo - thi > tol) return 0;
        double mid = 0.5 * (tlo + thi);
        tlo = thi = mid;
    }
    double gd = g[0] * du + g[1] * dx;
    double t = gd > 0 ? thi : (gd < 0 ? tlo : (isfinite(tlo) ? tlo : thi));
    if (!isfinite(t)) t = isfinite(tlo) ? tlo : (isfinite(thi) ? thi : 0.0);
    z[0] = p0u + t * du;
    z[1] = p0x + t * dx;
    return 1;
}

/* maximise g . z subject to the box [ulo, uhi] x [xlo, xhi] and the rows; 1: solved. */
static int lp2d(const rows_t *R, const double box[4], const double g[2], double z[2]) {
    if (box[0] > box[1] + SL_EPS || box[2] > box[3] + SL_EPS * (1.0 + fabs(box[3]))) return 0;
    z[0] = g[0] >= 0 ? box[1] : box[0];
    z[1] = g[1] >= 0 ? box[3] : box[2];
    if (z[1] < box[2]) z[1] = box[2];
    for (int k = 0; k < R->n; k++) {
        double al = R->al[k], be = R->be[k], ga = R->ga[k];
        if (al * z[0] + be * z[1] <= ga + SL_EPS * (1.0 + fabs(ga))) continue;
        if (!lp1d_on_line(R, k, al, be, ga, box, g, z)) return 0;
    }
    return 1;
}

/* One of stage i's rows in (u, x): r < m the rows of s_i, else (interpolated) of s_{i+1}. */
static inline void stage_row(int m, const double *a, const double *b, const double *c,
                             double d, int i, int r, double *al, double *be, double *ga) {
    if (r < m) {
        *al = a[(size_t)i * m + r]; *be = b[(size_t)i * m + r]; *ga = -c[(size_t)i * m + r];
    } else {
        int rr = r - m;
        double bn = b[(size_t)(i + 1) * m + rr];
        *al = a[(size_t)(i + 1) * m + rr] + 2.0 * d * bn;
        *be = bn;
        *ga = -c[(size_t)(i + 1) * m + rr];
    }
}

/* stage i's rows (the rows of s_i and, interpolated, of s_{i+1}): the hinted ones first, then
 * the rest in perm order; 0 when a constant row is broken (infeasible). */
static int stage_rows(int m, const double *a, const double *b, const double *c,
                      const double *s, int i, const int *perm, const int *hint, int nhint,
                      rows_t *R) {
    int n = 0, rest_ok = 1;
    double d = s[i + 1] - s[i];
    for (int q = -nhint; q < 2 * m; q++) {
        int r;
        if (q < 0) {
            r = hint[q + nhint];
            if (r < 0) continue;
        } else {
            r = perm[q];
            int dup = 0;
            for (int h = 0; h < nhint; h++) dup |= hint[h] == r;
            if (dup) continue;
        }
        double al, be, ga;
        stage_row(m, a, b, c, d, i, r, &al, &be, &ga);
        if (al == 0.0 && be == 0.0) {
            if (ga < -SL_EPS) { R->n = n; return 0; } /* a constant row broken: infeasible */
            continue;
        }
        rest_ok &= ga >= 0.0;
        R->al[n] = al; R->be[n] = be; R->ga[n] = ga; R->src[n] = r; n++;
    }
    R->n = n;
    R->rest_ok = rest_ok;
    return 1;
}

/* The rows tight at z, as hints for the next stage (at most SL_HINTS / 2 of them, appended). */
static void tight_rows(const rows_t *R, const double z[2], int *hint, int *nhint) {
    int found = 0;
    for (int k = R->n - 1; k >= 0 && found < SL_HINTS / 2; k--) {
        if (R->src[k] < 0) continue;
        double r = R->al[k] * z[0] + R->be[k] * z[1] - R->ga[k];
        if (fabs(r) <= 1e-9 * (1.0 + fabs(R->ga[k]))) {
            int dup = 0;
            for (int h = 0; h < *nhint; h++) dup |= hint[h] == R->src[k];
            if (!dup) { hint[(*nhint)++] = R->src[k]; found++; }
        }
    }
}

/* Add lo <= x + 2 d u <= hi (and x_{i+1}'s own bound) as rows. */
static void add_next(rows_t *R, double d, double lo, double hi) {
    int n = R->n;
    R->al[n] = 2.0 * d; R->be[n] = 1.0; R->ga[n] = hi; R->src[n] = -1; n++;
    R->al[n] = -2.0 * d; R->be[n] = -1.0; R->ga[n] = -lo; R->src[n] = -1; n++;
    R->n = n;
}

/*
 * N: intervals (N + 1 grid points); m: rows per grid point.
 * a, b, c: (N + 1, m) row-major; xmax: (N + 1,); s: the grid (N + 1,); ubound: |u| bound;
 * x_end: x at the end (x at the start is 0).
 * Out: K (N + 1, 2), xs (N + 1,), us (N,).
 * Returns 0; -(i + 1) when the backward pass found no controllable set at stage i;
 * (i + 1) when the forward pass failed at stage i.
 */
int sl_topp_ra(int N, int m, const double *a, const double *b, const double *c,
               const double *xmax, const double *s, double ubound, double x_end,
               double *K, double *xs, double *us) {
    int cap = 2 * m + 4;
    double *buf = (double *)malloc(sizeof(double) * 3 * (size_t)cap);
    int *perm = (int *)malloc(sizeof(int) * (size_t)(2 * m));
    int *src = (int *)malloc(sizeof(int) * (size_t)cap);
    if (!buf || !perm || !src) {
        free(buf); free(perm); free(src);
        return -(N + 1);
    }
    rows_t R = {0, 1, buf, buf + cap, buf + 2 * cap, src};
    int hint[SL_HINTS], nhint = 0;
    /* a fixed pseudo-random order of the rows (Seidel's expected linear time) */
    for (int q = 0; q < 2 * m; q++) perm[q] = q;
    unsigned long long st = 0x9E3779B97F4A7C15ULL;
    for (int q = 2 * m - 1; q > 0; q--) {
        st = st * 6364136223846793005ULL + 1442695040888963407ULL;
        int j = (int)((st >> 33) % (unsigned long long)(q + 1));
        int t = perm[q]; perm[q] = perm[j]; perm[j] = t;
    }
    int ret = 0;
    K[2 * N] = x_end; K[2 * N + 1] = x_end;
    for (int i = N - 1; i >= 0; i--) {
        double d = s[i + 1] - s[i];
        if (!stage_rows(m, a, b, c, s, i, perm, hint, nhint, &R)) {
            ret = -(i + 1);
            goto done;
        }
        add_next(&R, d, K[2 * (i + 1)], K[2 * (i + 1) + 1]);
        double box[4] = {-ubound, ubound, 0.0, xmax[i]};
        double z[2];
        double gmax[2] = {-1e-9, 1.0}, gmin[2] = {1e-9, -1.0};
        nhint = 0;
        if (!lp2d(&R, box, gmax, z)) { ret = -(i + 1); goto done; }
        double hi = z[1];
        tight_rows(&R, z, hint, &nhint);
        double lo = 0.0;
        /* standing still (u = x = 0) holds every row and reaches K_{i+1}'s 0: K_i starts at 0
         * (the usual case: the retimer's budgets never go below what rest needs) */
        if (!(R.rest_ok && K[2 * (i + 1)] <= 0.0)) {
            if (!lp2d(&R, box, gmin, z)) { ret = -(i + 1); goto done; }
            lo = z[1] < 0 ? 0.0 : z[1];
            tight_rows(&R, z, hint, &nhint);
        }
        if (hi < lo) hi = lo;
        K[2 * i] = lo; K[2 * i + 1] = hi;
    }
    xs[0] = 0.0;
    if (K[0] > 1e-5) { ret = 1; goto done; }
    for (int i = 0, tries = 0; i < N;) {
        double d = s[i + 1] - s[i];
        double x = xs[i];
        if (!stage_rows(m, a, b, c, s, i, perm, hint, 0, &R)) { ret = i + 1; goto done; }
        double lo = K[2 * (i + 1)], hi = K[2 * (i + 1) + 1];
        /* 1-D LP in u at fixed x: the greatest u */
        double ulo = -ubound, uhi = ubound;
        if (d > 0) {
            double u1 = (hi - x) / (2.0 * d), u0 = (lo - x) / (2.0 * d);
            if (u1 < uhi) uhi = u1;
            if (u0 > ulo) ulo = u0;
        }
        int ok = 1;
        for (int k = 0; k < R.n && ok; k++) {
            double al = R.al[k], rhs = R.ga[k] - R.be[k] * x;
            if (fabs(al) <= 1e-300) {
                if (rhs < -SL_EPS * (1.0 + fabs(R.ga[k]))) ok = 0;
                continue;
            }
            double t = rhs / al;
            if (al > 0) {
                if (t < uhi) uhi = t;
            } else if (t > ulo) {
                ulo = t;
            }
        }
        if (ok && ulo > uhi + 1e-9 * (1.0 + fabs(uhi))) ok = 0;
        if (!ok) {
            if (tries < SL_MAX_TRIES) {
                double r1 = x - SL_TINY, r2 = 0.999 * x;
                xs[i] = r1 > r2 ? r1 : r2;
                if (xs[i] < 0) xs[i] = 0;
                tries++;
                continue;
            }
            ret = i + 1;
            goto done;
        }
        tries = 0;
        double u = uhi;
        us[i] = u;
        double xn = x + 2.0 * d * u;
        double r1 = xn - SL_TINY, r2 = 0.9999 * xn;
        xn = r1 > r2 ? r1 : r2;
        if (xn < lo) xn = lo;
        if (xn > hi) xn = hi;
        xs[i + 1] = xn;
        i++;
    }
done:
    free(buf);
    free(perm);
    free(src);
    return ret;
}
