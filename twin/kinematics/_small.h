/* Small dense arithmetic shared by the compiled kinematics (_rss.c, _serial.c). */
#ifndef TWIN_KINEMATICS_SMALL_H
#define TWIN_KINEMATICS_SMALL_H

#include <math.h>

/* x := A^-1 b for a 6 x 6 A (destroyed), by Gaussian elimination with partial pivoting, as
 * LAPACK's gesv; returns 1 on an exactly zero pivot (singular), else 0. */
static int solve6(double A[6][6], double b[6], double x[6]) {
    for (int k = 0; k < 6; k++) {
        int p = k;
        double best = fabs(A[k][k]);
        for (int i = k + 1; i < 6; i++)
            if (fabs(A[i][k]) > best) {
                best = fabs(A[i][k]);
                p = i;
            }
        if (best == 0.0)
            return 1;
        if (p != k) {
            for (int j = 0; j < 6; j++) {
                double t = A[k][j];
                A[k][j] = A[p][j];
                A[p][j] = t;
            }
            double t = b[k];
            b[k] = b[p];
            b[p] = t;
        }
        for (int i = k + 1; i < 6; i++) {
            double l = A[i][k] / A[k][k];
            for (int j = k + 1; j < 6; j++)
                A[i][j] -= l * A[k][j];
            b[i] -= l * b[k];
        }
    }
    for (int i = 5; i >= 0; i--) {
        double s = b[i];
        for (int j = i + 1; j < 6; j++)
            s -= A[i][j] * x[j];
        x[i] = s / A[i][i];
    }
    return 0;
}

/* W := the rotation of the rotation vector (x, y, z) [rad], by the formula of
 * frames.rotvec_to_R (Rodrigues, with its second-order series below 1e-9 rad). */
static void rodrigues(double x, double y, double z, double W[3][3]) {
    double th = sqrt(x * x + y * y + z * z), a, b;
    if (th < 1e-9) {
        a = 1.0;
        b = 0.5;
    } else {
        a = sin(th) / th;
        b = (1.0 - cos(th)) / (th * th);
    }
    double xy = b * (x * y), xz = b * (x * z), yz = b * (y * z);
    W[0][0] = 1.0 - b * (y * y + z * z);
    W[0][1] = xy - a * z;
    W[0][2] = xz + a * y;
    W[1][0] = xy + a * z;
    W[1][1] = 1.0 - b * (x * x + z * z);
    W[1][2] = yz - a * x;
    W[2][0] = xz - a * y;
    W[2][1] = yz + a * x;
    W[2][2] = 1.0 - b * (x * x + y * y);
}

#endif
