/* The serial arm's forward kinematics, Jacobian and Newton IK, compiled (twin/kinematics/serial.py).
 *
 * serial.py holds the same chain and iteration in Python floats and numpy and is the reference:
 * tests/kinematics/test_serial.py checks that both agree to rounding. The control loop asks for
 * the tip and its Jacobian a few times a sample; the planner solves the IK at every sample of a
 * course (most of a headless run's planning).
 *
 *   fk_jacobian(joints, head, q, T, J)
 *       T (4 x 4): the tip pose T_sb_se, of which the top three rows are written; J: J_g,s (6 x 6)
 *       or None.
 *   links(joints, q, base, out)
 *       out: the six links' frames base T_sb_li, top three rows each (6 x 12); base: top rows
 *       (3 x 4) of the frame the chain hangs from (T_pb_sb for the links in F_pb).
 *   ik(joints, head, target, q, tol_m, tol_rad, max_iter, J) -> (status, iterations, residual)
 *       Damped Newton (Levenberg-Marquardt) from q (6, updated in place) to the tip pose target
 *       (top three rows, 3 x 4); status 0: converged, J then holds the Jacobian there; 1: a
 *       singular step system; 3: not converged within max_iter (residual: the last error norm).
 *
 * joints (6 x 17): per joint its T_parent_joint's top rows (12), then k and sign (the axis is
 * sign e_k; k = -1 for another axis), then the axis (3). head (3 x 4): the tip's T_l6_se top
 * rows. All are C-contiguous float64 arrays of these shapes (twin/_buffers.h checks them). Plain IEEE double arithmetic; the build turns contraction off.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

#include "../_buffers.h"
#include "_small.h"

#define JOINT_LEN 17

typedef double Rows[3][4];

static void compose(const Rows A, const Rows B, Rows out) {
    for (int r = 0; r < 3; r++) {
        for (int c = 0; c < 3; c++)
            out[r][c] = A[r][0] * B[0][c] + A[r][1] * B[1][c] + A[r][2] * B[2][c];
        out[r][3] = A[r][0] * B[0][3] + A[r][1] * B[1][3] + A[r][2] * B[2][3] + A[r][3];
    }
}

/* The six links' frames from start (the base's rows): frames[i] := start T_sb_li. */
static void walk(const double *joints, const double *q, const Rows start, Rows frames[6]) {
    Rows cur, tmp;
    memcpy(cur, start, sizeof(cur));
    for (int i = 0; i < 6; i++) {
        const double *jt = joints + JOINT_LEN * i;
        Rows O;
        memcpy(O, jt, sizeof(O));
        compose(cur, O, tmp);
        memcpy(cur, tmp, sizeof(cur));
        int k = (int)jt[12];
        double sign = jt[13];
        if (k >= 0) {
            double angle = sign * q[i], c = cos(angle), s = sin(angle);
            int a = (k + 1) % 3, b = (k + 2) % 3;
            for (int r = 0; r < 3; r++) {
                double ra = cur[r][a], rb = cur[r][b];
                cur[r][a] = c * ra + s * rb;
                cur[r][b] = c * rb - s * ra;
            }
        } else {
            double R3[3][3];
            rodrigues(jt[14] * q[i], jt[15] * q[i], jt[16] * q[i], R3);
            Rows W = {{R3[0][0], R3[0][1], R3[0][2], 0.0},
                      {R3[1][0], R3[1][1], R3[1][2], 0.0},
                      {R3[2][0], R3[2][1], R3[2][2], 0.0}};
            compose(cur, W, tmp);
            memcpy(cur, tmp, sizeof(cur));
        }
        memcpy(frames[i], cur, sizeof(cur));
    }
}

/* The tip's rows T and, when J is not NULL, the geometric Jacobian J[row][joint]. */
static void chain(const double *joints, const double *head, const double *q, Rows T, double *J) {
    static const Rows identity = {{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}};
    Rows frames[6], H;
    walk(joints, q, identity, frames);
    memcpy(H, head, sizeof(H));
    compose(frames[5], H, T);
    if (J == NULL)
        return;
    double px = T[0][3], py = T[1][3], pz = T[2][3];
    for (int i = 0; i < 6; i++) {
        const double *jt = joints + JOINT_LEN * i;
        int k = (int)jt[12];
        double sign = jt[13], ax, ay, az;
        Rows *F = &frames[i];
        if (k >= 0) {
            ax = sign * (*F)[0][k];
            ay = sign * (*F)[1][k];
            az = sign * (*F)[2][k];
        } else {
            const double *u = jt + 14;
            ax = (*F)[0][0] * u[0] + (*F)[0][1] * u[1] + (*F)[0][2] * u[2];
            ay = (*F)[1][0] * u[0] + (*F)[1][1] * u[1] + (*F)[1][2] * u[2];
            az = (*F)[2][0] * u[0] + (*F)[2][1] * u[1] + (*F)[2][2] * u[2];
        }
        double rx = px - (*F)[0][3], ry = py - (*F)[1][3], rz = pz - (*F)[2][3];
        double col[6] = {ay * rz - az * ry, az * rx - ax * rz, ax * ry - ay * rx, ax, ay, az};
        for (int r = 0; r < 6; r++)
            J[6 * r + i] = col[r];
    }
}

/* The rotation vector of R (frames.R_to_rotvec's formula and branches). */
static void rotvec(const double m[3][3], double out[3]) {
    double c = (m[0][0] + m[1][1] + m[2][2] - 1.0) * 0.5;
    c = c > 1.0 ? 1.0 : (c < -1.0 ? -1.0 : c);
    double th = acos(c);
    double v[3] = {m[2][1] - m[1][2], m[0][2] - m[2][0], m[1][0] - m[0][1]};
    if (th < 1e-6) {
        for (int r = 0; r < 3; r++)
            out[r] = 0.5 * v[r];
        return;
    }
    if (th > M_PI - 1e-6) {
        double B[3][3];
        for (int r = 0; r < 3; r++)
            for (int cc = 0; cc < 3; cc++)
                B[r][cc] = 0.5 * (m[r][cc] + (r == cc ? 1.0 : 0.0));
        int k = 0;
        for (int r = 1; r < 3; r++)
            if (B[r][r] > B[k][k])
                k = r;
        double n = sqrt(B[k][0] * B[k][0] + B[k][1] * B[k][1] + B[k][2] * B[k][2]);
        for (int r = 0; r < 3; r++)
            out[r] = th * (B[k][r] / n);
        return;
    }
    double f = th / (2.0 * sin(th));
    for (int r = 0; r < 3; r++)
        out[r] = f * v[r];
}

static PyObject *fk_jacobian(PyObject *self, PyObject *args) {
    PyObject *o[5];
    if (!PyArg_ParseTuple(args, "OOOOO", &o[0], &o[1], &o[2], &o[3], &o[4]))
        return NULL;
    const BufferSpec spec[5] = {
        {o[0], "joints", 'd', 'r', 2, {6, JOINT_LEN}},
        {o[1], "head", 'd', 'r', 2, {3, 4}},
        {o[2], "q", 'd', 'r', 1, {6}},
        {o[3], "T", 'd', 'w', 2, {4, 4}},
        {o[4], "J", 'd', 'w', 2, {6, 6}},
    };
    int n = o[4] != Py_None ? 5 : 4; /* J is optional */
    Py_buffer b[5];
    if (take_buffers("fk_jacobian", spec, b, n))
        return NULL;
    Rows T;
    chain(b[0].buf, b[1].buf, b[2].buf, T, n == 5 ? (double *)b[4].buf : NULL);
    memcpy(b[3].buf, T, sizeof(T));
    release_buffers(b, n);
    Py_RETURN_NONE;
}

static PyObject *links(PyObject *self, PyObject *args) {
    PyObject *o[4];
    if (!PyArg_ParseTuple(args, "OOOO", &o[0], &o[1], &o[2], &o[3]))
        return NULL;
    const BufferSpec spec[4] = {
        {o[0], "joints", 'd', 'r', 2, {6, JOINT_LEN}},
        {o[1], "q", 'd', 'r', 1, {6}},
        {o[2], "base", 'd', 'r', 2, {3, 4}},
        {o[3], "out", 'd', 'w', 2, {6, 12}},
    };
    Py_buffer b[4];
    if (take_buffers("links", spec, b, 4))
        return NULL;
    Rows start, frames[6];
    memcpy(start, b[2].buf, sizeof(start));
    walk(b[0].buf, b[1].buf, start, frames);
    memcpy(b[3].buf, frames, sizeof(frames));
    release_buffers(b, 4);
    Py_RETURN_NONE;
}

static PyObject *ik(PyObject *self, PyObject *args) {
    PyObject *o[5];
    double tol_m, tol_rad;
    int max_iter;
    if (!PyArg_ParseTuple(args, "OOOOddiO", &o[0], &o[1], &o[2], &o[3], &tol_m, &tol_rad,
                          &max_iter, &o[4]))
        return NULL;
    const BufferSpec spec[5] = {
        {o[0], "joints", 'd', 'r', 2, {6, JOINT_LEN}},
        {o[1], "head", 'd', 'r', 2, {3, 4}},
        {o[2], "target", 'd', 'r', 2, {3, 4}},
        {o[3], "q", 'd', 'w', 1, {6}},
        {o[4], "J", 'd', 'w', 2, {6, 6}},
    };
    Py_buffer b[5];
    if (take_buffers("ik", spec, b, 5))
        return NULL;
    PyObject *result;
    {
        const double *joints = b[0].buf, *head = b[1].buf, *tg = b[2].buf;
        double *q = b[3].buf, *Jout = b[4].buf;
        int status = 3, it;
        double err_norm = INFINITY;
        for (it = 1; it <= max_iter; it++) {
            Rows T;
            double J[36];
            chain(joints, head, q, T, J);
            double e[6], M[3][3];
            for (int r = 0; r < 3; r++) {
                e[r] = tg[4 * r + 3] - T[r][3];
                for (int c = 0; c < 3; c++) /* target_R @ T_R^T */
                    M[r][c] = tg[4 * r] * T[c][0] + tg[4 * r + 1] * T[c][1] + tg[4 * r + 2] * T[c][2];
            }
            rotvec(M, e + 3);
            double np_ = sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
            double nr = sqrt(e[3] * e[3] + e[4] * e[4] + e[5] * e[5]);
            if (np_ < tol_m && nr < tol_rad) {
                memcpy(Jout, J, sizeof(J));
                status = 0;
                break;
            }
            err_norm = sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2] + e[3] * e[3] + e[4] * e[4] +
                            e[5] * e[5]);
            double mu = err_norm < 1e-2 ? err_norm : 1e-2, mu2 = mu * mu * 1e-2;
            double A[6][6], y[6], rhs[6];
            for (int r = 0; r < 6; r++) {
                for (int c = 0; c < 6; c++) {
                    double s = 0.0;
                    for (int k = 0; k < 6; k++)
                        s += J[6 * r + k] * J[6 * c + k];
                    A[r][c] = s + (r == c ? mu2 : 0.0);
                }
                rhs[r] = e[r];
            }
            if (solve6(A, rhs, y)) {
                status = 1;
                break;
            }
            double dq[6], step = 0.0;
            for (int c = 0; c < 6; c++) {
                double s = 0.0;
                for (int r = 0; r < 6; r++)
                    s += J[6 * r + c] * y[r];
                dq[c] = s;
                step += s * s;
            }
            step = sqrt(step);
            if (step > 0.3)
                for (int c = 0; c < 6; c++)
                    dq[c] *= 0.3 / step;
            for (int c = 0; c < 6; c++)
                q[c] += dq[c];
        }
        result = Py_BuildValue("iid", status, it > max_iter ? max_iter : it, err_norm);
    }
    release_buffers(b, 5);
    return result;
}

static PyMethodDef methods[] = {
    {"fk_jacobian", fk_jacobian, METH_VARARGS, "The arm's tip pose and Jacobian."},
    {"ik", ik, METH_VARARGS, "The arm's damped Newton IK."},
    {"links", links, METH_VARARGS, "The six links' frames from a base frame."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_serial", "The serial arm's kinematics, compiled.", -1, methods,
};

PyMODINIT_FUNC PyInit__serial(void) { return PyModule_Create(&module); }
