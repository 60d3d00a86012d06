/*
 * Small dense factorisations shared by the C kernels (_wbc_kernel.c, _sim_kernel.c): row-major
 * arrays, sizes up to a few dozen, plain loops in a fixed order (bit-reproducible).
 */
#ifndef PINWALK_DENSE_H
#define PINWALK_DENSE_H
#include <math.h>

/* Cholesky factor L (n x n, row-major, lower) of the symmetric matrix A (leading dimension
   lda; its upper triangle is read); 0 if A is not positive definite. */
static int dense_cholesky(int n, const double *A, int lda, double *L)
{
    for (int i = 0; i < n; i++) {
        for (int j = 0; j <= i; j++) {
            double a = A[j * lda + i];
            for (int l = 0; l < j; l++) a -= L[i * n + l] * L[j * n + l];
            if (i == j) {
                if (!(a > 0.0)) return 0;
                L[i * n + i] = sqrt(a);
            } else {
                L[i * n + j] = a / L[j * n + j];
            }
        }
    }
    return 1;
}

/* x = (L L^T)^-1 b by forward and back substitution (x may not alias b). */
static void dense_cholesky_solve(int n, const double *L, const double *b, double *x)
{
    for (int i = 0; i < n; i++) {
        double a = b[i];
        for (int l = 0; l < i; l++) a -= L[i * n + l] * x[l];
        x[i] = a / L[i * n + i];
    }
    for (int i = n - 1; i >= 0; i--) {
        double a = x[i];
        for (int l = i + 1; l < n; l++) a -= L[l * n + i] * x[l];
        x[i] = a / L[i * n + i];
    }
}

/* A X = B in place (A k x k is overwritten by its LU factors, B k x nrhs becomes X), LU with
   partial pivoting; 0 if A is singular. */
static int dense_lu_solve(int k, double *A, int nrhs, double *X)
{
    for (int c = 0; c < k; c++) {
        int p = c;
        double mx = fabs(A[c * k + c]);
        for (int i = c + 1; i < k; i++) {
            const double a = fabs(A[i * k + c]);
            if (a > mx) { mx = a; p = i; }
        }
        if (!(mx > 0.0)) return 0;
        if (p != c) {
            for (int j = 0; j < k; j++) {
                const double t = A[c * k + j]; A[c * k + j] = A[p * k + j]; A[p * k + j] = t;
            }
            for (int j = 0; j < nrhs; j++) {
                const double t = X[c * nrhs + j]; X[c * nrhs + j] = X[p * nrhs + j];
                X[p * nrhs + j] = t;
            }
        }
        for (int i = c + 1; i < k; i++) {
            const double f = A[i * k + c] / A[c * k + c];
            if (f == 0.0) continue;
            for (int j = c + 1; j < k; j++) A[i * k + j] -= f * A[c * k + j];
            for (int j = 0; j < nrhs; j++) X[i * nrhs + j] -= f * X[c * nrhs + j];
        }
    }
    for (int i = k - 1; i >= 0; i--) {
        for (int j = 0; j < nrhs; j++) {
            double s = X[i * nrhs + j];
            for (int l = i + 1; l < k; l++) s -= A[i * k + l] * X[l * nrhs + j];
            X[i * nrhs + j] = s / A[i * k + i];
        }
    }
    return 1;
}

#endif
