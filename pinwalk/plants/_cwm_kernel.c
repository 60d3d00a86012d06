/*
 * Compiled tick of the Complete Walking Model plant (pinwalk/plants/cwm.py): one classical
 * RK4 step of the CWM flow (2-34)/(2-40) driven by the momentum controller (3-34) with the
 * Table 3-2 references (pinwalk/lipm/cwm.py, MomentumReferences.evaluate), then the controller
 * forces at the new state.
 *
 * It is CwmPlant.advance's Python path (rk4_step_floats over CwmPlant._rates, then
 * control_forces) written out with the same floating-point operations in the same order, so
 * the same inputs give the same bits (libm's sin/cos, as Python's math module; no FMA
 * contraction under -std=c99). tests/test_cwm_kernel.py compares the two paths bit for bit.
 * The torso walker's 20-step benchmark walk spends most of its time here: ~25 us a tick in
 * Python, ~1 us compiled.
 *
 * tick(s, z_des, t_i, T_i, h, fx_dist, fy_dist, tau_dist, par) -> (x, xd, y, yd, H/M, Ht/M,
 *      F_x, F_y, T_z)
 *   s: the 6-tuple (x, xd, y, yd, H/M, Ht/M); T_i: planned step duration (NaN: none);
 *   par: (A_y, phi_y, A_H_ratio, phi_H, T_ref, V_c, clock, kp_y, kv_y, kp_theta, kv_theta,
 *         M, I, h, g, theta0, t_offset) with clock 0 printed, 1 step, 2 stretch, 3 global and
 *         t_offset the phase offset of the global clock (the time of the last touchdown).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846 /* the double nearest pi, Python's math.pi */
#endif

enum { P_AY, P_PHIY, P_AH, P_PHIH, P_TREF, P_VC, P_CLOCK, P_KPY, P_KVY, P_KPT, P_KVT, P_M, P_I,
       P_H, P_G, P_TH0, P_TOFF, N_PAR };
enum { CLOCK_PRINTED, CLOCK_STEP, CLOCK_STRETCH, CLOCK_GLOBAL };

typedef struct { double p[N_PAR]; int clock; double T_i; } params;

/* MomentumReferences.evaluate: (y, yd, ydd, th, thd, thdd) at phase time t */
static void evaluate(const params *P, double t, double *out)
{
    const double *p = P->p;
    double period = p[P_TREF], r = 1.0;
    if ((P->clock == CLOCK_STEP || P->clock == CLOCK_STRETCH) && P->T_i > 0.0
        && P->T_i < INFINITY) {
        period = P->T_i;
        r = (P->clock == CLOCK_STRETCH) ? P->T_i / p[P_TREF] : 1.0;
    }
    double w = 2.0 * M_PI / period;
    double A = p[P_AY] * r * r;
    double a = w * t + p[P_PHIY];
    double sa = sin(a);
    double amp = p[P_AH] * p[P_M] * p[P_VC] * p[P_H] * r;
    double b = w * t + p[P_PHIH];
    double sb = sin(b), cb = cos(b);
    double H = amp * sb, Hd = amp * w * cb;
    double I = p[P_I];
    out[0] = p[P_H] + A * sa;
    out[1] = A * w * cos(a);
    out[2] = -A * w * w * sa;
    out[3] = -(amp / I) / w * cb;
    out[4] = H / I;
    out[5] = Hd / I;
}

/* momentum_forces (3-34) at state s (control_forces: the global clock adds t_offset) */
static void forces(const params *P, const double *s, double z_des, double t_i, double *f)
{
    const double *p = P->p;
    double M = p[P_M], I = p[P_I], h = p[P_H], g = p[P_G], th0 = p[P_TH0];
    double x = s[0], y = s[2], yd = s[3], H = M * s[4], H_int = M * s[5];
    double t = P->clock == CLOCK_GLOBAL ? t_i + p[P_TOFF] : t_i;
    double r[6];
    if (!(p[P_AY] == 0.0 && p[P_AH] == 0.0)) {
        evaluate(P, t, r);
    } else {
        r[0] = h; r[1] = 0.0; r[2] = 0.0;
        if (H == 0.0 && H_int == 0.0 && th0 == 0.0 && copysign(1.0, p[P_KPT]) > 0.0) {
            r[3] = r[4] = r[5] = 0.0;
        } else {
            evaluate(P, t, r);
            r[0] = h; r[1] = 0.0; r[2] = 0.0;
        }
    }
    double fy = M * (g + r[2] + p[P_KVY] * (r[1] - yd) + p[P_KPY] * (r[0] - y));
    double tz = I * (r[5] + p[P_KVT] * (r[4] - H / I) + p[P_KPT] * (r[3] - (th0 + H_int / I)));
    f[0] = (tz + (x - z_des) * fy) / y;
    f[1] = fy;
    f[2] = tz;
}

/* CwmPlant._rates: physical_rates_floats with f1 = (F_y/M - g)/y, f2 = T_z/(M y) */
static void rates(const params *P, double t, const double *s, double z, const double *ad,
                  double *k)
{
    const double *p = P->p;
    double f[3];
    forces(P, s, z, t, f);
    double M = p[P_M], g = p[P_G], y = s[2];
    double f1 = (f[1] / M - g) / y, f2 = f[2] / (M * y);
    k[0] = s[1];
    k[1] = (g / y + f1) * (s[0] - z) + f2 + ad[0];
    k[2] = s[3];
    k[3] = y * f1 + ad[1];
    k[4] = y * f2 + ad[2];
    k[5] = s[4];
}

static PyObject *tick(PyObject *self, PyObject *args)
{
    PyObject *s_obj, *par_obj;
    double z, t, T_i, h, wx, wy, wt;
    (void)self;
    if (!PyArg_ParseTuple(args, "OdddddddO", &s_obj, &z, &t, &T_i, &h, &wx, &wy, &wt,
                          &par_obj))
        return NULL;
    if (!PyTuple_Check(s_obj) || PyTuple_GET_SIZE(s_obj) != 6 || !PyTuple_Check(par_obj)
        || PyTuple_GET_SIZE(par_obj) != N_PAR) {
        PyErr_SetString(PyExc_ValueError, "tick: s must be a 6-tuple and par a 17-tuple");
        return NULL;
    }
    params P;
    double s[6], k1[6], k2[6], k3[6], k4[6], tmp[6], out[6], ad[3], f[3];
    for (int i = 0; i < 6; i++) {
        s[i] = PyFloat_AsDouble(PyTuple_GET_ITEM(s_obj, i));
    }
    for (int i = 0; i < N_PAR; i++) {
        P.p[i] = PyFloat_AsDouble(PyTuple_GET_ITEM(par_obj, i));
    }
    if (PyErr_Occurred()) return NULL;
    P.clock = (int)P.p[P_CLOCK];
    P.T_i = T_i;
    double M = P.p[P_M];
    ad[0] = wx / M; ad[1] = wy / M; ad[2] = wt / M;
    double hh = 0.5 * h;
    rates(&P, t, s, z, ad, k1);
    for (int i = 0; i < 6; i++) tmp[i] = s[i] + hh * k1[i];
    rates(&P, t + hh, tmp, z, ad, k2);
    for (int i = 0; i < 6; i++) tmp[i] = s[i] + hh * k2[i];
    rates(&P, t + hh, tmp, z, ad, k3);
    for (int i = 0; i < 6; i++) tmp[i] = s[i] + h * k3[i];
    rates(&P, t + h, tmp, z, ad, k4);
    double h6 = h / 6.0;
    for (int i = 0; i < 6; i++) out[i] = s[i] + h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    forces(&P, out, z, t + h, f);
    return Py_BuildValue("(ddddddddd)", out[0], out[1], out[2], out[3], out[4], out[5], f[0],
                         f[1], f[2]);
}

static PyMethodDef methods[] = {
    {"tick", tick, METH_VARARGS, "One RK4 tick of the CWM plant and the forces after it."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_cwm_kernel",
                                    "Compiled CWM plant tick (see pinwalk/_cwm_kernel.c).", -1,
                                    methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__cwm_kernel(void) { return PyModule_Create(&module); }
