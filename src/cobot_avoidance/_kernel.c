/*
 * Compiled control step of cobot_avoidance: the same law as the plain numpy/Pinocchio path of
 * controller.py (eqs. 4-17 of Scalera et al. 2021), in one call, without allocations.
 *
 * The kinematic chain is not hard-coded: Controller extracts it from the Pinocchio model at build
 * time (joint placements, joint axes, end-effector placement, control points, segments), and the
 * tests compare this kernel with the Pinocchio-based path on random states.
 *
 * Layout of the `chain` array (float64), for a serial chain of NJ = 6 revolute joints:
 *   [15*i .. 15*i+14]  joint i+1: placement rotation R (row-major, 9), translation t (3), axis u (3)
 *   [90 .. 101]        end-effector frame in joint 6: rotation (9), translation (3)
 *   [102 .. 137]       9 control points: (joint index, offset x, y, z) in that joint's frame
 *   [138 .. 161]       8 segments: (proximal point, distal point, carrying joint)
 * `prm`: r_inf, r_sup, v_inf, v_sup, r_min, v_rep, k_e, eps, lambda_max, qd_max.
 * `out`: see OUT_* below.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <numpy/arrayobject.h>
#include <math.h>
#include <string.h>

#define NJ 6
#define NP 9
#define NS 8

enum {
    OUT_QD = 0, OUT_QD_RAW = 6, OUT_SATURATED = 12, OUT_SEGMENT = 13, OUT_OBSTACLE = 14, OUT_DISTANCE = 15,
    OUT_X = 16, OUT_POINT = 17, OUT_DIRECTION = 20, OUT_CLEARANCE = 23, OUT_RADIUS = 24, OUT_ACTIVATION = 25,
    OUT_ERROR = 26, OUT_SIGMA_MIN = 32, OUT_DAMPED = 33, OUT_EE_POS = 34, OUT_EE_ROT = 37, OUT_NONFINITE = 46,
    OUT_SIZE = 48
};

#define DIRECTION_EPS 1e-9
#define DROP_RCOND 1e-7

static void mat3_mul(const double *A, const double *B, double *C)
{
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            C[3 * i + j] = A[3 * i] * B[j] + A[3 * i + 1] * B[3 + j] + A[3 * i + 2] * B[6 + j];
}

static void mat3_vec(const double *A, const double *x, double *y)
{
    for (int i = 0; i < 3; i++)
        y[i] = A[3 * i] * x[0] + A[3 * i + 1] * x[1] + A[3 * i + 2] * x[2];
}

static void cross3(const double *a, const double *b, double *c)
{
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

/* Rotation by angle th about the unit axis u (Rodrigues). Exact for the x, y, z axes. */
static void axis_rotation(const double *u, double th, double *R)
{
    double c = cos(th), s = sin(th), v = 1.0 - c;
    double x = u[0], y = u[1], z = u[2];
    R[0] = c + x * x * v;     R[1] = x * y * v - z * s; R[2] = x * z * v + y * s;
    R[3] = y * x * v + z * s; R[4] = c + y * y * v;     R[5] = y * z * v - x * s;
    R[6] = z * x * v - y * s; R[7] = z * y * v + x * s; R[8] = c + z * z * v;
}

/*
 * Symmetric eigen-decomposition of an m x m matrix (m <= 6) by cyclic Jacobi rotations.
 * G is overwritten; eigenvalues in w, eigenvectors in the columns of V (row-major m x m).
 */
static void jacobi_eigen(double *G, int m, double *w, double *V)
{
    for (int i = 0; i < m; i++)
        for (int j = 0; j < m; j++)
            V[i * m + j] = (i == j) ? 1.0 : 0.0;
    for (int sweep = 0; sweep < 60; sweep++) {
        double off = 0.0, diag = 0.0;
        for (int i = 0; i < m; i++) {
            diag += G[i * m + i] * G[i * m + i];
            for (int j = i + 1; j < m; j++)
                off += G[i * m + j] * G[i * m + j];
        }
        if (off <= 1e-32 * diag || off < 1e-300)
            break;
        for (int p = 0; p < m - 1; p++) {
            for (int q = p + 1; q < m; q++) {
                double gpq = G[p * m + q];
                if (fabs(gpq) < 1e-300)
                    continue;
                double theta = (G[q * m + q] - G[p * m + p]) / (2.0 * gpq);
                double t = (theta >= 0 ? 1.0 : -1.0) / (fabs(theta) + sqrt(theta * theta + 1.0));
                double c = 1.0 / sqrt(t * t + 1.0), s = t * c;
                for (int k = 0; k < m; k++) { /* G <- G J */
                    double gkp = G[k * m + p], gkq = G[k * m + q];
                    G[k * m + p] = c * gkp - s * gkq;
                    G[k * m + q] = s * gkp + c * gkq;
                }
                for (int k = 0; k < m; k++) { /* G <- J^T G */
                    double gpk = G[p * m + k], gqk = G[q * m + k];
                    G[p * m + k] = c * gpk - s * gqk;
                    G[q * m + k] = s * gpk + c * gqk;
                }
                for (int k = 0; k < m; k++) {
                    double vkp = V[k * m + p], vkq = V[k * m + q];
                    V[k * m + p] = c * vkp - s * vkq;
                    V[k * m + q] = s * vkp + c * vkq;
                }
            }
        }
    }
    for (int i = 0; i < m; i++)
        w[i] = G[i * m + i];
}

/* Eigenvalues of a symmetric m x m matrix (m <= 6): Householder tridiagonalisation, then implicit
 * QL with Wilkinson-like shifts (the tqli scheme). G is overwritten. Returns 0 on success. */
static int sym_eigenvalues(double *G, int m, double *d)
{
    double e[6];
    for (int k = 0; k + 2 < m; k++) {
        double norm2 = 0.0;
        for (int i = k + 1; i < m; i++)
            norm2 += G[i * m + k] * G[i * m + k];
        double xnorm = sqrt(norm2);
        if (xnorm == 0.0)
            continue;
        double x0 = G[(k + 1) * m + k];
        double alpha = x0 > 0.0 ? -xnorm : xnorm;
        double v[6] = {0, 0, 0, 0, 0, 0};
        for (int i = k + 1; i < m; i++)
            v[i] = G[i * m + k];
        v[k + 1] -= alpha;
        double vn2 = 0.0;
        for (int i = k + 1; i < m; i++)
            vn2 += v[i] * v[i];
        if (vn2 == 0.0)
            continue;
        double inv = 1.0 / sqrt(vn2);
        for (int i = k + 1; i < m; i++)
            v[i] *= inv;
        /* A <- H A H on the trailing block, H = I - 2 v v^T: p = A v, K = v.p, q = p - K v */
        double pv[6] = {0, 0, 0, 0, 0, 0}, K = 0.0;
        for (int i = k + 1; i < m; i++) {
            double acc = 0.0;
            for (int j = k + 1; j < m; j++)
                acc += G[i * m + j] * v[j];
            pv[i] = acc;
            K += v[i] * acc;
        }
        for (int i = k + 1; i < m; i++)
            pv[i] -= K * v[i];
        for (int i = k + 1; i < m; i++)
            for (int j = k + 1; j < m; j++)
                G[i * m + j] -= 2.0 * (v[i] * pv[j] + pv[i] * v[j]);
        G[(k + 1) * m + k] = G[k * m + (k + 1)] = alpha;
        for (int i = k + 2; i < m; i++)
            G[i * m + k] = G[k * m + i] = 0.0;
    }
    for (int i = 0; i < m; i++) {
        d[i] = G[i * m + i];
        e[i] = (i + 1 < m) ? G[(i + 1) * m + i] : 0.0;
    }
    for (int l = 0; l < m; l++) {
        int iter = 0, mm;
        do {
            for (mm = l; mm < m - 1; mm++) {
                double dd = fabs(d[mm]) + fabs(d[mm + 1]);
                if (fabs(e[mm]) <= 1e-16 * dd)
                    break;
            }
            if (mm != l) {
                if (iter++ == 60)
                    return -1;
                double g = (d[l + 1] - d[l]) / (2.0 * e[l]);
                double r = sqrt(g * g + 1.0);
                g = d[mm] - d[l] + e[l] / (g + (g >= 0.0 ? fabs(r) : -fabs(r)));
                double s = 1.0, c = 1.0, p = 0.0;
                int i;
                for (i = mm - 1; i >= l; i--) {
                    double f = s * e[i], b = c * e[i];
                    e[i + 1] = (r = sqrt(f * f + g * g)); /* values are Jacobian-sized: no overflow */
                    if (r == 0.0) {
                        d[i + 1] -= p;
                        e[mm] = 0.0;
                        break;
                    }
                    s = f / r;
                    c = g / r;
                    g = d[i + 1] - p;
                    r = (d[i] - g) * s + 2.0 * c * b;
                    d[i + 1] = g + (p = s * r);
                    g = c * r - b;
                }
                if (r == 0.0 && i >= l)
                    continue;
                d[l] -= p;
                e[l] = g;
                e[mm] = 0.0;
            }
        } while (mm != l);
    }
    return 0;
}

/* Solve (G + lam2 I) y = b by Cholesky (G symmetric m x m, row-major). Returns 0 on success. */
static int cholesky_solve(const double *G, int m, double lam2, const double *b, double *y)
{
    double L[36];
    for (int i = 0; i < m; i++) {
        for (int j = 0; j <= i; j++) {
            double acc = G[i * m + j] + (i == j ? lam2 : 0.0);
            for (int k = 0; k < j; k++)
                acc -= L[i * m + k] * L[j * m + k];
            if (i == j) {
                if (!(acc > 0.0))
                    return -1;
                L[i * m + i] = sqrt(acc);
            } else {
                L[i * m + j] = acc / L[j * m + j];
            }
        }
    }
    double z[6];
    for (int i = 0; i < m; i++) {
        double acc = b[i];
        for (int k = 0; k < i; k++)
            acc -= L[i * m + k] * z[k];
        z[i] = acc / L[i * m + i];
    }
    for (int i = m - 1; i >= 0; i--) {
        double acc = z[i];
        for (int k = i + 1; k < m; k++)
            acc -= L[k * m + i] * y[k];
        y[i] = acc / L[i * m + i];
    }
    return 0;
}

/*
 * Damped least squares, eq. (4): x = A^T (A A^T + lambda^2 I)^-1 b for A (m x 6, row-major), m <= 6,
 * with lambda^2 = 0 if sigma_min >= eps, else (1 - (sigma_min/eps)^2) lambda_max^2.
 * Returns lambda^2; sigma_min in *smin. sigma_min comes from the eigenvalues of A A^T; the solve is a
 * Cholesky factorisation of A A^T + lambda^2 I. Without damping and with a (numerically) singular A,
 * directions with sigma <= DROP_RCOND * sigma_max are left out (as the plain path does), through a
 * Jacobi eigen-decomposition.
 */
static double dls_solve(const double *A, int m, const double *b, double eps, double lmax, double *x, double *smin)
{
    double G[36], G2[36], V[36], w[6], y[6], z[6];
    for (int i = 0; i < m; i++)
        for (int j = i; j < m; j++) {
            double acc = 0.0;
            for (int k = 0; k < NJ; k++)
                acc += A[i * NJ + k] * A[j * NJ + k];
            G[i * m + j] = G[j * m + i] = acc;
        }
    memcpy(G2, G, sizeof(double) * (size_t)(m * m));
    int fast = sym_eigenvalues(G2, m, w) == 0;
    if (!fast) {
        memcpy(G2, G, sizeof(double) * (size_t)(m * m));
        jacobi_eigen(G2, m, w, V);
    }
    double wmin = w[0], wmax = w[0];
    for (int i = 1; i < m; i++) {
        if (w[i] < wmin) wmin = w[i];
        if (w[i] > wmax) wmax = w[i];
    }
    double sigma_min = sqrt(wmin > 0.0 ? wmin : 0.0);
    double lam2 = 0.0;
    if (sigma_min < eps) {
        double r = sigma_min / eps;
        lam2 = (1.0 - r * r) * lmax * lmax;
    }
    *smin = sigma_min;
    double drop = (lam2 > 0.0) ? -1.0 : DROP_RCOND * DROP_RCOND * (wmax > 0.0 ? wmax : 0.0);
    if (!(fast && wmin > drop && cholesky_solve(G, m, lam2, b, y) == 0)) {
        if (fast) { /* eigenvectors are needed to leave directions out */
            memcpy(G2, G, sizeof(double) * (size_t)(m * m));
            jacobi_eigen(G2, m, w, V);
        }
        for (int k = 0; k < m; k++) { /* y = V diag(1/(w + lam2)) V^T b */
            double acc = 0.0;
            for (int i = 0; i < m; i++)
                acc += V[i * m + k] * b[i];
            double den = w[k] + lam2;
            z[k] = (w[k] <= drop || den <= 1e-24) ? 0.0 : acc / den;
        }
        for (int i = 0; i < m; i++) {
            double acc = 0.0;
            for (int k = 0; k < m; k++)
                acc += V[i * m + k] * z[k];
            y[i] = acc;
        }
    }
    for (int j = 0; j < NJ; j++) { /* x = A^T y */
        double acc = 0.0;
        for (int i = 0; i < m; i++)
            acc += A[i * NJ + j] * y[i];
        x[j] = acc;
    }
    return lam2;
}

/* A float64, C-contiguous, aligned ndarray of n values (n < 0: any size), else NULL with TypeError. */
static double *array_data(PyObject *obj, Py_ssize_t n, int writable, const char *name, Py_ssize_t *size)
{
    if (!PyArray_Check(obj)) {
        PyErr_Format(PyExc_TypeError, "%s: expected a numpy array", name);
        return NULL;
    }
    PyArrayObject *a = (PyArrayObject *)obj;
    int need = NPY_ARRAY_C_CONTIGUOUS | NPY_ARRAY_ALIGNED | (writable ? NPY_ARRAY_WRITEABLE : 0);
    if (PyArray_TYPE(a) != NPY_DOUBLE || !PyArray_CHKFLAGS(a, need)) {
        PyErr_Format(PyExc_TypeError, "%s: expected a C-contiguous float64 array", name);
        return NULL;
    }
    Py_ssize_t len = PyArray_SIZE(a);
    if (n >= 0 && len != n) {
        PyErr_Format(PyExc_TypeError, "%s: expected %zd values, got %zd", name, n, len);
        return NULL;
    }
    if (size)
        *size = len;
    return (double *)PyArray_DATA(a);
}

/*
 * step(consts, q, p_d, R_d, v_d, w_d, obs_p, obs_v, obs_r, last_out, out, mode, avoidance, relative, scale)
 * consts = chain (162) | prm (10) | link_r (8); last_out: the previous result vector (its q-dot is
 * used by the relative-speed ramp); out: written.
 */
static PyObject *kernel_step(PyObject *self, PyObject *const *argv, Py_ssize_t argc)
{
    (void)self;
    if (argc != 15) {
        PyErr_SetString(PyExc_TypeError, "step() takes 15 arguments");
        return NULL;
    }
    static const char *names[11] = {"consts", "q", "target.position", "target.rotation", "target.linear_velocity",
                                    "target.angular_velocity", "obstacles.positions", "obstacles.velocities",
                                    "obstacles.radii", "last_out", "out"};
    static const Py_ssize_t sizes[11] = {180, NJ, 3, 9, 3, 3, -1, -1, -1, OUT_SIZE, OUT_SIZE};
    double *ptr[11];
    Py_ssize_t len[11];
    for (int i = 0; i < 11; i++)
        if ((ptr[i] = array_data(argv[i], sizes[i], i == 10, names[i], &len[i])) == NULL)
            return NULL;
    int flag[4];
    for (int i = 0; i < 4; i++) {
        long v = PyLong_AsLong(argv[11 + i]);
        if (v == -1 && PyErr_Occurred())
            return NULL;
        flag[i] = (int)v;
    }
    const int mode = flag[0], avoidance = flag[1], relative = flag[2], scale = flag[3];
    Py_ssize_t M = len[8];
    if (len[6] != 3 * M || len[7] != 3 * M) {
        PyErr_SetString(PyExc_TypeError, "obstacles: positions and velocities must be (M, 3) for radii (M,)");
        return NULL;
    }
    const double *chain = ptr[0], *prm = ptr[0] + 162, *link_r = ptr[0] + 172, *q = ptr[1];
    const double *p_d = ptr[2], *R_d = ptr[3], *v_d = ptr[4], *w_d = ptr[5];
    const double *obs_p = ptr[6], *obs_v = ptr[7], *obs_r = ptr[8], *last_qd = ptr[9] + OUT_QD;
    double *out = ptr[10];

    const double r_inf = prm[0], r_sup = prm[1], v_inf = prm[2], v_sup = prm[3], r_min = prm[4], v_rep = prm[5];
    const double k_e = prm[6], eps = prm[7], lmax = prm[8], qd_max = prm[9];

    /* Forward kinematics: world rotation R[j], origin p[j] and axis w[j] of each joint (j = 0: world). */
    double R[NJ + 1][9], p[NJ + 1][3], w[NJ + 1][3];
    memset(R[0], 0, sizeof(R[0]));
    R[0][0] = R[0][4] = R[0][8] = 1.0;
    p[0][0] = p[0][1] = p[0][2] = 0.0;
    w[0][0] = w[0][1] = w[0][2] = 0.0;
    for (int j = 1; j <= NJ; j++) {
        const double *c = chain + 15 * (j - 1);
        double Rp[9], Rq[9], tmp[3];
        mat3_mul(R[j - 1], c, Rp);
        mat3_vec(R[j - 1], c + 9, tmp);
        for (int k = 0; k < 3; k++)
            p[j][k] = p[j - 1][k] + tmp[k];
        axis_rotation(c + 12, q[j - 1], Rq);
        mat3_mul(Rp, Rq, R[j]);
        mat3_vec(R[j], c + 12, w[j]);
    }
    double Ree[9], pee[3], tmp[3];
    mat3_mul(R[NJ], chain + 90, Ree);
    mat3_vec(R[NJ], chain + 99, tmp);
    for (int k = 0; k < 3; k++)
        pee[k] = p[NJ][k] + tmp[k];
    double P[NP][3];
    for (int k = 0; k < NP; k++) {
        const double *s = chain + 102 + 4 * k;
        int j = (int)s[0];
        mat3_vec(R[j], s + 1, tmp);
        for (int i = 0; i < 3; i++)
            P[k][i] = p[j][i] + tmp[i];
    }
    for (int i = 0; i < 3; i++)
        P[NP - 1][i] = pee[i];

    /* End-effector Jacobian (world-aligned), eq. (2): column j = [w_j x (p_ee - p_j); w_j]. */
    double J[6 * NJ];
    for (int j = 1; j <= NJ; j++) {
        double r[3], v[3];
        for (int i = 0; i < 3; i++)
            r[i] = pee[i] - p[j][i];
        cross3(w[j], r, v);
        for (int i = 0; i < 3; i++) {
            J[i * NJ + (j - 1)] = v[i];
            J[(3 + i) * NJ + (j - 1)] = w[j][i];
        }
    }

    /* CLIK term, eqs. (11)-(12). */
    double e[6], xdot[6], qd[NJ], smin;
    for (int i = 0; i < 3; i++)
        e[i] = p_d[i] - pee[i];
    double Mx[9]; /* M = R_d R^T */
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            Mx[3 * i + j] = R_d[3 * i] * Ree[3 * j] + R_d[3 * i + 1] * Ree[3 * j + 1] + R_d[3 * i + 2] * Ree[3 * j + 2];
    e[3] = 0.5 * (Mx[7] - Mx[5]);
    e[4] = 0.5 * (Mx[2] - Mx[6]);
    e[5] = 0.5 * (Mx[3] - Mx[1]);
    for (int i = 0; i < 3; i++) {
        xdot[i] = v_d[i] + k_e * e[i];
        xdot[3 + i] = w_d[i] + k_e * e[3 + i];
    }
    double lam2 = dls_solve(J, 6, xdot, eps, lmax, qd, &smin);

    /* Closest obstacle-link pair, eqs. (6)-(8). Ties resolve as numpy's argmin over the
     * (segment, obstacle) table: obstacle-major here, but a later obstacle must be strictly closer,
     * and equal distances only arise for the same or coincident obstacles. */
    double best = INFINITY, clearance = INFINITY, best_x = 0.0;
    Py_ssize_t best_m = -1;
    int best_s = -1, nonfinite = 0;
    { /* x * 0 is NaN iff x is NaN or inf; four sums keep the adds independent */
        double c0 = 0.0, c1 = 0.0, c2 = 0.0, c3 = 0.0;
        Py_ssize_t n3 = 3 * M, i = 0;
        for (; i + 4 <= n3; i += 4) {
            c0 += obs_p[i] * 0.0 + obs_v[i] * 0.0;
            c1 += obs_p[i + 1] * 0.0 + obs_v[i + 1] * 0.0;
            c2 += obs_p[i + 2] * 0.0 + obs_v[i + 2] * 0.0;
            c3 += obs_p[i + 3] * 0.0 + obs_v[i + 3] * 0.0;
        }
        for (; i < n3; i++)
            c0 += obs_p[i] * 0.0 + obs_v[i] * 0.0;
        for (Py_ssize_t m = 0; m < M; m++)
            c1 += obs_r[m] * 0.0;
        if (c0 + c1 + c2 + c3 != 0.0)
            nonfinite = 1;
    }
    double sa[NS][3], sdl[NS][3], sinv[NS], slr[NS], sc[NS][3], sh[NS];
    int smov[NS];
    for (int s = 0; s < NS; s++) {
        const double *sg = chain + 138 + 3 * s;
        const double *a = P[(int)sg[0]], *b = P[(int)sg[1]];
        for (int i = 0; i < 3; i++) {
            sa[s][i] = a[i];
            sdl[s][i] = b[i] - a[i];
        }
        double len2 = sdl[s][0] * sdl[s][0] + sdl[s][1] * sdl[s][1] + sdl[s][2] * sdl[s][2];
        sinv[s] = 1.0 / len2;
        for (int i = 0; i < 3; i++)
            sc[s][i] = a[i] + 0.5 * sdl[s][i]; /* bounding sphere of the segment */
        sh[s] = 0.5 * sqrt(len2);
        slr[s] = link_r[s];
        smov[s] = ((int)sg[2]) > 0;
    }
    for (Py_ssize_t m = 0; m < M; m++) {
        const double *po = obs_p + 3 * m;
        const double ro = obs_r[m];
        for (int s = 0; s < NS; s++) {
            /* d = |f| - ro - lr matters only if below `bound` (best for a movable segment, the
             * clearance for the base), i.e. |f| < lim; |po - centre| - half-length <= |f| rules
             * most far pairs out before the exact computation. */
            double lim = (smov[s] ? best : clearance) + ro + slr[s];
            if (!(lim > 0.0))
                continue;
            if (lim < INFINITY) {
                double g0 = po[0] - sc[s][0], g1 = po[1] - sc[s][1], g2 = po[2] - sc[s][2];
                double L = lim + sh[s];
                if (g0 * g0 + g1 * g1 + g2 * g2 >= L * L)
                    continue;
            }
            double dp0 = po[0] - sa[s][0], dp1 = po[1] - sa[s][1], dp2 = po[2] - sa[s][2];
            double x = (sdl[s][0] * dp0 + sdl[s][1] * dp1 + sdl[s][2] * dp2) * sinv[s];
            x = x < 0.0 ? 0.0 : (x > 1.0 ? 1.0 : x);
            double f0 = dp0 - x * sdl[s][0], f1 = dp1 - x * sdl[s][1], f2 = dp2 - x * sdl[s][2];
            double ff = f0 * f0 + f1 * f1 + f2 * f2;
            if (!(ff < lim * lim)) /* also skips NaN */
                continue;
            double d = sqrt(ff) - ro - slr[s];
            if (d < clearance)
                clearance = d;
            if (smov[s] && d < best) {
                best = d;
                best_s = s;
                best_m = m;
                best_x = x;
            }
        }
    }
    double radius = 0.0, a_v = 0.0, pr[3] = {0, 0, 0}, dir[3] = {0, 0, 0};
    if (best_s >= 0) {
        const double *sg = chain + 138 + 3 * best_s;
        const double *a = P[(int)sg[0]], *b = P[(int)sg[1]];
        int jc = (int)sg[2];
        double dl[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
        for (int i = 0; i < 3; i++)
            pr[i] = a[i] + best_x * dl[i];
        double v[3] = {pr[0] - obs_p[3 * best_m], pr[1] - obs_p[3 * best_m + 1], pr[2] - obs_p[3 * best_m + 2]};
        double n = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
        if (n > DIRECTION_EPS) {
            for (int i = 0; i < 3; i++)
                dir[i] = v[i] / n;
        } else { /* centre on the axis: horizontal perpendicular z x axis, or world x */
            double h = hypot(dl[0], dl[1]);
            if (h < 1e-12) {
                dir[0] = 1.0;
            } else {
                dir[0] = -dl[1] / h;
                dir[1] = dl[0] / h;
            }
        }
        /* J_0p of P_r, eq. (10): columns j <= jc: w_j x (P_r - p_j). */
        double J0p[3 * NJ];
        memset(J0p, 0, sizeof(J0p));
        for (int j = 1; j <= jc; j++) {
            double r[3], c[3];
            for (int i = 0; i < 3; i++)
                r[i] = pr[i] - p[j][i];
            cross3(w[j], r, c);
            for (int i = 0; i < 3; i++)
                J0p[i * NJ + (j - 1)] = c[i];
        }
        double sv[3] = {obs_v[3 * best_m], obs_v[3 * best_m + 1], obs_v[3 * best_m + 2]};
        if (relative) {
            for (int i = 0; i < 3; i++) {
                double acc = 0.0;
                for (int j = 0; j < NJ; j++)
                    acc += J0p[i * NJ + j] * last_qd[j];
                sv[i] -= acc;
            }
        }
        double speed = sqrt(sv[0] * sv[0] + sv[1] * sv[1] + sv[2] * sv[2]);
        /* radius ramp, Fig. 4a */
        if (speed <= v_inf)
            radius = r_inf;
        else if (speed >= v_sup)
            radius = r_sup;
        else
            radius = r_inf + (speed - v_inf) / (v_sup - v_inf) * (r_sup - r_inf);
        if (avoidance) { /* activation, eq. (13) */
            if (best <= r_min)
                a_v = 1.0;
            else if (best >= radius)
                a_v = 0.0;
            else {
                double t = (best - radius) / (r_min - radius);
                a_v = t * t;
            }
        }
        if (a_v > 0.0) { /* perturbation, eqs. (11), (14)-(15), (16)-(17) */
            double A[6 * NJ], rhs[6] = {0, 0, 0, 0, 0, 0}, qrep[NJ], s2;
            int rows = mode == 1 ? 3 : (mode == 2 ? 5 : 6);
            memcpy(A, J0p, sizeof(J0p));
            if (rows > 3)
                memcpy(A + 3 * NJ, J + 3 * NJ, (size_t)(rows - 3) * NJ * sizeof(double));
            for (int i = 0; i < 3; i++)
                rhs[i] = a_v * v_rep * dir[i];
            dls_solve(A, rows, rhs, eps, lmax, qrep, &s2);
            for (int j = 0; j < NJ; j++)
                qd[j] += qrep[j];
        }
    }

    /* A non-finite command (from a non-finite q or target) is never sent: zero, and flagged. */
    int bad = 0;
    for (int j = 0; j < NJ; j++) {
        out[OUT_QD_RAW + j] = qd[j];
        if (!isfinite(qd[j]))
            bad = 1;
    }
    if (bad) {
        for (int j = 0; j < NJ; j++)
            qd[j] = 0.0;
        nonfinite |= 2;
    }
    /* Joint-speed saturation. */
    double peak = 0.0;
    for (int j = 0; j < NJ; j++)
        if (fabs(qd[j]) > peak)
            peak = fabs(qd[j]);
    int saturated = peak > qd_max;
    for (int j = 0; j < NJ; j++) {
        double v = qd[j];
        if (saturated) {
            if (scale)
                v = v * (qd_max / peak);
            v = v > qd_max ? qd_max : (v < -qd_max ? -qd_max : v); /* (after scale: its rounding) */
        }
        out[OUT_QD + j] = v;
    }
    out[OUT_SATURATED] = saturated;
    out[OUT_SEGMENT] = best_s;
    out[OUT_OBSTACLE] = (double)best_m;
    out[OUT_DISTANCE] = best;
    out[OUT_X] = best_x;
    for (int i = 0; i < 3; i++) {
        out[OUT_POINT + i] = pr[i];
        out[OUT_DIRECTION + i] = dir[i];
        out[OUT_EE_POS + i] = pee[i];
    }
    out[OUT_CLEARANCE] = clearance;
    out[OUT_RADIUS] = radius;
    out[OUT_ACTIVATION] = a_v;
    for (int i = 0; i < 6; i++)
        out[OUT_ERROR + i] = e[i];
    out[OUT_SIGMA_MIN] = smin;
    out[OUT_DAMPED] = lam2 > 0.0;
    for (int i = 0; i < 9; i++)
        out[OUT_EE_ROT + i] = Ree[i];
    out[OUT_NONFINITE] = nonfinite; /* bit 1: obstacle data, bit 2: command */
    out[OUT_SIZE - 1] = 0.0;          /* spare */
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"step", (PyCFunction)(void (*)(void))kernel_step, METH_FASTCALL, "One control cycle (see controller.py); writes into `out`."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_kernel", "Compiled control step of cobot_avoidance.",
                                    -1, methods};

PyMODINIT_FUNC PyInit__kernel(void)
{
    import_array();
    PyObject *m = PyModule_Create(&module);
    if (m == NULL)
        return NULL;
    PyModule_AddIntConstant(m, "OUT_SIZE", OUT_SIZE);
    PyModule_AddIntConstant(m, "CHAIN_SIZE", 162);
    return m;
}
