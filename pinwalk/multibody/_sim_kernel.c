/*
 * Compiled numerics of one contact-simulator step (pinwalk/multibody/simulator.py), after its Pinocchio pass.
 *
 * One call does, for one step, what Simulator._step_numpy does with NumPy — the module
 * docstring of pinwalk/multibody/simulator.py states the physics (steps 2-5, the joint-limit rows) and the
 * solver:
 *
 *   1. v_free = v + dt a_free (+ dt M^-1 f_gen when external wrenches act);
 *   2. per heel/toe point k: its position, the gap phi_k = z, the rows (x, z) of its
 *      LOCAL_WORLD_ALIGNED Jacobian from the WORLD joint Jacobians of its supporting joints
 *      (J_lin - p x J_ang, as pinocchio::getFrameJacobian), u_free = J v_free, and whether it
 *      is a candidate (phi < gap, or it would cross the ground during the step);
 *   3. per limited joint j and side (row r = 2 j + side, side 0: lower, 1: upper; sign s = +1,
 *      -1): the bias c_r = min(c_pos, v_max) with c_pos = phi/dt (beta phi/dt when phi < 0),
 *      phi = q - q_min or q_max - q, and whether the row is a candidate (s v_free + c_r < 0);
 *   4. for the candidate rows (contact rows first, then limit rows; a limit row's Jacobian is
 *      s e_c): M^-1 J^T, W = J M^-1 J^T + eps (contact rows: eps = reg W[1][1] + 1e-300; limit
 *      row r: reg W[r][r] + 1e-300), b = J v_free + c, the per-row velocity slack;
 *   5. the mode solve warm-started from the previous step's contact modes (limit rows start
 *      active): the active-set iterations of sim._ModeSolver.iterate (all-stick by Cholesky,
 *      else the reduced mode system by LU with partial pivoting), accepted only if every NCP
 *      condition holds and no limit row exceeds its impulse cap (+inf unless the governor is
 *      effort-capped); then v+ = v_free + M^-1 J^T lambda;
 *   6. the post-check: a row left out that v+ violates by more than VIOLATION (a contact
 *      point with phi/dt + u_n < -VIOLATION, a limit row with s v+ + c < -VIOLATION: another
 *      row's impulse drove it there) joins the candidates and steps 4-6 run again (at most
 *      once per row); then the impulses, the next warm start, q+ = q + dt v+, and a screen of
 *      the fall conditions.
 *
 * If a mode solve fails (impact, lift-off, stick-slip), v_free, phi, the limit biases, the
 * contact Jacobian rows and that pass's b, W, M^-1 J^T and slack are left in the workspace and
 * the caller finishes the step (its Gauss-Seidel fallback, then step 6) in Python. The fall
 * screen only says whether some fall condition holds; the caller then names it. The parameters
 * sit in a float64 workspace whose layout an int64 meta array gives (see _kernel_workspace in
 * sim.py). Plain loops in a fixed order: the same inputs give bit-identical outputs.
 * tests/test_sim_kernel.py compares this with the NumPy path.
 *
 * Returns (contact candidate mask (bit k: point k), limit candidate mask (bit r: limit row r),
 * status, solves, fall suspected) with status 0: no candidate row, 1: every pass's mode solve
 * accepted, 2: a mode solve failed (the caller finishes).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

#include "_dense.h"

/* meta: sizes and workspace offsets, the velocity index of each limited joint (NLMAX slots),
   then the support mask (4 x nv: 1 if joint velocity c moves contact point k) */
enum { M_NV, M_NWS, M_NL, M_OPAR, M_OVF, M_OPHI, M_OCL, M_OUTOL, M_OB, M_OW, M_OMJT, M_OLAM,
       M_OJC, M_OLIM, M_OCAP, M_LIDX };
/* parameters at ws[meta[M_OPAR]] */
enum { P_DT, P_MU, P_GAP, P_BETA, P_REG, P_TOL, P_VMAX, P_PEN, P_PELVIS, P_CLEAR, P_MAXSOLVE,
       N_PAR };
/* contact modes and limit-row modes, as in sim.py */
enum { SEP, STICK, SLIDE_POS, SLIDE_NEG, LSEP, LACT };
enum { NPT = 4, NBODY = 5, NPOS = NPT + 1 + NBODY, NVMAX = 64, MAX_SOLVES = 32, NLMAX = 6,
       NLR = 2 * NLMAX, NROW = 2 * NPT + NLR, M_MASK = M_LIDX + NLMAX,
       MAX_PASSES = NPT + NLR + 1 };
/* a row left out of the solve and violated by more than this [m/s or rad/s] joins it */
#define VIOLATION 1e-9

/* a strided float64 array (strides in elements) */
typedef struct { const double *p; Py_ssize_t s0, s1; } mat;
#define AT(m, i, j) ((m).p[(i) * (m).s0 + (j) * (m).s1])

/* x = -W^-1 b for symmetric positive definite W (n x n, upper triangle read); 0 if not PD */
static int cholesky_solve(int n, const double *W, const double *b, double *x)
{
    double L[NROW * NROW], nb[NROW];
    if (!dense_cholesky(n, W, n, L)) return 0;
    for (int i = 0; i < n; i++) nb[i] = -b[i];
    dense_cholesky_solve(n, L, nb, x);
    return 1;
}

/* impulses lam (2n + nl) of the modes (n contact points, then nl limit rows): the linear system
   of sim._ModeSolver.solve; 0 if singular. *all_stick tells whether it was W lam = -b itself. */
static int mode_solve(int n, int nl, const double *W, const double *b, const int *modes,
                      double mu, double *lam, int *all_stick)
{
    const int m = 2 * n + nl;
    int stick = 1;
    for (int j = 0; j < n; j++) stick &= modes[j] == STICK;
    for (int i = 0; i < nl; i++) stick &= modes[n + i] == LACT;
    *all_stick = stick;
    if (stick) return cholesky_solve(m, W, b, lam);
    int gr[NROW], er[NROW], ng = 0, ne = 0; /* generator: row of each free impulse, its slope */
    double gs[NROW];
    for (int j = 0; j < n; j++) {
        const int jt = 2 * j, jn = 2 * j + 1;
        if (modes[j] == STICK) {
            gr[ng] = jt; gs[ng++] = 0.0;
            gr[ng] = jn; gs[ng++] = 0.0;
            er[ne++] = jt; er[ne++] = jn;
        } else if (modes[j] != SEP) {
            gr[ng] = jn; gs[ng++] = modes[j] == SLIDE_POS ? mu : -mu;
            er[ne++] = jn;
        }
    }
    for (int i = 0; i < nl; i++)
        if (modes[n + i] == LACT) {
            gr[ng] = 2 * n + i; gs[ng++] = 0.0;
            er[ne++] = 2 * n + i;
        }
    for (int i = 0; i < m; i++) lam[i] = 0.0;
    if (ne == 0) return 1;
    double A[NROW * NROW], x[NROW];
    for (int r = 0; r < ne; r++) {
        const double *Wr = W + er[r] * m;
        for (int c = 0; c < ng; c++)
            A[r * ng + c] = gs[c] != 0.0 ? Wr[gr[c] - 1] * gs[c] + Wr[gr[c]] : Wr[gr[c]];
        x[r] = -b[er[r]];
    }
    if (!dense_lu_solve(ne, A, 1, x)) return 0;
    for (int c = 0; c < ng; c++) {
        lam[gr[c]] = x[c];
        if (gs[c] != 0.0) lam[gr[c] - 1] = gs[c] * x[c];
    }
    return 1;
}

/* whether modes with entry j set to val were visited (the first ne entries of seen[h]) */
static int visited(int (*seen)[NPT + NLR], int nseen, const int *modes, int ne, int j, int val)
{
    int trial[NPT + NLR];
    memcpy(trial, modes, sizeof(int) * ne);
    trial[j] = val;
    for (int h = 0; h < nseen; h++)
        if (memcmp(seen[h], trial, sizeof(int) * ne) == 0) return 1;
    return 0;
}

/* the active-set iterations of sim._ModeSolver.iterate (all offending entries switch at once
   until that revisits modes, then only the first: Murty's least-index rule); returns 1 (lam
   solves the NCP) or 0 */
static int mode_iterate(int n, int nl, const double *W, const double *b, int *modes, double mu,
                        double tol, const double *utol, int max_solves, double *lam,
                        int *nsolve)
{
    const int m = 2 * n + nl, ne = n + nl;
    double u[NROW];
    int seen[MAX_SOLVES + 1][NPT + NLR], nseen = 1, single = 0;
    memcpy(seen[0], modes, sizeof(int) * ne);
    if (max_solves > MAX_SOLVES) max_solves = MAX_SOLVES; /* SimParams allows 1..32 */
    for (int ns = 1; ns <= max_solves; ns++) {
        int all_stick;
        *nsolve = ns;
        if (!mode_solve(n, nl, W, b, modes, mu, lam, &all_stick)) return 0;
        if (!all_stick)
            for (int i = 0; i < m; i++) {
                double s = 0.0;
                for (int l = 0; l < m; l++) s += W[i * m + l] * lam[l];
                u[i] = s + b[i];
            }
        int nsw = 0, sw_j[NPT + NLR], sw_m[NPT + NLR];
        for (int j = 0; j < n; j++) {
            const int jt = 2 * j, jn = 2 * j + 1;
            const double lt = lam[jt], ln = lam[jn];
            const int mk = modes[j];
            int nw = mk;
            if (mk == SEP) {
                if (u[jn] < -utol[jn]) nw = STICK;
            } else if (ln < -tol) {
                nw = SEP;
            } else if (mk == STICK) {
                if (fabs(lt) > mu * ln + tol) nw = lt > 0.0 ? SLIDE_POS : SLIDE_NEG;
            } else if (mk == SLIDE_POS) {
                if (u[jt] > utol[jt]) nw = STICK;
            } else if (u[jt] < -utol[jt]) {
                nw = STICK;
            }
            if (nw != mk) { sw_j[nsw] = j; sw_m[nsw++] = nw; }
        }
        for (int i = 0; i < nl; i++) {
            const int ri = 2 * n + i, mk = modes[n + i];
            int nw = mk;
            if (mk == LSEP) {
                if (u[ri] < -utol[ri]) nw = LACT;
            } else if (lam[ri] < -tol) {
                nw = LSEP;
            }
            if (nw != mk) { sw_j[nsw] = n + i; sw_m[nsw++] = nw; }
        }
        if (nsw == 0) return 1;
        if (!single) {
            int trial[NPT + NLR];
            memcpy(trial, modes, sizeof(int) * ne);
            for (int s = 0; s < nsw; s++) trial[sw_j[s]] = sw_m[s];
            for (int h = 0; h < nseen && !single; h++)
                single = memcmp(seen[h], trial, sizeof(int) * ne) == 0;
            if (!single) memcpy(modes, trial, sizeof(int) * ne);
        }
        if (single) { /* sim._single_switch */
            int done = 0;
            for (int s = 0; s < nsw && !done; s++) {
                const int j = sw_j[s];
                if (!visited(seen, nseen, modes, ne, j, sw_m[s])) {
                    modes[j] = sw_m[s]; done = 1;
                } else if (modes[j] == STICK && sw_m[s] == SEP) {
                    const int sl = lam[2 * j] > 0.0 ? SLIDE_POS : SLIDE_NEG;
                    if (!visited(seen, nseen, modes, ne, j, sl)) { modes[j] = sl; done = 1; }
                }
            }
            if (!done) modes[sw_j[0]] = sw_m[0];
        }
        memcpy(seen[nseen++], modes, sizeof(int) * ne);
    }
    return 0;
}

/* inputs: q, v, a_free (vectors), M^-1, the WORLD joint Jacobians J (6 x nv), f_gen (NULL: no
   wrench); pos: the frame positions (4 contact points, pelvis, 5 body points).
   modes_io: 4 contact modes, then 2 NLMAX limit-row modes; lam: 8 contact impulses, then 2
   NLMAX limit impulses. */
static int step_impl(double *ws, const long long *meta, const mat *in, const mat *gen,
                     const mat *pos, long long *modes_io, double *qn, double *vn, double *lam,
                     double *P, int *act_bits, int *lim_bits, int *nsolve, int *suspect)
{
    const int nv = (int)meta[M_NV], nlj = (int)meta[M_NL];
    const double *par = ws + meta[M_OPAR];
    const long long *mask = meta + M_MASK, *lidx = meta + M_LIDX;
    double *vf = ws + meta[M_OVF], *phi = ws + meta[M_OPHI], *cl = ws + meta[M_OCL];
    double *utol = ws + meta[M_OUTOL], *b = ws + meta[M_OB], *W = ws + meta[M_OW];
    double *MJt = ws + meta[M_OMJT], *lam_prev = ws + meta[M_OLAM], *Jc = ws + meta[M_OJC];
    const double *lim = ws + meta[M_OLIM]; /* q_min, q_max, v_max (NLMAX each) */
    const double *cap = ws + meta[M_OCAP]; /* limit rows' impulse caps (NLR; +inf: none) */
    const double dt = par[P_DT], mu = par[P_MU], tol = par[P_TOL], beta = par[P_BETA];
    const mat q = in[0], v = in[1], a = in[2], Minv = in[3], J = in[4];

    /* 1. free velocity */
    for (int i = 0; i < nv; i++) vf[i] = AT(v, i, 0) + dt * AT(a, i, 0);
    if (gen)
        for (int i = 0; i < nv; i++) {
            double s = 0.0;
            for (int l = 0; l < nv; l++) s += AT(Minv, i, l) * AT(*gen, l, 0);
            vf[i] += dt * s;
        }
    /* 2. candidate contact points */
    double uf[2 * NPT];
    *act_bits = 0;
    for (int k = 0; k < NPT; k++) {
        const double px = AT(pos[k], 0, 0), py = AT(pos[k], 1, 0), pz = AT(pos[k], 2, 0);
        P[3 * k] = px; P[3 * k + 1] = py; P[3 * k + 2] = pz;
        phi[k] = pz;
        double *jx = Jc + 2 * k * nv, *jz = jx + nv, ux = 0.0, uz = 0.0;
        for (int c = 0; c < nv; c++) {
            if (mask[k * nv + c]) {
                const double wx = AT(J, 3, c), wy = AT(J, 4, c), wz = AT(J, 5, c);
                jx[c] = AT(J, 0, c) - (py * wz - pz * wy);
                jz[c] = AT(J, 2, c) - (px * wy - py * wx);
            } else {
                jx[c] = jz[c] = 0.0;
            }
            ux += jx[c] * vf[c];
            uz += jz[c] * vf[c];
        }
        uf[2 * k] = ux; uf[2 * k + 1] = uz;
        if (pz < par[P_GAP] || pz + dt * uz < 0.0) *act_bits |= 1 << k;
    }
    /* 3. candidate limit rows */
    *lim_bits = 0;
    for (int j = 0; j < nlj; j++) {
        const double qc = AT(q, lidx[j], 0), vc = vf[lidx[j]], vmax = lim[2 * NLMAX + j];
        for (int side = 0; side < 2; side++) {
            const int r = 2 * j + side;
            const double ph = side ? lim[NLMAX + j] - qc : qc - lim[j];
            double cp = ph / dt;
            if (!(ph >= 0.0)) { /* beyond the stop: push back, at most at the speed limit */
                cp = beta * ph / dt;
                cp = cp > -vmax ? cp : -vmax;
            }
            const double c = cp < vmax ? cp : vmax;
            cl[r] = c;
            if ((side ? -vc : vc) + c < 0.0) *lim_bits |= 1 << r;
        }
    }
    int status = 0, total = 0;
    *nsolve = 0;
    for (int i = 0; i < 2 * NPT + NLR; i++) lam[i] = 0.0;
    for (int i = 0; i < nv; i++) vn[i] = vf[i];
    for (int pass = 0; pass < MAX_PASSES; pass++) {
        int idx[NPT], lr[NLR], n = 0, nl = 0;
        for (int k = 0; k < NPT; k++)
            if (*act_bits >> k & 1) idx[n++] = k;
        for (int r = 0; r < 2 * nlj; r++)
            if (*lim_bits >> r & 1) lr[nl++] = r;
        if (n + nl == 0) {
            for (int k = 0; k < NPT; k++) modes_io[k] = SEP;
            for (int r = 0; r < NLR; r++) modes_io[NPT + r] = LSEP;
            break;
        }
        /* 4. Delassus matrix and right-hand side of the candidate rows */
        const int m = 2 * n + nl;
        int rows[2 * NPT];
        const double *Jr[NROW];
        double Ju[NLR * NVMAX];
        for (int j = 0; j < n; j++) {
            rows[2 * j] = 2 * idx[j]; rows[2 * j + 1] = 2 * idx[j] + 1;
            Jr[2 * j] = Jc + rows[2 * j] * nv; Jr[2 * j + 1] = Jc + rows[2 * j + 1] * nv;
        }
        for (int i = 0; i < nl; i++) {
            double *u = Ju + i * nv;
            for (int c = 0; c < nv; c++) u[c] = 0.0;
            u[lidx[lr[i] >> 1]] = lr[i] & 1 ? -1.0 : 1.0;
            Jr[2 * n + i] = u;
        }
        for (int i = 0; i < nv; i++)
            for (int c = 0; c < m; c++) {
                const double *Jrc = Jr[c];
                double s = 0.0;
                for (int l = 0; l < nv; l++) s += AT(Minv, i, l) * Jrc[l];
                MJt[i * m + c] = s;
            }
        for (int r = 0; r < m; r++) {
            const double *Jrr = Jr[r];
            for (int c = 0; c < m; c++) {
                double s = 0.0;
                for (int l = 0; l < nv; l++) s += Jrr[l] * MJt[l * m + c];
                W[r * m + c] = s;
            }
        }
        if (n) {
            const double wbar = W[1 * m + 1], uc = 10.0 * tol * wbar + 1e-12;
            for (int r = 0; r < 2 * n; r++) {
                W[r * m + r] += par[P_REG] * wbar + 1e-300;
                utol[r] = uc;
            }
        }
        for (int i = 0; i < nl; i++) {
            const int ri = 2 * n + i;
            const double wr = W[ri * m + ri];
            W[ri * m + ri] = wr + (par[P_REG] * wr + 1e-300);
            utol[ri] = 10.0 * tol * wr + 1e-12;
        }
        for (int j = 0; j < n; j++) {
            const double ph = phi[idx[j]];
            b[2 * j] = uf[rows[2 * j]];
            b[2 * j + 1] = uf[rows[2 * j + 1]] + (ph >= 0.0 ? ph / dt : beta * ph / dt);
        }
        for (int i = 0; i < nl; i++) {
            const int r = lr[i];
            const double vc = vf[lidx[r >> 1]];
            b[2 * n + i] = (r & 1 ? -vc : vc) + cl[r];
        }
        /* 5. mode solve: contact modes warm-started from the previous ones, limit rows active */
        int modes[NPT + NLR], ns = 0;
        double la[NROW];
        for (int j = 0; j < n; j++) {
            const int pm = (int)modes_io[idx[j]];
            modes[j] = pm == SEP && b[2 * j + 1] < 0.0 ? STICK : pm;
        }
        for (int i = 0; i < nl; i++) modes[n + i] = LACT;
        if (!mode_iterate(n, nl, W, b, modes, mu, tol, utol, (int)par[P_MAXSOLVE], la, &ns)) {
            *nsolve = total;
            return 2;
        }
        /* a limit row above its impulse cap (the effort-capped governor): the mode solve knows
           no caps; Python finishes the step (Gauss-Seidel with the box, then the mode polish
           with saturated rows), as Simulator._over_cap does on the NumPy path */
        for (int i = 0; i < nl; i++)
            if (la[2 * n + i] > cap[lr[i]] + tol) {
                *nsolve = total;
                return 2;
            }
        total += ns;
        status = 1;
        for (int k = 0; k < NPT; k++) modes_io[k] = SEP;
        for (int r = 0; r < NLR; r++) modes_io[NPT + r] = LSEP;
        for (int j = 0; j < n; j++) modes_io[idx[j]] = modes[j];
        for (int i = 0; i < nl; i++) modes_io[NPT + lr[i]] = modes[n + i];
        for (int i = 0; i < 2 * NPT + NLR; i++) lam[i] = 0.0;
        for (int c = 0; c < 2 * n; c++) lam[rows[c]] = la[c];
        for (int i = 0; i < nl; i++) lam[2 * NPT + lr[i]] = la[2 * n + i];
        for (int i = 0; i < nv; i++) {
            double s = 0.0;
            for (int c = 0; c < m; c++) s += MJt[i * m + c] * la[c];
            vn[i] = vf[i] + s;
        }
        /* 6. post-check: rows left out that v+ violates join the candidates */
        int added = 0;
        for (int k = 0; k < NPT; k++) {
            if (*act_bits >> k & 1) continue;
            const double *jz = Jc + (2 * k + 1) * nv;
            double uz = 0.0;
            for (int c = 0; c < nv; c++) uz += jz[c] * vn[c];
            if (phi[k] / dt + uz < -VIOLATION) { *act_bits |= 1 << k; added = 1; }
        }
        for (int r = 0; r < 2 * nlj; r++) {
            if (*lim_bits >> r & 1) continue;
            const double vc = vn[lidx[r >> 1]];
            if ((r & 1 ? -vc : vc) + cl[r] < -VIOLATION) { *lim_bits |= 1 << r; added = 1; }
        }
        if (!added) break;
    }
    *nsolve = total;
    for (int i = 0; i < 2 * NPT + NLR; i++) lam_prev[i] = lam[i];
    for (int i = 0; i < nv; i++) qn[i] = AT(q, i, 0) + dt * vn[i];
    /* the fall screen: the conditions of Simulator._check_fall (NaN counts as a fall) */
    int s = 0;
    for (int i = 0; i < nv; i++) s |= !(fabs(vn[i]) <= par[P_VMAX]);
    for (int k = 0; k < NPT; k++) s |= phi[k] < -par[P_PEN];
    s |= AT(pos[NPT], 2, 0) < par[P_PELVIS];
    for (int k = 0; k < NBODY; k++) s |= AT(pos[NPT + 1 + k], 2, 0) < par[P_CLEAR];
    *suspect = s;
    return status;
}

/* a C-contiguous buffer of at least n 8-byte items: fmt "d" (float64) or "q" (int64) */
static int get_buf(PyObject *o, Py_buffer *b, int writable, const char *fmt, Py_ssize_t n,
                   const char *name)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(o, b, flags) == 0) {
        const char *f = b->format ? b->format : "?";
        if (*f == '<' || *f == '=' || *f == '@') f++;
        if (b->itemsize == 8 && b->len / 8 >= n
            && (strcmp(f, fmt) == 0 || (fmt[0] == 'q' && strcmp(f, "l") == 0)))
            return 0;
        PyBuffer_Release(b);
    } else {
        PyErr_Clear();
    }
    PyErr_Format(PyExc_TypeError, "_sim_kernel.step: %s must be a contiguous%s array of format "
                 "'%s' and at least %zd items, got a %.100s", name, writable ? " writable" : "",
                 fmt, n, Py_TYPE(o)->tp_name);
    return -1;
}

/* a strided float64 array of at least rows x cols (cols 0: a vector of at least rows) */
static int get_mat(PyObject *o, Py_buffer *b, mat *m, Py_ssize_t rows, Py_ssize_t cols,
                   const char *name)
{
    if (PyObject_GetBuffer(o, b, PyBUF_STRIDES | PyBUF_FORMAT) == 0) {
        const char *f = b->format ? b->format : "?";
        if (*f == '<' || *f == '=' || *f == '@') f++;
        if (b->itemsize == 8 && strcmp(f, "d") == 0
            && ((cols == 0 && b->ndim == 1 && b->shape[0] >= rows)
                || (cols > 0 && b->ndim == 2 && b->shape[0] >= rows && b->shape[1] >= cols))) {
            m->p = (const double *)b->buf;
            m->s0 = b->strides[0] / 8;
            m->s1 = b->ndim == 2 ? b->strides[1] / 8 : 0;
            return 0;
        }
        PyBuffer_Release(b);
    } else {
        PyErr_Clear();
    }
    PyErr_Format(PyExc_TypeError, "_sim_kernel.step: %s must be a float64 %s of at least "
                 "%zd x %zd, got a %.100s", name, cols ? "matrix" : "vector", rows,
                 cols ? cols : 1, Py_TYPE(o)->tp_name);
    return -1;
}

/* meta's sizes checked against the kernel's bounds; 0 if valid */
static int check_meta(const Py_buffer *bmeta)
{
    const long long *meta = (const long long *)bmeta->buf;
    const Py_ssize_t nv = meta[M_NV], nl = meta[M_NL];
    int bad_idx = 0;
    for (Py_ssize_t j = 0; j < nl && j < NLMAX; j++)
        bad_idx |= meta[M_LIDX + j] < 0 || meta[M_LIDX + j] >= nv;
    if (nv < 1 || nv > NVMAX || nl < 0 || nl > NLMAX || bad_idx
        || bmeta->len / 8 < M_MASK + NPT * nv) {
        PyErr_Format(PyExc_ValueError, "_sim_kernel.step: meta holds nv = %zd (allowed 1..%d), "
                     "%zd limited joints (allowed 0..%d, velocity indices in 0..nv-1) and needs "
                     "%zd items", nv, (int)NVMAX, nl, (int)NLMAX, (Py_ssize_t)(M_MASK + NPT * nv));
        return -1;
    }
    return 0;
}

enum { A_WS, A_META, A_Q, A_V, A_AFREE, A_MINV, A_J, A_GEN, A_MODES, A_QN, A_VN, A_LAM, A_P,
       A_POS, NARGS = A_POS + NPOS };

static PyObject *step(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    static const char *in_names[] = {"q", "v", "a_free", "Minv", "J"};
    static const char *out_names[] = {"modes", "q_new", "v_new", "lam", "P"};
    if (nargs != NARGS) {
        PyErr_Format(PyExc_TypeError, "_sim_kernel.step(ws, meta, q, v, a_free, Minv, J, gen, "
                     "modes, q_new, v_new, lam, P, 10 frame positions) takes %d arguments, "
                     "got %zd", (int)NARGS, nargs);
        return NULL;
    }
    Py_buffer bws, bmeta, bin[5], bgen, bout[5], bpos[NPOS];
    mat in[5], gen, pos[NPOS];
    int nin = 0, nout = 0, npos = 0, has_ws = 0, has_gen = 0, code = -1, act = 0, nsolve = 0;
    int suspect = 0, lim_act = 0;
    if (get_buf(args[A_META], &bmeta, 0, "q", M_MASK, "meta") != 0) return NULL;
    if (check_meta(&bmeta) != 0) {
        PyBuffer_Release(&bmeta);
        return NULL;
    }
    const long long *meta = (const long long *)bmeta.buf;
    const Py_ssize_t nv = meta[M_NV];
    if (get_buf(args[A_WS], &bws, 1, "d", meta[M_NWS], "ws") != 0) goto rel;
    has_ws = 1;
    const Py_ssize_t in_rows[5] = {nv, nv, nv, nv, 6}, in_cols[5] = {0, 0, 0, nv, nv};
    for (; nin < 5; nin++)
        if (get_mat(args[A_Q + nin], &bin[nin], &in[nin], in_rows[nin], in_cols[nin],
                    in_names[nin]) != 0) goto rel;
    if (args[A_GEN] != Py_None) {
        if (get_mat(args[A_GEN], &bgen, &gen, nv, 0, "gen") != 0) goto rel;
        has_gen = 1;
    }
    const Py_ssize_t out_n[5] = {NPT + NLR, nv, nv, 2 * NPT + NLR, 3 * NPT};
    for (; nout < 5; nout++)
        if (get_buf(args[A_MODES + nout], &bout[nout], 1, nout ? "d" : "q", out_n[nout],
                    out_names[nout]) != 0) goto rel;
    for (; npos < NPOS; npos++)
        if (get_mat(args[A_POS + npos], &bpos[npos], &pos[npos], 3, 0, "a frame position")
            != 0) goto rel;
    code = step_impl((double *)bws.buf, meta, in, has_gen ? &gen : NULL, pos,
                     (long long *)bout[0].buf, (double *)bout[1].buf, (double *)bout[2].buf,
                     (double *)bout[3].buf, (double *)bout[4].buf, &act, &lim_act, &nsolve,
                     &suspect);
rel:
    for (int i = 0; i < npos; i++) PyBuffer_Release(&bpos[i]);
    for (int i = 0; i < nout; i++) PyBuffer_Release(&bout[i]);
    if (has_gen) PyBuffer_Release(&bgen);
    for (int i = 0; i < nin; i++) PyBuffer_Release(&bin[i]);
    if (has_ws) PyBuffer_Release(&bws);
    PyBuffer_Release(&bmeta);
    if (code < 0) return NULL;
    return Py_BuildValue("(iiiii)", act, lim_act, code, nsolve, suspect);
}

/* ---------------------------------------------------------------- the bound step
 * bind(ws, meta, modes, ddq, Minv, J, tau_full, act_v, tau_max, v_rated, clip, speed,
 * 10 frame positions) -> a capsule holding the buffers that live as long as the simulator (its
 * workspace, warm-start modes, the views of its Pinocchio Data's ddq, Minv and J, the full
 * torque vector aba reads, the frame positions in data.oMf) and the actuators' data, so that
 * a step passes only what changes: torque(ctx, tau, v, tau_out) and
 * step_bound(ctx, q, v, gen, q_new, v_new, lam, P). Same numerics as step() (step_impl). */
enum { B_META, B_WS, B_MODES, B_DDQ, B_MINV, B_J, B_TF, B_POS, NBOUND = B_POS + NPOS };
typedef struct {
    Py_buffer buf[NBOUND];
    int nbuf;
    mat in_a, in_minv, in_j, pos[NPOS];
    int clip, speed, act_v[NLMAX];
    double tau_max[NLMAX], v_rated[NLMAX];
} bound_t;

static const char CAPSULE[] = "pinwalk.multibody._sim_kernel.bound";

static void bound_free(PyObject *cap)
{
    bound_t *b = (bound_t *)PyCapsule_GetPointer(cap, CAPSULE);
    if (!b) return;
    for (int i = 0; i < b->nbuf; i++) PyBuffer_Release(&b->buf[i]);
    PyMem_Free(b);
}

enum { C_WS, C_META, C_MODES, C_DDQ, C_MINV, C_J, C_TF, C_ACTV, C_TMAX, C_VRATED, C_CLIP,
       C_SPEED, C_POS, NBIND = C_POS + NPOS };

static PyObject *bind(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    if (nargs != NBIND) {
        PyErr_Format(PyExc_TypeError, "_sim_kernel.bind(ws, meta, modes, ddq, Minv, J, tau_full, "
                     "act_v, tau_max, v_rated, clip, speed, 10 frame positions) takes %d "
                     "arguments, got %zd", (int)NBIND, nargs);
        return NULL;
    }
    bound_t *b = PyMem_Calloc(1, sizeof(bound_t));
    if (!b) return PyErr_NoMemory();
    Py_buffer tmp;
    mat mtmp;
    /* buf[0] = meta, then in the order of the B_* slots; nbuf counts what to release */
    if (get_buf(args[C_META], &b->buf[B_META], 0, "q", M_MASK, "meta") != 0) goto fail;
    b->nbuf = 1;
    if (check_meta(&b->buf[B_META]) != 0) goto fail;
    const long long *meta = (const long long *)b->buf[B_META].buf;
    const Py_ssize_t nv = meta[M_NV];
    if (get_buf(args[C_WS], &b->buf[B_WS], 1, "d", meta[M_NWS], "ws") != 0) goto fail;
    b->nbuf = 2;
    if (get_buf(args[C_MODES], &b->buf[B_MODES], 1, "q", NPT + NLR, "modes") != 0) goto fail;
    b->nbuf = 3;
    if (get_mat(args[C_DDQ], &b->buf[B_DDQ], &b->in_a, nv, 0, "ddq") != 0) goto fail;
    b->nbuf = 4;
    if (get_mat(args[C_MINV], &b->buf[B_MINV], &b->in_minv, nv, nv, "Minv") != 0) goto fail;
    b->nbuf = 5;
    if (get_mat(args[C_J], &b->buf[B_J], &b->in_j, 6, nv, "J") != 0) goto fail;
    b->nbuf = 6;
    if (get_buf(args[C_TF], &b->buf[B_TF], 1, "d", nv, "tau_full") != 0) goto fail;
    b->nbuf = 7;
    for (int k = 0; k < NPOS; k++) {
        if (get_mat(args[C_POS + k], &b->buf[B_POS + k], &b->pos[k], 3, 0, "a frame position")
            != 0) goto fail;
        b->nbuf = B_POS + k + 1;
    }
    /* the actuators: velocity index, effort limit, rated speed (copied) */
    if (get_buf(args[C_ACTV], &tmp, 0, "q", NLMAX, "act_v") != 0) goto fail;
    const long long *av = (const long long *)tmp.buf;
    int bad = 0;
    for (int k = 0; k < NLMAX; k++) {
        bad |= av[k] < 0 || av[k] >= nv;
        b->act_v[k] = bad ? 0 : (int)av[k];
    }
    PyBuffer_Release(&tmp);
    if (bad) {
        PyErr_SetString(PyExc_ValueError, "_sim_kernel.bind: act_v holds a velocity index "
                        "outside 0..nv-1");
        goto fail;
    }
    if (get_mat(args[C_TMAX], &tmp, &mtmp, NLMAX, 0, "tau_max") != 0) goto fail;
    for (int k = 0; k < NLMAX; k++) b->tau_max[k] = AT(mtmp, k, 0);
    PyBuffer_Release(&tmp);
    if (get_mat(args[C_VRATED], &tmp, &mtmp, NLMAX, 0, "v_rated") != 0) goto fail;
    for (int k = 0; k < NLMAX; k++) b->v_rated[k] = AT(mtmp, k, 0);
    PyBuffer_Release(&tmp);
    b->clip = PyObject_IsTrue(args[C_CLIP]);
    b->speed = PyObject_IsTrue(args[C_SPEED]);
    if (b->clip < 0 || b->speed < 0) goto fail;
    PyObject *cap = PyCapsule_New(b, CAPSULE, bound_free);
    if (!cap) goto fail;
    return cap;
fail:
    for (int i = 0; i < b->nbuf; i++) PyBuffer_Release(&b->buf[i]);
    PyMem_Free(b);
    return NULL;
}

static bound_t *get_bound(PyObject *o)
{
    bound_t *b = PyCapsule_GetPointer(o, CAPSULE);
    if (!b) {
        PyErr_Clear();
        PyErr_SetString(PyExc_TypeError, "_sim_kernel: ctx must be the capsule of bind()");
    }
    return b;
}

/* torque(ctx, tau, v, tau_out): the torques the actuators apply (Simulator._applied_torque:
 * effort clipping, then no drive along the motion at or above the rated speed; the same
 * comparisons in the same order), into tau_out (6) and the actuated entries of tau_full */
static PyObject *torque(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    if (nargs != 4) {
        PyErr_Format(PyExc_TypeError, "_sim_kernel.torque(ctx, tau, v, tau_out) takes 4 "
                     "arguments, got %zd", nargs);
        return NULL;
    }
    bound_t *b = get_bound(args[0]);
    if (!b) return NULL;
    const Py_ssize_t nv = ((const long long *)b->buf[B_META].buf)[M_NV];
    Py_buffer bt, bv, bo;
    mat t, v;
    if (get_mat(args[1], &bt, &t, NLMAX, 0, "tau") != 0) return NULL;
    if (get_mat(args[2], &bv, &v, nv, 0, "v") != 0) { PyBuffer_Release(&bt); return NULL; }
    if (get_buf(args[3], &bo, 1, "d", NLMAX, "tau_out") != 0) {
        PyBuffer_Release(&bv); PyBuffer_Release(&bt); return NULL;
    }
    double *out = (double *)bo.buf, *tf = (double *)b->buf[B_TF].buf;
    for (int k = 0; k < NLMAX; k++) {
        double x = AT(t, k, 0);
        if (b->clip) {
            const double hi = b->tau_max[k];
            if (x > hi) x = hi;
            else if (x < -hi) x = -hi;
        }
        if (b->speed) {
            const double va = AT(v, b->act_v[k], 0);
            if (fabs(va) >= b->v_rated[k] && x * va > 0.0) x = 0.0;
        }
        out[k] = x;
        tf[b->act_v[k]] = x;
    }
    PyBuffer_Release(&bo);
    PyBuffer_Release(&bv);
    PyBuffer_Release(&bt);
    Py_RETURN_NONE;
}

/* What a step's result derives from its impulses (StepResult.forces, .limit_torques, .cop_x in
   pinwalk/multibody/simulator.py), in the same floating-point operations in the same order:
   der[0:8] = lam[0:8] / dt (the (4, 2) contact forces), der[8:14] = (lower - upper) / dt per
   joint (its net limit torque), der[14] the CoP on z = 0 from the forces and the step-start
   point positions P (4, 3) (NaN without load). */
static void derived(const double *lam, const double *P, double dt, double *der)
{
    for (int i = 0; i < 2 * NPT; i++) der[i] = lam[i] / dt;
    for (int j = 0; j < NLMAX; j++)
        der[2 * NPT + j] = (lam[2 * NPT + 2 * j] - lam[2 * NPT + 2 * j + 1]) / dt;
    double fz = 0.0, num = 0.0;
    for (int k = 0; k < NPT; k++) fz += der[2 * k + 1];
    if (!(fz > 0.0)) {
        der[2 * NPT + NLMAX] = NAN;
        return;
    }
    for (int k = 0; k < NPT; k++)
        num += P[3 * k] * der[2 * k + 1] - P[3 * k + 2] * der[2 * k];
    der[2 * NPT + NLMAX] = num / fz;
}

/* step_bound(ctx, q, v, gen, q_new, v_new, lam, P[, der]) -> as step(); der (15,): derived()
   of the step, written unless the mode solve failed (status 2: the caller finishes the step) */
static PyObject *step_bound(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    static const char *out_names[] = {"q_new", "v_new", "lam", "P", "der"};
    if (nargs != 8 && nargs != 9) {
        PyErr_Format(PyExc_TypeError, "_sim_kernel.step_bound(ctx, q, v, gen, q_new, v_new, lam, "
                     "P[, der]) takes 8 or 9 arguments, got %zd", nargs);
        return NULL;
    }
    bound_t *b = get_bound(args[0]);
    if (!b) return NULL;
    const long long *meta = (const long long *)b->buf[B_META].buf;
    const Py_ssize_t nv = meta[M_NV];
    Py_buffer bq, bv, bgen, bout[5];
    mat in[5], gen;
    int nout = 0, has_q = 0, has_v = 0, has_gen = 0, code = -1, act = 0, nsolve = 0;
    int suspect = 0, lim_act = 0;
    if (get_mat(args[1], &bq, &in[0], nv, 0, "q") != 0) goto rel;
    has_q = 1;
    if (get_mat(args[2], &bv, &in[1], nv, 0, "v") != 0) goto rel;
    has_v = 1;
    in[2] = b->in_a; in[3] = b->in_minv; in[4] = b->in_j;
    if (args[3] != Py_None) {
        if (get_mat(args[3], &bgen, &gen, nv, 0, "gen") != 0) goto rel;
        has_gen = 1;
    }
    const Py_ssize_t out_n[5] = {nv, nv, 2 * NPT + NLR, 3 * NPT, 2 * NPT + NLMAX + 1};
    const int n_out = (nargs == 9 && args[8] != Py_None) ? 5 : 4;
    for (; nout < n_out; nout++)
        if (get_buf(args[4 + nout], &bout[nout], 1, "d", out_n[nout], out_names[nout]) != 0)
            goto rel;
    code = step_impl((double *)b->buf[B_WS].buf, meta, in, has_gen ? &gen : NULL, b->pos,
                     (long long *)b->buf[B_MODES].buf, (double *)bout[0].buf,
                     (double *)bout[1].buf, (double *)bout[2].buf, (double *)bout[3].buf, &act,
                     &lim_act, &nsolve, &suspect);
    if (code >= 0 && code != 2 && n_out == 5)
        derived((double *)bout[2].buf, (double *)bout[3].buf,
                ((const double *)b->buf[B_WS].buf + meta[M_OPAR])[P_DT], (double *)bout[4].buf);
rel:
    for (int i = 0; i < nout; i++) PyBuffer_Release(&bout[i]);
    if (has_gen) PyBuffer_Release(&bgen);
    if (has_v) PyBuffer_Release(&bv);
    if (has_q) PyBuffer_Release(&bq);
    if (code < 0) return NULL;
    return Py_BuildValue("(iiiii)", act, lim_act, code, nsolve, suspect);
}

static PyMethodDef methods[] = {
    {"step", (PyCFunction)(void (*)(void))step, METH_FASTCALL,
     "step(ws, meta, q, v, a_free, Minv, J, gen, modes, q_new, v_new, lam, P, *frame_positions)"
     " -> (contact candidate mask, limit candidate mask, status, mode solves, fall suspected)."
     " See pinwalk/multibody/_sim_kernel.c."},
    {"bind", (PyCFunction)(void (*)(void))bind, METH_FASTCALL,
     "bind(ws, meta, modes, ddq, Minv, J, tau_full, act_v, tau_max, v_rated, clip, speed,"
     " *frame_positions) -> ctx: the buffers a simulator keeps, acquired once."},
    {"torque", (PyCFunction)(void (*)(void))torque, METH_FASTCALL,
     "torque(ctx, tau, v, tau_out): the applied torques (Simulator._applied_torque) into"
     " tau_out and tau_full."},
    {"step_bound", (PyCFunction)(void (*)(void))step_bound, METH_FASTCALL,
     "step_bound(ctx, q, v, gen, q_new, v_new, lam, P[, der]) -> as step(), the rest from ctx;"
     " der (15,): the step's contact forces, net limit torques and CoP (written unless status"
     " 2)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_sim_kernel",
                                    "Compiled numerics of one pinwalk.multibody.simulator step.", -1, methods};

PyMODINIT_FUNC PyInit__sim_kernel(void) { return PyModule_Create(&module); }
