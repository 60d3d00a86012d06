/*
 * Compiled assembly of the whole-body controller's reduced QP (pinwalk/multibody/wbc.py).
 *
 * One call does, for one tick, what WholeBodyController._write_numpy + _assemble_numpy do with
 * NumPy — the module docstring of pinwalk/multibody/wbc.py derives every step:
 *
 *   0. copy the tick's Pinocchio terms (M, h, A_G, the bias, the frame Jacobians and drifts,
 *      read through their strides: Eigen hands out column-major arrays) and the references
 *      into the workspace;
 *   1. the contact rows of (K): -J_c^T in the upper right block, the right-hand side
 *      -(J_c-dot v + K_d J_c v);
 *   2. X = K^-1 B (LU with partial pivoting, k <= 15 unknowns, na + 1 right-hand sides);
 *   3. the residual offsets r: momentum rate (bias - hdot_ref), the PD rows
 *      kp (q - q_ref) + kd v, the swing-foot rows J-dot v - (a_ref + kp (p_ref - p) + kd (v_ref - J v));
 *   4. Y = (R X + r e^T) sqrt(w), Q = Y^T Y (H = Q[:na, :na], g = Q[:na, na]), plus the
 *      load-split weights w_tau / tau_max^2 on the diagonal of H;
 *   5. the joint-limit rows' bounds on vdot from this tick's q, v (joint_bounds below, the
 *      same formula as pinwalk.multibody.wbc.joint_acceleration_bounds), then the inequality rows
 *      D (tau, 1) <= 0: D[:n2] = SelD X, D[:n2, na] -= bnd;
 *   6. the unconstrained minimiser tau = -H^-1 g (Cholesky) and the check max D (tau, 1) <= eps;
 *   7. if it holds: tau clipped to its limits (violated by at most eps), xs = X (tau, 1),
 *      hdot = A_G vdot + bias, the contact-frame point forces F xs;
 *   6b. if it does not: the active-set step (active_set_solve below) from the rows active at
 *      this layout's last constrained tick (act) - the equality-constrained KKT system of
 *      those rows solved exactly, rows added (most violated) or dropped (most negative
 *      multiplier) a few times - accepted only when every KKT condition is verified: every
 *      row D (tau, 1) <= eps, every multiplier >= 0, the stationarity residual
 *      |H tau + g + D_W^T mu|_inf <= eps + eps_rel max(|H tau|, |g|, |D_W^T mu|) (ProxSuite's
 *      own stopping test). Then tau is the QP's optimum (convex QP: KKT is sufficient) and
 *      step 7 follows; else ProxSuite.
 *
 * Every array lives in one float64 workspace per foot-mode layout, at offsets given by an int64
 * meta array (see _Layout in wbc.py, which also builds the constant blocks). Plain loops in a
 * fixed order: the same inputs give bit-identical outputs. The NumPy path computes the same
 * quantities; tests/test_wbc_kernel.py compares the two.
 *
 * Returns 1: the unconstrained minimiser is feasible (tau1, xs, hdot, fl written);
 *         2: the active-set step verified the KKT conditions (tau1, xs, hdot, fl, act, mu
 *            written);
 *         0: it is not (or H is not positive definite) - the QP as ProxSuite takes it (H, g,
 *            C, lo, up: contiguous blocks of the workspace) and X are written, the caller
 *            solves it with ProxSuite;
 *        -1: K is singular (the contact Jacobian lost rank);
 *        -2: Q or D is not finite (a non-finite input).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

#include "_dense.h"

enum {
    M_NV, M_NA, M_K, M_NR, M_OSW, M_NSW, M_NPD, M_N2, M_ND, M_NJ,
    O_K, O_B, O_X, O_R, O_r, O_sw, O_Y, O_Q, O_SelD, O_bnd, O_D, O_F, O_xs, O_hdot, O_fl,
    O_tau1, O_pdref, O_pdkp, O_pdkd, O_inp, O_scal, O_LU, O_H, O_g, O_C, O_lo, O_up, O_jl,
    O_tauw, O_act, O_mu,
    M_PDQ, /* then n_pd indices into q, n_pd indices into v, the number of contact feet nc,
              (kind, row) per contact foot (kind 0: stance sole, 1: unloading toe), and
              (row in R, offset in inp) per swing foot */
};
#define KMAX 64
#define N_IN_FEET 8  /* the feet's inequality rows (wbc.N_IN_FEET); the joint rows follow */

/* Viable bounds lb <= vdot <= ub of one joint (pinwalk.multibody.wbc.joint_acceleration_bounds: the
   velocity limit, the position limit with braking at a, never more braking than a), in the
   same floating-point operations as the NumPy reference. */
static void joint_bounds(double q, double v, double qlo, double qhi, double vmax, double a,
                         double dt, double *lb, double *ub)
{
    const double adt = a * dt, dhi = qhi - q, dlo = q - qlo;
    const double uhi = dhi >= 0.0 ? sqrt(adt * adt + 2.0 * a * dhi) - adt : dhi / dt;
    const double ulo = dlo >= 0.0 ? adt - sqrt(adt * adt + 2.0 * a * dlo) : -dlo / dt;
    double u = (vmax < uhi ? vmax : uhi) - v, l = (-vmax > ulo ? -vmax : ulo) - v;
    u = (u > -adt ? u : -adt) / dt;
    l = (l < adt ? l : adt) / dt;
    if (l > u) l = u = 0.5 * (l + u);
    *lb = l;
    *ub = u;
}

/* tau = -H^-1 g with H = Q[:n, :n], g = Q[:n, n] (Q is (n+1) x (n+1)); 0 if H is not PD. */
static int cholesky_minimiser(int n, const double *Q, double *tau, double *L)
{
    double g[KMAX];
    if (!dense_cholesky(n, Q, n + 1, L)) return 0;
    for (int i = 0; i < n; i++) g[i] = Q[i * (n + 1) + n];
    dense_cholesky_solve(n, L, g, tau);
    for (int i = 0; i < n; i++) tau[i] = -tau[i];
    return 1;
}

/* a strided float64 array (strides in elements) */
typedef struct { const double *p; Py_ssize_t s0, s1; } mat;
#define AT(m, i, j) ((m).p[(i) * (m).s0 + (j) * (m).s1])

/* Pinocchio inputs: M, nle, A_G, bias, then per contact (J, drift), per swing (J, drift, oMf);
   references: hdot_ref, then per swing (pos, vel, acc). */
/* The active-set step (6b of the header). H = Q[:n, :n] with Cholesky factor L, g = Q[:n, n],
   tu = -H^-1 g, the rows D (nD x (n+1), D_i (tau, 1) <= 0); act (nD): 1 for the rows
   predicted active (in), the verified active set (out, only on success); mu (nD): the
   multipliers (out). Working set W: solve H tau + D_W^T mu = -g, D_W (tau, 1) = 0 through
   the Schur complement S = D_W H^-1 D_W^T (Cholesky; a dependent W fails); drop the row of
   the most negative multiplier, else add the most violated row, at most max_changes times.
   Returns 1 when every KKT condition holds to (eps, eps_rel), tau written; 0 otherwise. */
static int active_set_solve(int n, int nD, const double *Q, const double *L, const double *tu,
                            const double *D, double *act, double *mu, double eps,
                            double eps_rel, int max_changes, double *tau)
{
    const int c1 = n + 1;
    int W[KMAX], m = 0;
    double Z[KMAX * KMAX], S[KMAX * KMAX], LS[KMAX * KMAX], rhs[KMAX], nu[KMAX], row[KMAX];
    for (int i = 0; i < nD && m <= n; i++)
        if (act[i] != 0.0) W[m++] = i;
    for (int change = 0; change <= max_changes; change++) {
        if (m > n) return 0;
        /* Z_a = H^-1 D_a^T, S = D_W Z^T, rhs = D_W (tu, 1) */
        for (int a = 0; a < m; a++) {
            const double *Da = D + W[a] * c1;
            dense_cholesky_solve(n, L, Da, Z + a * n);
            double r = Da[n];
            for (int c = 0; c < n; c++) r += Da[c] * tu[c];
            rhs[a] = r;
        }
        for (int a = 0; a < m; a++)
            for (int b = 0; b <= a; b++) {
                double s = 0.0;
                const double *Da = D + W[a] * c1, *Zb = Z + b * n;
                for (int c = 0; c < n; c++) s += Da[c] * Zb[c];
                S[a * m + b] = S[b * m + a] = s;
            }
        if (m > 0) {
            if (!dense_cholesky(m, S, m, LS)) return 0;
            dense_cholesky_solve(m, LS, rhs, nu);
        }
        for (int c = 0; c < n; c++) {
            double t = tu[c];
            for (int a = 0; a < m; a++) t -= nu[a] * Z[a * n + c];
            tau[c] = t;
        }
        tau[n] = 1.0;
        /* dual sign: the most negative multiplier leaves W */
        int worst = -1;
        double wv = 0.0;
        for (int a = 0; a < m; a++)
            if (nu[a] < wv) { wv = nu[a]; worst = a; }
        if (worst >= 0) {
            for (int a = worst; a < m - 1; a++) W[a] = W[a + 1];
            m--;
            continue;
        }
        /* primal feasibility: the most violated row joins W */
        worst = -1;
        wv = eps;
        for (int i = 0; i < nD; i++) {
            double s = 0.0;
            const double *Di = D + i * c1;
            for (int c = 0; c < c1; c++) s += Di[c] * tau[c];
            if (!(s <= wv)) {
                int in_w = 0;
                for (int a = 0; a < m; a++) in_w |= W[a] == i;
                if (in_w) continue;
                if (!isfinite(s)) return 0;
                wv = s;
                worst = i;
            }
        }
        if (worst >= 0) {
            W[m++] = worst;
            continue;
        }
        /* stationarity: H tau + g + D_W^T nu, to eps + eps_rel max(|H tau|, |g|, |D_W^T nu|) */
        double nh = 0.0, ng = 0.0, nd = 0.0, nr = 0.0;
        for (int c = 0; c < n; c++) {
            double ht = 0.0, dn = 0.0;
            for (int b = 0; b < n; b++) ht += Q[c * c1 + b] * tau[b];
            for (int a = 0; a < m; a++) dn += D[W[a] * c1 + c] * nu[a];
            row[c] = ht + Q[c * c1 + n] + dn;
            nh = fmax(nh, fabs(ht));
            ng = fmax(ng, fabs(Q[c * c1 + n]));
            nd = fmax(nd, fabs(dn));
            nr = fmax(nr, fabs(row[c]));
        }
        if (!(nr <= eps + eps_rel * fmax(nh, fmax(ng, nd)))) return 0;
        for (int i = 0; i < nD; i++) { act[i] = 0.0; mu[i] = 0.0; }
        for (int a = 0; a < m; a++) { act[W[a]] = 1.0; mu[W[a]] = nu[a]; }
        return 1;
    }
    return 0;
}

static int tick_impl(double *ws, const long long *meta, const double *q, const double *v,
                     const mat *in)
{
    const int nv = (int)meta[M_NV], na = (int)meta[M_NA], k = (int)meta[M_K];
    const int nr = (int)meta[M_NR], osw = (int)meta[M_OSW], nsw = (int)meta[M_NSW];
    const int npd = (int)meta[M_NPD], n2 = (int)meta[M_N2], nD = (int)meta[M_ND];
    const int c1 = na + 1;
    double *K = ws + meta[O_K], *B = ws + meta[O_B], *X = ws + meta[O_X];
    double *R = ws + meta[O_R], *r = ws + meta[O_r];
    const double *sw = ws + meta[O_sw];
    double *Y = ws + meta[O_Y], *Q = ws + meta[O_Q];
    const double *SelD = ws + meta[O_SelD];
    double *bnd = ws + meta[O_bnd];
    double *D = ws + meta[O_D];
    const double *F = ws + meta[O_F];
    double *xs = ws + meta[O_xs], *hdot = ws + meta[O_hdot], *fl = ws + meta[O_fl];
    double *tau1 = ws + meta[O_tau1];
    const double *pdref = ws + meta[O_pdref], *pdkp = ws + meta[O_pdkp];
    const double *pdkd = ws + meta[O_pdkd], *inp = ws + meta[O_inp], *scal = ws + meta[O_scal];
    double *LU = ws + meta[O_LU];
    const long long *pdq = meta + M_PDQ, *pdv = meta + M_PDQ + npd;
    const double kdc = scal[0], kps = scal[1], kds = scal[2], eps = scal[3], dt = scal[4];
    const int nj = (int)meta[M_NJ];
    const double *jl = ws + meta[O_jl], *tauw = ws + meta[O_tauw];
    if (k > KMAX || na + 1 > KMAX) return -1;
    const long long *cdesc = meta + M_PDQ + 2 * npd;
    const int nc = (int)cdesc[0];
    const long long *sdesc = cdesc + 1 + 2 * nc;
    double *inpw = ws + meta[O_inp];

    /* 0. the Pinocchio terms and references into the workspace */
    const mat M = in[0], nle = in[1], Ag = in[2], bias = in[3];
    for (int i = 0; i < nv; i++) {
        for (int j = 0; j < nv; j++) K[i * k + j] = AT(M, i, j);
        B[i * c1 + na] = -AT(nle, i, 0);
    }
    for (int c = 0; c < 3; c++) {
        for (int j = 0; j < nv; j++) R[c * k + j] = AT(Ag, 2 * c, j);
        inpw[3 + c] = AT(bias, 2 * c, 0);
    }
    int a = 4;
    for (int ci = 0; ci < nc; ci++, a += 2) {
        const int row = (int)cdesc[2 + 2 * ci], nrow = cdesc[1 + 2 * ci] == 0 ? 3 : 2;
        for (int c = 0; c < nrow; c++) {
            for (int j = 0; j < nv; j++) K[(row + c) * k + j] = AT(in[a], 2 * c, j);
            B[(row + c) * c1 + na] = AT(in[a + 1], 2 * c, 0);
        }
    }
    for (int si = 0; si < nsw; si++, a += 3) {
        const int o = (int)sdesc[2 * si], so = (int)sdesc[2 * si + 1];
        const mat H = in[a + 2];
        for (int c = 0; c < 3; c++) {
            for (int j = 0; j < nv; j++) R[(o + c) * k + j] = AT(in[a], 2 * c, j);
            inpw[so + c] = AT(in[a + 1], 2 * c, 0);
        }
        inpw[so + 3] = AT(H, 0, 3);
        inpw[so + 4] = AT(H, 2, 3);
        inpw[so + 5] = atan2(AT(H, 0, 2), AT(H, 2, 2));
    }
    for (int c = 0; c < 3; c++) inpw[c] = AT(in[a], c, 0);
    a += 1;
    for (int si = 0; si < nsw; si++, a += 3) {
        const int so = (int)sdesc[2 * si + 1];
        for (int r3 = 0; r3 < 3; r3++)
            for (int c = 0; c < 3; c++) inpw[so + 6 + 3 * r3 + c] = AT(in[a + r3], c, 0);
    }

    /* 1. contact rows: -J_c^T, rhs -(Jdot v + K_d J v) */
    for (int i = nv; i < k; i++) {
        double jv = 0.0;
        for (int j = 0; j < nv; j++) {
            jv += K[i * k + j] * v[j];
            K[j * k + i] = -K[i * k + j];
        }
        B[i * c1 + na] = -(B[i * c1 + na] + kdc * jv);
    }
    /* 2. X = K^-1 B */
    memcpy(LU, K, sizeof(double) * (size_t)(k * k));
    memcpy(X, B, sizeof(double) * (size_t)(k * c1));
    if (!dense_lu_solve(k, LU, c1, X)) return -1;
    /* 3. residual offsets (inp: href[3], bias[3], then per swing foot drift, pose, pos, vel, acc) */
    for (int c = 0; c < 3; c++) r[c] = inp[3 + c] - inp[c];
    for (int i = 0; i < npd; i++)
        r[3 + i] = pdkp[i] * (q[pdq[i]] - pdref[i]) + pdkd[i] * v[pdv[i]];
    for (int s = 0; s < nsw; s++) {
        const int o = osw + 3 * s;
        const double *in = inp + 6 + 15 * s;
        for (int c = 0; c < 3; c++) {
            double vel = 0.0;
            for (int j = 0; j < nv; j++) vel += R[(o + c) * k + j] * v[j];
            r[o + c] = in[c] - (in[12 + c] + kps * (in[6 + c] - in[3 + c])
                                + kds * (in[9 + c] - vel));
        }
    }
    /* 4. Y = (R X + r e^T) sqrt(w), Q = Y^T Y */
    for (int i = 0; i < nr; i++) {
        const double *Ri = R + i * k;
        double *Yi = Y + i * c1;
        for (int c = 0; c < c1; c++) Yi[c] = 0.0;
        for (int l = 0; l < k; l++) {
            const double a = Ri[l];
            if (a == 0.0) continue;
            const double *Xl = X + l * c1;
            for (int c = 0; c < c1; c++) Yi[c] += a * Xl[c];
        }
        Yi[na] += r[i];
        for (int c = 0; c < c1; c++) Yi[c] *= sw[i];
    }
    for (int a = 0; a < c1; a++)
        for (int b = a; b < c1; b++) {
            double s = 0.0;
            for (int i = 0; i < nr; i++) s += Y[i * c1 + a] * Y[i * c1 + b];
            Q[a * c1 + b] = Q[b * c1 + a] = s;
        }
    for (int j = 0; j < na; j++) Q[j * c1 + j] += tauw[j];  /* load split */
    /* 5. the joint-limit rows' bounds (rows N_IN_FEET + j of Sel select vdot of joint j),
       D[:n2] = SelD X - bnd e^T (the torque rows below n2 are constant) */
    for (int j = 0; j < nj; j++) {
        double lb, ub;
        joint_bounds(q[pdq[1 + j]], v[pdv[1 + j]], jl[j], jl[na + j], jl[2 * na + j],
                     jl[3 * na + j], dt, &lb, &ub);
        bnd[N_IN_FEET + j] = ub;
        bnd[n2 / 2 + N_IN_FEET + j] = -lb;
    }
    for (int i = 0; i < n2; i++) {
        double *Di = D + i * c1;
        for (int c = 0; c < c1; c++) Di[c] = 0.0;
        for (int l = 0; l < k; l++) {
            const double a = SelD[i * k + l];
            if (a == 0.0) continue;
            for (int c = 0; c < c1; c++) Di[c] += a * X[l * c1 + c];
        }
        Di[na] -= bnd[i];
    }
    /* 6. unconstrained minimiser and its feasibility */
    double chk = 0.0;
    for (int i = 0; i < c1 * c1; i++) chk += Q[i];
    for (int i = 0; i < n2 * c1; i++) chk += D[i];
    if (!isfinite(chk)) return -2;
    double Lh[KMAX * KMAX], tu[KMAX];
    const int pd = cholesky_minimiser(na, Q, tau1, Lh);
    int feasible = pd, code = 1;
    tau1[na] = 1.0;
    for (int i = 0; feasible && i < nD; i++) {
        double s = 0.0;
        for (int c = 0; c < c1; c++) s += D[i * c1 + c] * tau1[c];
        if (!(s <= eps)) feasible = 0;
    }
    if (!feasible && pd && scal[6] >= 0.0) {  /* 6b. the active-set step */
        memcpy(tu, tau1, sizeof(double) * (size_t)na);
        feasible = active_set_solve(na, nD, Q, Lh, tu, D, ws + meta[O_act], ws + meta[O_mu],
                                    eps, scal[5], (int)scal[6], tau1);
        if (!feasible) memcpy(tau1, tu, sizeof(double) * (size_t)na);
        code = 2;
    }
    if (!feasible) {  /* the QP for ProxSuite: H, g, C tau in [lo, up] (contiguous blocks) */
        double *H = ws + meta[O_H], *g = ws + meta[O_g], *C = ws + meta[O_C];
        double *lo = ws + meta[O_lo], *up = ws + meta[O_up];
        const int nin = n2 / 2;
        for (int a = 0; a < na; a++) {
            for (int b = 0; b < na; b++) H[a * na + b] = Q[a * c1 + b];
            g[a] = Q[a * c1 + na];
        }
        for (int i = 0; i < nin; i++) {
            for (int c = 0; c < na; c++) C[i * na + c] = D[i * c1 + c];
            up[i] = -D[i * c1 + na];          /* C tau <= uc - c0 */
            lo[i] = D[(nin + i) * c1 + na];   /* C tau >= lc - c0 */
        }
        return 0;
    }
    /* 7. outputs, with tau clipped to its limits (it violates them by at most eps) */
    for (int i = 0; i < na; i++) {
        const double tm = -D[(n2 + i) * c1 + na];
        if (tau1[i] > tm) tau1[i] = tm;
        else if (tau1[i] < -tm) tau1[i] = -tm;
    }
    for (int l = 0; l < k; l++) {
        double s = 0.0;
        for (int c = 0; c < c1; c++) s += X[l * c1 + c] * tau1[c];
        xs[l] = s;
    }
    for (int c = 0; c < 3; c++) {
        double s = inp[3 + c];
        for (int j = 0; j < nv; j++) s += R[c * k + j] * xs[j];
        hdot[c] = s;
    }
    for (int i = 0; i < 8; i++) {
        double s = 0.0;
        for (int l = nv; l < k; l++) s += F[i * k + l] * xs[l];
        fl[i] = s;
    }
    return code;
}

/* a C-contiguous buffer of 8-byte items: fmt "d" (float64) or "q" (int64, numpy says "l") */
static int get_buf(PyObject *o, Py_buffer *b, int writable, const char *fmt, const char *name)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(o, b, flags) != 0) return -1;
    const char *f = b->format ? b->format : "?";
    if (*f == '<' || *f == '=' || *f == '@') f++;
    int ok = b->itemsize == 8 && (strcmp(f, fmt) == 0
                                  || (fmt[0] == 'q' && (strcmp(f, "l") == 0)));
    if (!ok) {
        PyErr_Format(PyExc_TypeError, "_wbc_kernel.tick: %s must be a contiguous array of "
                     "format '%s', got '%s'", name, fmt, b->format ? b->format : "?");
        PyBuffer_Release(b);
        return -1;
    }
    return 0;
}

/* a strided float64 array of at least rows x cols (cols 0: a vector of at least rows) */
static int get_mat(PyObject *o, Py_buffer *b, mat *m, Py_ssize_t rows, Py_ssize_t cols,
                   int index)
{
    if (PyObject_GetBuffer(o, b, PyBUF_STRIDES | PyBUF_FORMAT) != 0) return -1;
    const char *f = b->format ? b->format : "?";
    if (*f == '<' || *f == '=' || *f == '@') f++;
    int ok = b->itemsize == 8 && strcmp(f, "d") == 0
             && ((cols == 0 && b->ndim == 1 && b->shape[0] >= rows)
                 || (cols > 0 && b->ndim == 2 && b->shape[0] >= rows && b->shape[1] >= cols));
    if (!ok) {
        PyErr_Format(PyExc_TypeError, "_wbc_kernel.tick: argument %d must be a float64 %s of "
                     "at least %zd x %zd", index, cols ? "matrix" : "vector", rows,
                     cols ? cols : 1);
        PyBuffer_Release(b);
        return -1;
    }
    m->p = (const double *)b->buf;
    m->s0 = b->strides[0] / 8;
    m->s1 = b->ndim == 2 ? b->strides[1] / 8 : 0;
    return 0;
}

#define NMAX 48

static PyObject *tick(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    if (nargs < 9) {
        PyErr_SetString(PyExc_TypeError, "_wbc_kernel.tick(ws, meta, q, v, M, nle, A_G, bias, "
                        "frames..., hdot_ref, swing refs...) takes at least 9 arguments");
        return NULL;
    }
    Py_buffer bw, bm, bq, bv, bin[NMAX];
    mat in[NMAX];
    int nb = 0, res = 0, ok = 0;
    if (get_buf(args[0], &bw, 1, "d", "ws") != 0) return NULL;
    if (get_buf(args[1], &bm, 0, "q", "meta") != 0) { PyBuffer_Release(&bw); return NULL; }
    if (get_buf(args[2], &bq, 0, "d", "q") != 0) goto rel_m;
    if (get_buf(args[3], &bv, 0, "d", "v") != 0) goto rel_q;
    {
        const long long *meta = (const long long *)bm.buf;
        const Py_ssize_t nv = meta[M_NV], npd = meta[M_NPD], nsw = meta[M_NSW];
        const Py_ssize_t nc = meta[M_PDQ + 2 * npd];
        const long long *cdesc = meta + M_PDQ + 2 * npd;
        const Py_ssize_t want = 4 + 4 + 2 * nc + 3 * nsw + 1 + 3 * nsw;
        if (nargs != want || want > NMAX) {
            PyErr_Format(PyExc_TypeError, "_wbc_kernel.tick: %zd arguments for %zd contact "
                         "and %zd swing feet, got %zd", want, nc, nsw, nargs);
            goto rel_all;
        }
        Py_ssize_t rows[NMAX], cols[NMAX];
        int a = 0;
        rows[a] = nv; cols[a++] = nv;  /* M */
        rows[a] = nv; cols[a++] = 0;   /* nle */
        rows[a] = 6; cols[a++] = nv;   /* A_G */
        rows[a] = 6; cols[a++] = 0;    /* bias */
        for (Py_ssize_t c = 0; c < nc; c++) {
            rows[a] = cdesc[1 + 2 * c] == 0 ? 6 : 3; cols[a++] = nv;  /* J */
            rows[a] = cdesc[1 + 2 * c] == 0 ? 6 : 3; cols[a++] = 0;   /* drift */
        }
        for (Py_ssize_t c = 0; c < nsw; c++) {
            rows[a] = 6; cols[a++] = nv;
            rows[a] = 6; cols[a++] = 0;
            rows[a] = 4; cols[a++] = 4;  /* oMf */
        }
        rows[a] = 3; cols[a++] = 0;  /* hdot_ref */
        for (Py_ssize_t c = 0; c < 3 * nsw; c++) { rows[a] = 3; cols[a++] = 0; }
        for (nb = 0; nb < a; nb++)
            if (get_mat(args[4 + nb], &bin[nb], &in[nb], rows[nb], cols[nb], 4 + nb) != 0)
                goto rel_all;
        res = tick_impl((double *)bw.buf, meta, (const double *)bq.buf,
                        (const double *)bv.buf, in);
        ok = 1;
    }
rel_all:
    for (int i = 0; i < nb; i++) PyBuffer_Release(&bin[i]);
    PyBuffer_Release(&bv);
rel_q:
    PyBuffer_Release(&bq);
rel_m:
    PyBuffer_Release(&bm);
    PyBuffer_Release(&bw);
    if (!ok) return NULL;
    return PyLong_FromLong(res);
}

static PyMethodDef methods[] = {
    {"tick", (PyCFunction)(void (*)(void))tick, METH_FASTCALL,
     "tick(ws, meta, q, v, M, nle, A_G, bias, frames..., hdot_ref, swing refs...) -> 1 "
     "(unconstrained minimiser feasible), 0 (solve the QP), -1 (K singular). "
     "See pinwalk/multibody/_wbc_kernel.c."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_wbc_kernel",
                                    "Compiled assembly of pinwalk.multibody.wbc's reduced QP.", -1,
                                    methods};

PyMODINIT_FUNC PyInit__wbc_kernel(void) { return PyModule_Create(&module); }
