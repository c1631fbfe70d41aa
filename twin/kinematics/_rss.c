/* The 6-RSS robot's kinematics, compiled (twin/kinematics/rss.py): the forward kinematics'
 * Newton iteration, the closed-form leg IK and the rods' frames.
 *
 * rss.py holds the same arithmetic in numpy and Python floats and is the reference:
 * tests/kinematics/test_rss.py checks that both give the same numbers to rounding. The plant
 * closes the leader's loops with the FK once or twice a sample and places the rods once, the
 * leader's PD law takes two IKs a sample and PBLF-FF predicts with both, so their dozen small
 * array operations each are most of their cost in Python.
 *
 * geometry: B (6 x 3), u (6 x 3), d (6 x 3), crank, rod (56 doubles): base pivots and crank
 * directions in F_pb, platform joints in F_pe [m].
 *
 *   fk(geometry, q, guess, tol_m, max_iter, out) -> status
 *       q (6) [rad]; guess (3 x 4): the top three rows of T_pb_pe; out (4 x 4): the pose, of
 *       which the top three rows are written. status 0: converged (out
 *       holds the pose); 1: the loop Jacobian is singular; 2: a Newton step is not finite; 3: no
 *       convergence within max_iter. rss.py raises the same errors for them as its own loop does.
 *   ik(geometry, pose, branch, margin, lo, hi, check_limits, q) -> status
 *       pose (6): [x, y, z, gamma, beta, alpha] of F_pe in F_pb [m, rad]; q (6) [rad] out.
 *       status 0: q holds the crank angles; 1: a leg cannot close or is within margin of its
 *       singular (stretched or folded) configuration; 2: a crank angle lies outside [lo, hi]
 *       (only when check_limits). rss.py's own path then raises the error that names the leg.
 *   rods(geometry, q, T, out)
 *       T (3 x 4): the top three rows of T_pb_pe; out (6 x 7): each rod's crank tip [m] and
 *       orientation quaternion [x, y, z, w] in F_pb (z along the rod, as rss.rod_frames).
 *
 * Every array is a C-contiguous float64 array of the shape above (twin/_buffers.h checks them and
 * raises TypeError for a wrong one). Plain IEEE double arithmetic; the build turns floating-point
 * contraction off.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846 /* math.pi */
#endif

#include "../_buffers.h"
#include "_small.h"

/* Crank tip i [m] in F_pb at crank angle q [rad]: C_i = B_i + crank (cos q u_i + sin q e_z). */
static void crank_tip(const double *G, int i, double q, double tip[3]) {
    const double *B = G + 3 * i, *U = G + 18 + 3 * i, crank = G[54];
    double c = cos(q), s = sin(q);
    for (int r = 0; r < 3; r++)
        tip[r] = B[r] + crank * (c * U[r] + s * (r == 2 ? 1.0 : 0.0));
}

/* R := Rodrigues(w) @ R. */
static void turn(const double w[3], double R[3][3]) {
    double W[3][3], out[3][3];
    rodrigues(w[0], w[1], w[2], W);
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++)
            out[r][c] = W[r][0] * R[0][c] + W[r][1] * R[1][c] + W[r][2] * R[2][c];
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++)
            R[r][c] = out[r][c];
}

static PyObject *fk(PyObject *self, PyObject *args) {
    PyObject *o_geo, *o_q, *o_guess, *o_out;
    double tol;
    int max_iter;
    if (!PyArg_ParseTuple(args, "OOOdiO", &o_geo, &o_q, &o_guess, &tol, &max_iter, &o_out))
        return NULL;
    const BufferSpec spec[4] = {
        {o_geo, "geometry", 'd', 'r', 1, {56}},
        {o_q, "q", 'd', 'r', 1, {6}},
        {o_guess, "guess", 'd', 'r', 2, {3, 4}},
        {o_out, "out", 'd', 'w', 2, {4, 4}},
    };
    Py_buffer b[4];
    if (take_buffers("fk", spec, b, 4))
        return NULL;
    int status = 3;
    {
        const double *G = b[0].buf, *q = b[1].buf, *g = b[2].buf;
        double *out = b[3].buf;
        const double *D = G + 36, rod = G[55];
        double C[6][3], R[3][3], t[3];
        for (int i = 0; i < 6; i++)
            crank_tip(G, i, q[i], C[i]);
        for (int r = 0; r < 3; r++) {
            for (int c = 0; c < 3; c++)
                R[r][c] = g[4 * r + c];
            t[r] = g[4 * r + 3];
        }
        for (int it = 0; it < max_iter; it++) {
            double J[6][6], f[6], fmax = 0.0;
            for (int i = 0; i < 6; i++) {
                const double *d = D + 3 * i;
                double Rd[3], rr[3];
                for (int r = 0; r < 3; r++) {
                    Rd[r] = d[0] * R[r][0] + d[1] * R[r][1] + d[2] * R[r][2];
                    rr[r] = Rd[r] + t[r] - C[i][r];
                }
                J[i][0] = rr[0];
                J[i][1] = rr[1];
                J[i][2] = rr[2];
                J[i][3] = Rd[1] * rr[2] - Rd[2] * rr[1];
                J[i][4] = Rd[2] * rr[0] - Rd[0] * rr[2];
                J[i][5] = Rd[0] * rr[1] - Rd[1] * rr[0];
                f[i] = 0.5 * ((rr[0] * rr[0] + rr[1] * rr[1] + rr[2] * rr[2]) - rod * rod);
                if (fabs(f[i]) > fmax)
                    fmax = fabs(f[i]);
            }
            if (fmax / rod < tol) {
                status = 0;
                break;
            }
            double rhs[6], dx[6];
            for (int i = 0; i < 6; i++)
                rhs[i] = -f[i];
            if (solve6(J, rhs, dx)) {
                status = 1;
                break;
            }
            double step = 0.0;
            for (int i = 0; i < 6; i++)
                step += dx[i] * dx[i];
            step = sqrt(step);
            if (!isfinite(step)) {
                status = 2;
                break;
            }
            if (step > 0.05)
                for (int i = 0; i < 6; i++)
                    dx[i] = dx[i] * (0.05 / step);
            turn(dx + 3, R);
            for (int r = 0; r < 3; r++)
                t[r] = t[r] + dx[r];
            if (step < 1e-7 && tol >= 1e-12) {
                status = 0;
                break;
            }
        }
        if (status == 0)
            for (int r = 0; r < 3; r++) {
                for (int c = 0; c < 3; c++)
                    out[4 * r + c] = R[r][c];
                out[4 * r + 3] = t[r];
            }
    }
    release_buffers(b, 4);
    return PyLong_FromLong(status);
}

/* R = Rz(g) Ry(b) Rx(a): frames.rot_zyx's closed form. */
static void rot_zyx(double g, double b, double a, double R[3][3]) {
    double cg = cos(g), sg = sin(g), cb = cos(b), sb = sin(b), ca = cos(a), sa = sin(a);
    R[0][0] = cg * cb;
    R[0][1] = cg * sb * sa - sg * ca;
    R[0][2] = cg * sb * ca + sg * sa;
    R[1][0] = sg * cb;
    R[1][1] = sg * sb * sa + cg * ca;
    R[1][2] = sg * sb * ca - cg * sa;
    R[2][0] = -sb;
    R[2][1] = cb * sa;
    R[2][2] = cb * ca;
}

/* numpy's floor remainder of a by b > 0 (the sign of b; -0.0 never, +0.0 for an exact zero). */
static double floor_mod(double a, double b) {
    double m = fmod(a, b);
    if (m != 0.0) {
        if (m < 0.0)
            m += b;
    } else {
        m = copysign(0.0, b);
    }
    return m;
}

static PyObject *ik(PyObject *self, PyObject *args) {
    PyObject *o_geo, *o_pose, *o_q;
    double branch, margin, lo, hi;
    int check_limits;
    if (!PyArg_ParseTuple(args, "OOddddpO", &o_geo, &o_pose, &branch, &margin, &lo, &hi,
                          &check_limits, &o_q))
        return NULL;
    const BufferSpec spec[3] = {
        {o_geo, "geometry", 'd', 'r', 1, {56}},
        {o_pose, "pose", 'd', 'r', 1, {6}},
        {o_q, "q", 'd', 'w', 1, {6}},
    };
    Py_buffer b[3];
    if (take_buffers("ik", spec, b, 3))
        return NULL;
    int status = 0;
    {
        const double *G = b[0].buf, *p = b[1].buf;
        double *q = b[2].buf;
        const double *B = G, *U = G + 18, *D = G + 36, crank = G[54], rod = G[55];
        double R[3][3];
        rot_zyx(p[3], p[4], p[5], R);
        for (int i = 0; i < 6 && status == 0; i++) {
            const double *di = D + 3 * i;
            double v[3];
            for (int r = 0; r < 3; r++)
                v[r] = (di[0] * R[r][0] + di[1] * R[r][1] + di[2] * R[r][2]) + p[r] - B[3 * i + r];
            double A = v[0] * U[3 * i] + v[1] * U[3 * i + 1] + v[2] * U[3 * i + 2];
            double Bz = v[2];
            double C = ((v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) + crank * crank - rod * rod) /
                       (2.0 * crank);
            double rho = hypot(A, Bz);
            double ratio = C / (rho > 1e-15 ? rho : 1e-15);
            if (!(fabs(ratio) <= 1.0 - margin)) { /* NaN fails too */
                status = 1;
                break;
            }
            double qi = atan2(Bz, A) + branch * acos(ratio);
            q[i] = floor_mod(qi + M_PI, 2.0 * M_PI) - M_PI;
            if (check_limits && !(lo <= q[i] && q[i] <= hi))
                status = 2;
        }
    }
    release_buffers(b, 3);
    return PyLong_FromLong(status);
}

/* frames.quat_xyzw_from_rows: the unit quaternion [x, y, z, w] (w >= 0) of a rotation. */
static void quat_xyzw(const double m[3][3], double out[4]) {
    double tr = m[0][0] + m[1][1] + m[2][2], s, x, y, z, w;
    if (tr > 0.0) {
        s = sqrt(tr + 1.0) * 2.0;
        x = (m[2][1] - m[1][2]) / s;
        y = (m[0][2] - m[2][0]) / s;
        z = (m[1][0] - m[0][1]) / s;
        w = 0.25 * s;
    } else if (m[0][0] > m[1][1] && m[0][0] > m[2][2]) {
        s = sqrt(1.0 + m[0][0] - m[1][1] - m[2][2]) * 2.0;
        x = 0.25 * s;
        y = (m[0][1] + m[1][0]) / s;
        z = (m[0][2] + m[2][0]) / s;
        w = (m[2][1] - m[1][2]) / s;
    } else if (m[1][1] > m[2][2]) {
        s = sqrt(1.0 + m[1][1] - m[0][0] - m[2][2]) * 2.0;
        x = (m[0][1] + m[1][0]) / s;
        y = 0.25 * s;
        z = (m[1][2] + m[2][1]) / s;
        w = (m[0][2] - m[2][0]) / s;
    } else {
        s = sqrt(1.0 + m[2][2] - m[0][0] - m[1][1]) * 2.0;
        x = (m[0][2] + m[2][0]) / s;
        y = (m[1][2] + m[2][1]) / s;
        z = 0.25 * s;
        w = (m[1][0] - m[0][1]) / s;
    }
    double n = sqrt(x * x + y * y + z * z + w * w);
    if (w < 0.0)
        n = -n;
    out[0] = x / n;
    out[1] = y / n;
    out[2] = z / n;
    out[3] = w / n;
}

static PyObject *rods(PyObject *self, PyObject *args) {
    PyObject *o_geo, *o_q, *o_T, *o_out;
    if (!PyArg_ParseTuple(args, "OOOO", &o_geo, &o_q, &o_T, &o_out))
        return NULL;
    const BufferSpec spec[4] = {
        {o_geo, "geometry", 'd', 'r', 1, {56}},
        {o_q, "q", 'd', 'r', 1, {6}},
        {o_T, "T", 'd', 'r', 2, {3, 4}},
        {o_out, "out", 'd', 'w', 2, {6, 7}},
    };
    Py_buffer b[4];
    if (take_buffers("rods", spec, b, 4))
        return NULL;
    {
        const double *G = b[0].buf, *q = b[1].buf, *T = b[2].buf;
        double *out = b[3].buf;
        const double *D = G + 36;
        for (int i = 0; i < 6; i++) {
            const double *di = D + 3 * i;
            double tip[3], z[3], x[3], y[3];
            crank_tip(G, i, q[i], tip);
            for (int r = 0; r < 3; r++) {
                double top = (di[0] * T[4 * r] + di[1] * T[4 * r + 1] + di[2] * T[4 * r + 2]) +
                             T[4 * r + 3];
                z[r] = top - tip[r];
            }
            double n = sqrt(z[0] * z[0] + z[1] * z[1] + z[2] * z[2]);
            for (int r = 0; r < 3; r++)
                z[r] = z[r] / n;
            if (fabs(z[1]) < 0.9) {
                x[0] = z[2];
                x[1] = 0.0;
                x[2] = -z[0];
            } else {
                x[0] = 0.0;
                x[1] = -z[2];
                x[2] = z[1];
            }
            n = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
            for (int r = 0; r < 3; r++)
                x[r] = x[r] / n;
            y[0] = z[1] * x[2] - z[2] * x[1];
            y[1] = z[2] * x[0] - z[0] * x[2];
            y[2] = z[0] * x[1] - z[1] * x[0];
            const double m[3][3] = {{x[0], y[0], z[0]}, {x[1], y[1], z[1]}, {x[2], y[2], z[2]}};
            double *o = out + 7 * i;
            o[0] = tip[0];
            o[1] = tip[1];
            o[2] = tip[2];
            quat_xyzw(m, o + 3);
        }
    }
    release_buffers(b, 4);
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"fk", fk, METH_VARARGS, "6-RSS forward kinematics by Newton from a guess."},
    {"ik", ik, METH_VARARGS, "6-RSS closed-form leg IK of a platform pose."},
    {"rods", rods, METH_VARARGS, "The six rods' crank tips and orientations."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_rss", "The 6-RSS robot's kinematics, compiled.", -1, methods,
};

PyMODINIT_FUNC PyInit__rss(void) { return PyModule_Create(&module); }
