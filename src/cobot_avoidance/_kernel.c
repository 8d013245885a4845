/*
 * Compiled control step of cobot_avoidance: the same law as the numpy/Pinocchio reference in
 * controller.py (eqs. 4-17 of Chiriatti et al., Machines 2021), in one call, without allocations.
 *
 * It mirrors the Python phases, with the same names and in the same order (step()):
 *   kinematics -> task_term (shaped_task_rhs with limits) -> separation (monitor: ISO/TS 15066 speed
 *   and separation monitoring, the task scaled) -> closest_pair -> contact (safety_radius or
 *   iso_radius, activation, repulsion_direction) -> extra_contacts (floor_candidates, self_candidates:
 *   the environment's pair sources) -> the law -> saturate (paper and clik laws) -> limit (track) -> pack
 * with three laws (layout.KERNEL_LAWS; clik: the task's q-dot alone, laws.ClikLaw):
 *   paper_law:  perturbation (+ escape) of the closest pair, eqs. (11), (14), (16);
 *   smooth_law: laws.SmoothLaw, the safe preset's: pairs (every engaged pair, at most SMOOTH_MAX_PAIRS,
 *               laws.strongest) -> smooth_rows (row_target, escape_target, hold_distance, the mode's
 *               rows) -> weighted_solve (active set; stacked_system, least_squares by Householder QR).
 * kernel_plan() checks and copies a controller's constants once (Plan); kernel_step() only parses one cycle's
 * arrays (parse_step), calls step() and returns the result vector.
 *
 * The kinematic chain is not hard-coded: Controller extracts it from the Pinocchio model
 * (controller._chain_array). Layout of `chain` (float64):
 *   [0] nj, [1] np, [2] ns                       joints, control points, segments
 *   then nj x 15: joint placement rotation R (row-major, 9), translation t (3), axis u (3)
 *   then 12:      end-effector frame in the last joint: rotation (9), translation (3)
 *   then np x 4:  control points: (joint index, offset x, y, z in that joint's frame)
 *   then ns x 3:  segments: (proximal point, distal point, carrying joint; 0 = fixed base)
 *   then ns x 2:  the environment's data per segment: (the floor can approach it: 1/0, fitted capsule radius)
 *   then 1 + 2 x npairs: npairs, then the self pairs (distal segment, proximal segment), environment.SelfPairs
 * The floor is the plane z = prm[PRM_FLOOR_HEIGHT] (NaN: no floor); without self pairs npairs is 0.
 * `prm` follows layout.PARAMS then layout.STEP_PARAMS (PRM_* in _layout.h); `out` follows layout.FIELDS (OUT_*).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <numpy/arrayobject.h>
#include <math.h>
#include <string.h>

#include "_layout.h" /* generated from layout.py by setup.py */

/* The bound tests of the obstacle scans run for every (obstacle, segment) pair: inlined wherever used. */
#if defined(__GNUC__)
#define SCAN_INLINE static inline __attribute__((always_inline))
#else
#define SCAN_INLINE static inline
#endif

#define NP_MAX 20
#define NS_MAX 20

/* ----------------------------------------------------------------------------------------------
 * Small linear algebra
 * -------------------------------------------------------------------------------------------- */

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

static double dot3(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

static double dot_n(const double *a, const double *b, int n)
{
    double acc = 0.0;
    for (int i = 0; i < n; i++)
        acc += a[i] * b[i];
    return acc;
}

/* +1 if the first of m's z, y, x components that is not ~0 is positive, else -1. */
static double up_sign(double mx, double my, double mz)
{
    double c = fabs(mz) > 1e-12 ? mz : (fabs(my) > 1e-12 ? my : mx);
    return c < 0.0 ? -1.0 : 1.0;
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

/* Symmetric eigen-decomposition of an m x m matrix (m <= NJ_MAX) by cyclic Jacobi rotations.
 * G is overwritten; eigenvalues in w, eigenvectors in the columns of V (row-major m x m). */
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

/* Householder tridiagonalisation of a symmetric m x m matrix, in place: diagonal d, sub-diagonal e. */
static void tridiagonalise(double *G, int m, double *d, double *e)
{
    for (int k = 0; k + 2 < m; k++) {
        double norm2 = 0.0;
        for (int i = k + 1; i < m; i++)
            norm2 += G[i * m + k] * G[i * m + k];
        double xnorm = sqrt(norm2);
        if (xnorm == 0.0)
            continue;
        double alpha = G[(k + 1) * m + k] > 0.0 ? -xnorm : xnorm;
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
}

/* Eigenvalues of a symmetric tridiagonal matrix (d, e) by implicit QL with shifts (tqli). */
static int tridiagonal_ql(double *d, double *e, int m)
{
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

/* Eigenvalues of a symmetric m x m matrix (m <= 6); G is overwritten. Returns 0 on success. */
static int sym_eigenvalues(double *G, int m, double *d)
{
    double e[6];
    tridiagonalise(G, m, d, e);
    return tridiagonal_ql(d, e, m);
}

/* Cholesky factor L (row-major, lower) of G + lam2 I, G symmetric m x m (m <= NJ_MAX). Returns 0 on
 * success, -1 if a pivot is not positive. */
static int cholesky_factor(const double *G, int m, double lam2, double *L)
{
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
    return 0;
}

/* y = (L L^T)^-1 b by forward and back substitution. */
static void cholesky_back(const double *L, int m, const double *b, double *y)
{
    double z[NJ_MAX];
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
}

/* Solve (G + lam2 I) y = b by Cholesky (G symmetric m x m, row-major). Returns 0 on success. */
static int cholesky_solve(const double *G, int m, double lam2, const double *b, double *y)
{
    double L[NJ_MAX * NJ_MAX];
    if (cholesky_factor(G, m, lam2, L) != 0)
        return -1;
    cholesky_back(L, m, b, y);
    return 0;
}

/* lambda^2 of eq. (4): 0 if sigma_min >= eps, else (1 - (sigma_min/eps)^2) lambda_max^2. */
static double damping_factor(double sigma_min, double eps, double lmax)
{
    if (sigma_min >= eps)
        return 0.0;
    double r = sigma_min / eps;
    return (1.0 - r * r) * lmax * lmax;
}

/*
 * Damped least squares, eq. (4): x = A^T (A A^T + lambda^2 I)^-1 b for A (m x n, row-major), m <= 6,
 * n <= NJ_MAX. Returns lambda^2; sigma_min in *smin. sigma_min comes from the eigenvalues of A A^T;
 * the solve is a Cholesky factorisation of A A^T + lambda^2 I. Without damping and with a
 * (numerically) singular A, directions with sigma <= DROP_RCOND * sigma_max are left out (as
 * inverse.damped_pinv does), through a Jacobi eigen-decomposition.
 */
static double dls_solve(const double *A, int m, int n, const double *b, double eps, double lmax, double *x,
                        double *smin)
{
    double G[36], G2[36], V[36], w[6], y[6], z[6];
    for (int i = 0; i < m; i++)
        for (int j = i; j < m; j++)
            G[i * m + j] = G[j * m + i] = dot_n(A + i * n, A + j * n, n);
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
    double sigma_min = (m <= n) ? sqrt(wmin > 0.0 ? wmin : 0.0) : 0.0;
    double lam2 = damping_factor(sigma_min, eps, lmax);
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
    for (int j = 0; j < n; j++) { /* x = A^T y */
        double acc = 0.0;
        for (int i = 0; i < m; i++)
            acc += A[i * n + j] * y[i];
        x[j] = acc;
    }
    return lam2;
}

/* ----------------------------------------------------------------------------------------------
 * The chain and the state of one step
 * -------------------------------------------------------------------------------------------- */

typedef struct {
    int nj, np, ns;
    const double *joints;   /* nj x 15 */
    const double *ee;       /* 12 */
    const double *points;   /* np x 4 */
    const double *segments; /* ns x 3 */
    const double *env;      /* ns x 2: reaches the floor, fitted radius */
    int npairs;
    const double *pairs;    /* npairs x 2: (distal, proximal) segments */
    int ncaps;              /* self-only capsule pairs (environment.CapsulePair) */
    const double *caps;     /* ncaps x 9: s, t0, t1, r_s, o, t0, t1, r_o, hold [m] (controller._environment_array) */
} Chain;

typedef struct {
    double R[NJ_MAX + 1][9], p[NJ_MAX + 1][3], w[NJ_MAX + 1][3]; /* joint frames, index 0 = world */
    double Ree[9], pee[3];                                     /* end-effector pose */
    double P[NP_MAX][3];                                       /* control points */
    double J[6 * NJ_MAX];                                      /* end-effector Jacobian, 6 x nj */
} Kinematics;

typedef struct {
    double e[6], xdot[6], qd[NJ_MAX], sigma_min, lam2;
    double ff[6]; /* x-dot_d, the reference's own twist within xdot */
} TaskTerm;

typedef struct {
    int segment;         /* -1: none */
    Py_ssize_t obstacle; /* -1: none */
    double distance, x, clearance, point[3], witness[3];
} Pair;

typedef struct {
    double r_inf, r_sup, v_inf, v_sup, r_min, v_rep, k_e, eps, lmax, qd_max, dt, floor_height;
    double ssm_latency, ssm_stop_latency, ssm_margin, data_age; /* separation.py: [s], tau [s], M [m], age [s] */
    double task_yield; /* Params.task_yield: 1 the smooth law's task feedback yields (yielding_task), 0 not */
} Prm;

/* Read the chain header; returns 0 if the sizes are consistent with `len`. */
static int parse_chain(const double *c, Py_ssize_t len, Chain *ch)
{
    if (len < 3)
        return -1;
    ch->nj = (int)c[0];
    ch->np = (int)c[1];
    ch->ns = (int)c[2];
    if (ch->nj < 1 || ch->nj > NJ_MAX || ch->np < 2 || ch->np > NP_MAX || ch->ns < 1 || ch->ns > NS_MAX)
        return -1;
    const Py_ssize_t base = 3 + 15 * ch->nj + 12 + 4 * ch->np + 3 * ch->ns + 2 * ch->ns;
    if (len < base + 1)
        return -1;
    ch->npairs = (int)c[base];
    if (ch->npairs < 0 || ch->npairs > SELF_PAIRS_MAX || len < base + 2 + 2 * ch->npairs)
        return -1;
    const Py_ssize_t cbase = base + 2 + 2 * ch->npairs;
    ch->ncaps = (int)c[cbase - 1];
    if (ch->ncaps < 0 || ch->ncaps > SELF_CAPSULES_MAX || len != cbase + 9 * ch->ncaps)
        return -1;
    ch->caps = c + cbase;
    for (int k = 0; k < ch->ncaps; k++) {
        const double *cp = ch->caps + 9 * k;
        if ((int)cp[0] < 0 || (int)cp[0] >= ch->ns || (int)cp[4] < 0 || (int)cp[4] >= ch->ns || !(cp[8] >= 0.0))
            return -1;
    }
    ch->joints = c + 3;
    ch->ee = ch->joints + 15 * ch->nj;
    ch->points = ch->ee + 12;
    ch->segments = ch->points + 4 * ch->np;
    ch->env = ch->segments + 3 * ch->ns;
    ch->pairs = c + base + 1;
    for (int k = 0; k < 2 * ch->npairs; k++)
        if ((int)ch->pairs[k] < 0 || (int)ch->pairs[k] >= ch->ns)
            return -1;
    for (int k = 0; k < ch->np; k++)
        if ((int)ch->points[4 * k] < 0 || (int)ch->points[4 * k] > ch->nj)
            return -1;
    for (int s = 0; s < ch->ns; s++) {
        const double *sg = ch->segments + 3 * s;
        if ((int)sg[0] < 0 || (int)sg[0] >= ch->np || (int)sg[1] < 0 || (int)sg[1] >= ch->np || (int)sg[2] < 0
            || (int)sg[2] > ch->nj)
            return -1;
    }
    return 0;
}

static Prm parse_prm(const double *p)
{
    Prm r = {p[PRM_R_INF], p[PRM_R_SUP], p[PRM_V_INF], p[PRM_V_SUP], p[PRM_R_MIN], p[PRM_V_REP],
             p[PRM_K_E], p[PRM_EPS], p[PRM_LAMBDA_MAX], p[PRM_QD_MAX], p[PRM_DT], p[PRM_FLOOR_HEIGHT],
             p[PRM_SSM_LATENCY], p[PRM_SSM_STOP_LATENCY], p[PRM_SSM_MARGIN], p[PRM_DATA_AGE], p[PRM_TASK_YIELD]};
    return r;
}

/* ----------------------------------------------------------------------------------------------
 * Phases (the names of controller.py's numpy reference)
 * -------------------------------------------------------------------------------------------- */

/* Forward kinematics, control points and the end-effector Jacobian (world-aligned), eq. (2). */
static void kinematics(const Chain *ch, const double *q, Kinematics *k)
{
    double tmp[3];
    memset(k->R[0], 0, sizeof(k->R[0]));
    k->R[0][0] = k->R[0][4] = k->R[0][8] = 1.0;
    memset(k->p[0], 0, sizeof(k->p[0]));
    memset(k->w[0], 0, sizeof(k->w[0]));
    for (int j = 1; j <= ch->nj; j++) {
        const double *c = ch->joints + 15 * (j - 1);
        double Rp[9], Rq[9];
        mat3_mul(k->R[j - 1], c, Rp);
        mat3_vec(k->R[j - 1], c + 9, tmp);
        for (int i = 0; i < 3; i++)
            k->p[j][i] = k->p[j - 1][i] + tmp[i];
        axis_rotation(c + 12, q[j - 1], Rq);
        mat3_mul(Rp, Rq, k->R[j]);
        mat3_vec(k->R[j], c + 12, k->w[j]);
    }
    const int last = ch->nj;
    mat3_mul(k->R[last], ch->ee, k->Ree);
    mat3_vec(k->R[last], ch->ee + 9, tmp);
    for (int i = 0; i < 3; i++)
        k->pee[i] = k->p[last][i] + tmp[i];
    for (int m = 0; m < ch->np; m++) {
        const double *s = ch->points + 4 * m;
        int j = (int)s[0];
        mat3_vec(k->R[j], s + 1, tmp);
        for (int i = 0; i < 3; i++)
            k->P[m][i] = k->p[j][i] + tmp[i];
    }
    for (int i = 0; i < 3; i++) /* the last control point is the end-effector frame origin */
        k->P[ch->np - 1][i] = k->pee[i];
    const int n = ch->nj;
    for (int j = 1; j <= n; j++) { /* column j: [w_j x (p_ee - p_j); w_j] */
        double r[3], v[3];
        for (int i = 0; i < 3; i++)
            r[i] = k->pee[i] - k->p[j][i];
        cross3(k->w[j], r, v);
        for (int i = 0; i < 3; i++) {
            k->J[i * n + (j - 1)] = v[i];
            k->J[(3 + i) * n + (j - 1)] = k->w[j][i];
        }
    }
}

/* e_o = 1/2 (n x n_e + s x s_e + a x a_e), eq. (12): the axial vector of M - M^T, M = R_d R^T. */
static void orientation_error(const double *Ree, const double *R_d, double *eo)
{
    double M[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            M[3 * i + j] = R_d[3 * i] * Ree[3 * j] + R_d[3 * i + 1] * Ree[3 * j + 1] + R_d[3 * i + 2] * Ree[3 * j + 2];
    eo[0] = 0.5 * (M[7] - M[5]);
    eo[1] = 0.5 * (M[2] - M[6]);
    eo[2] = 0.5 * (M[3] - M[1]);
}

/* ----------------------------------------------------------------------------------------------
 * Acceleration and jerk limits (limits.py)
 * -------------------------------------------------------------------------------------------- */

/* limits.capacity: the largest acceleration along a task row r the joints can give within
 * |q-ddot_j| <= qdd_max_j, sum_j qdd_max_j |r_j|, in the row's unit per second. */
static double capacity(const double *row, const double *qdd_max, int n)
{
    double acc = 0.0;
    for (int j = 0; j < n; j++)
        acc += qdd_max[j] * fabs(row[j]);
    return acc;
}

/* limits.reaction_time: how long a feedback term plans to coast before its braking acts, in [s]: dt plus
 * the slowest joint's jerk-limited reversal of its acceleration, 2 qdd_max / qddd_max (0 without a
 * jerk limit); 0 when no acceleration limit is finite. */
static double reaction_time(const double *qdd_max, const double *qddd_max, double dt, int n)
{
    int any = 0;
    double ramp = 0.0;
    for (int j = 0; j < n; j++) {
        any |= isfinite(qdd_max[j]) != 0;
        if (isfinite(qdd_max[j]) && isfinite(qddd_max[j]) && qddd_max[j] > 0.0)
            ramp = fmax(ramp, 2.0 * qdd_max[j] / qddd_max[j]);
    }
    return any ? dt + ramp : 0.0;
}

/* limits.shaped_gain: gain * error near zero, at most the speed v from which accel brakes to rest at
 * the target after coasting `delay` [s], v delay + v^2 / (2 accel) = error; gain * error when accel is
 * infinite. */
static double shaped_gain(double error, double gain, double accel, double delay)
{
    if (!isfinite(accel))
        return gain * error;
    double a = fmax(accel, 0.0);
    if (a == 0.0)
        return 0.0;
    double linear = gain * error, braking = a * (sqrt(delay * delay + 2.0 * fmax(error, 0.0) / a) - delay);
    return braking < linear ? braking : linear;
}

/* limits.shaped_task_rhs: x-dot_d + K e of eq. (11) with the position and the orientation errors'
 * feedback speeds shaped by shaped_gain with BRAKING_SHARE of the joints' capacity along them
 * (qdd_finite: every qdd_max is finite; else the capacity is infinite). */
static void shaped_task_rhs(const double *e, const double *ff, double k_e, const double *J, int nj,
                            const double *qdd_max, int qdd_finite, double delay, double *rhs)
{
    memcpy(rhs, ff, 6 * sizeof(double));
    for (int blk = 0; blk < 6; blk += 3) {
        double size = sqrt(dot3(e + blk, e + blk)), u[3], row[NJ_MAX], accel = INFINITY;
        if (size == 0.0)
            continue;
        for (int i = 0; i < 3; i++)
            u[i] = e[blk + i] / size;
        if (qdd_finite) {
            for (int j = 0; j < nj; j++)
                row[j] = u[0] * J[blk * nj + j] + u[1] * J[(blk + 1) * nj + j] + u[2] * J[(blk + 2) * nj + j];
            accel = BRAKING_SHARE * capacity(row, qdd_max, nj);
        }
        double gain = shaped_gain(size, k_e, accel, delay);
        for (int i = 0; i < 3; i++)
            rhs[blk + i] += u[i] * gain;
    }
}

/* limits.track: one step of jerk-limited velocity tracking per joint, from the previous command v and
 * its acceleration a towards target; qdd_max, qddd_max may be infinite. */
static void track(const double *v, const double *a, const double *target, const double *qdd_max,
                  const double *qddd_max, double dt, int n, double *v_next, double *a_next)
{
    for (int j = 0; j < n; j++) {
        double e = target[j] - v[j], jerk = qddd_max[j], a_star;
        if (isfinite(jerk)) { /* the acceleration whose step plus a ramp to zero lands on the target */
            double sg = e > 0.0 ? 1.0 : (e < 0.0 ? -1.0 : 0.0);
            a_star = sg * jerk * (sqrt(dt * dt + 2.0 * fabs(e) / jerk) - dt);
        } else {
            a_star = e / dt;
        }
        double lo = fmax(a[j] - jerk * dt, -qdd_max[j]), hi = fmin(a[j] + jerk * dt, qdd_max[j]);
        a_next[j] = fmin(fmax(a_star, lo), hi);
        v_next[j] = v[j] + a_next[j] * dt;
    }
}

/* CLIK term, eqs. (11)-(12): q-dot_task = J* (x-dot_d + K e); with `shape` the feedback shaped by
 * the acceleration limits (shaped_task_rhs). */
static void task_term(const Kinematics *k, int nj, const double *p_d, const double *R_d, const double *v_d,
                      const double *w_d, const Prm *prm, const double *qdd_max, int qdd_finite, int shape,
                      double delay, TaskTerm *t)
{
    for (int i = 0; i < 3; i++)
        t->e[i] = p_d[i] - k->pee[i];
    orientation_error(k->Ree, R_d, t->e + 3);
    for (int i = 0; i < 3; i++) {
        t->ff[i] = v_d[i];
        t->ff[3 + i] = w_d[i];
    }
    if (shape) {
        shaped_task_rhs(t->e, t->ff, prm->k_e, k->J, nj, qdd_max, qdd_finite, delay, t->xdot);
    } else {
        for (int i = 0; i < 3; i++) {
            t->xdot[i] = v_d[i] + prm->k_e * t->e[i];
            t->xdot[3 + i] = w_d[i] + prm->k_e * t->e[3 + i];
        }
    }
    t->lam2 = dls_solve(k->J, 6, nj, t->xdot, prm->eps, prm->lmax, t->qd, &t->sigma_min);
}

/* Obstacle data flags: bit 0 some value is NaN/inf; bit 2 a radius is negative. */
static int obstacle_flags(const double *const *arrays, const Py_ssize_t *lengths, int n_arrays, const double *obs_r,
                          Py_ssize_t M)
{
    /* x * 0 is NaN iff x is NaN or inf; four sums keep the adds independent */
    double c0 = 0.0, c1 = 0.0, c2 = 0.0, c3 = 0.0;
    int flags = 0;
    for (int k = 0; k < n_arrays; k++) {
        const double *x = arrays[k];
        Py_ssize_t n = lengths[k], i = 0;
        for (; i + 4 <= n; i += 4) {
            c0 += x[i] * 0.0;
            c1 += x[i + 1] * 0.0;
            c2 += x[i + 2] * 0.0;
            c3 += x[i + 3] * 0.0;
        }
        for (; i < n; i++)
            c0 += x[i] * 0.0;
    }
    for (Py_ssize_t m = 0; m < M; m++)
        if (obs_r[m] < 0.0)
            flags |= 4;
    if (c0 + c1 + c2 + c3 != 0.0)
        flags |= 1;
    return flags;
}

/* The obstacles of one step: capsules (a sphere: a = b) and boxes (obstacles.BoxSet's arrays). */
typedef struct {
    Py_ssize_t M, K;
    const double *a, *b, *va, *vb, *r; /* M x 3, M x 3, M x 3, M x 3, M */
    int spheres;                       /* b is a and vb is va: the point-segment fast path */
    const double *bc, *bR, *bh, *bv, *bw; /* boxes: centres K x 3, rotations K x 9 (row-major), half extents,
                                            velocities, angular velocities K x 3 */
    Py_ssize_t nb, n_order;               /* a cloud's index (clouds.CloudIndex): nb blocks, 0 if none */
    const double *blocks, *order;         /* nb x BLOCK_FIELDS, the capsules block by block (M) */
} ObstacleSet;

/* Segment-segment closest points (geometry.segment_segment_distances, Ericson 5.1.9, with the
 * middle of the overlap for parallel segments). Returns the distance; s on [p1, p1 + d1], t on the core. */
static double segment_segment(const double *p1, const double *d1, double a, const double *p2, const double *q2,
                              double *s_out, double *t_out)
{
    double d2[3] = {q2[0] - p2[0], q2[1] - p2[1], q2[2] - p2[2]}, r[3] = {p1[0] - p2[0], p1[1] - p2[1], p1[2] - p2[2]};
    double e = dot3(d2, d2), c = dot3(d1, r), f = dot3(d2, r), bb = dot3(d1, d2), s, t;
    int deg1 = a <= DEGENERATE_LENGTH2, deg2 = e <= DEGENERATE_LENGTH2;
    if (deg1 && deg2) {
        s = t = 0.0;
    } else if (deg1) {
        s = 0.0;
        t = f / e;
        t = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
    } else {
        double s_proj = -c / a;
        s_proj = s_proj < 0.0 ? 0.0 : (s_proj > 1.0 ? 1.0 : s_proj);
        if (deg2) {
            s = s_proj;
            t = 0.0;
        } else {
            double s_end = (bb - c) / a;
            s_end = s_end < 0.0 ? 0.0 : (s_end > 1.0 ? 1.0 : s_end);
            double denom = a * e - bb * bb;
            if (denom <= PARALLEL_TOL * a * e) {
                s = 0.5 * (s_proj + s_end);
            } else {
                s = (bb * f - c * e) / denom;
                s = s < 0.0 ? 0.0 : (s > 1.0 ? 1.0 : s);
            }
            t = (bb * s + f) / e;
            if (t < 0.0) {
                s = s_proj;
                t = 0.0;
            } else if (t > 1.0) {
                s = s_end;
                t = 1.0;
            }
        }
    }
    double g[3];
    for (int i = 0; i < 3; i++)
        g[i] = r[i] + s * d1[i] - t * d2[i];
    *s_out = s;
    *t_out = t;
    return sqrt(dot3(g, g));
}

/* Signed distance of a point from the box [-h, h] in its own frame (negative inside). */
static double box_sd(const double *p, const double *h)
{
    double q0 = fabs(p[0]) - h[0], q1 = fabs(p[1]) - h[1], q2 = fabs(p[2]) - h[2]; /* (comparisons, not libm) */
    double o0 = q0 > 0.0 ? q0 : 0.0, o1 = q1 > 0.0 ? q1 : 0.0, o2 = q2 > 0.0 ? q2 : 0.0;
    double top = q0 > q1 ? q0 : q1;
    top = top > q2 ? top : q2;
    return sqrt(o0 * o0 + o1 * o1 + o2 * o2) + (top < 0.0 ? top : 0.0);
}

/* The candidate parameters t of the face planes p_i = +-h_i (also written to `faces`, nf of them) and
 * the mid-planes p_i = 0, in the box frame (p0 + t u); returns the number written to `cands`. */
static int plane_candidates(const double *p0, const double *u, const double *h, double *cands, double *faces,
                            int *nf)
{
    int nc = 0;
    *nf = 0;
    for (int i = 0; i < 3; i++) {
        if (u[i] != 0.0) {
            double t1 = (h[i] - p0[i]) / u[i], t2 = (-h[i] - p0[i]) / u[i];
            cands[nc++] = t1;
            faces[(*nf)++] = t1;
            cands[nc++] = t2;
            faces[(*nf)++] = t2;
            cands[nc++] = -p0[i] / u[i];
        }
    }
    return nc;
}

/* The candidates |p_i| - h_i = |p_j| - h_j (where two faces are equally near), appended at cands[nc]. */
static int bisector_candidates(const double *p0, const double *u, const double *h, double *cands, int nc)
{
    for (int i = 0; i < 3; i++)
        for (int j = i + 1; j < 3; j++)
            for (int a_ = 0; a_ < 2; a_++)
                for (int b_ = 0; b_ < 2; b_++) {
                    double si = a_ ? -1.0 : 1.0, sj = b_ ? -1.0 : 1.0, den = si * u[i] - sj * u[j];
                    if (den != 0.0)
                        cands[nc++] = (h[i] - h[j] - si * p0[i] + sj * p0[j]) / den;
                }
    return nc;
}

/* Each outside piece's stationary point (the pieces lie between the face crossings in (0, 1), sorted
 * as knots), appended at cands[nc]. */
static int piece_candidates(const double *p0, const double *u, const double *h, const double *faces, int nf,
                            double *cands, int nc)
{
    double knots[8];
    int nk = 0;
    knots[nk++] = 0.0;
    knots[nk++] = 1.0;
    for (int k = 0; k < nf; k++)
        if (faces[k] > 0.0 && faces[k] < 1.0)
            knots[nk++] = faces[k];
    for (int i = 1; i < nk; i++) /* insertion sort of the knots */
        for (int j = i; j > 0 && knots[j - 1] > knots[j]; j--) {
            double tmp = knots[j];
            knots[j] = knots[j - 1];
            knots[j - 1] = tmp;
        }
    for (int k = 0; k + 1 < nk; k++) {
        double tm = 0.5 * (knots[k] + knots[k + 1]), num = 0.0, den = 0.0;
        for (int i = 0; i < 3; i++) {
            double pm = p0[i] + tm * u[i];
            if (fabs(pm) > h[i]) {
                double sg = pm > 0.0 ? 1.0 : -1.0;
                num -= (sg * p0[i] - h[i]) * sg * u[i];
                den += u[i] * u[i];
            }
        }
        if (den > 0.0)
            cands[nc++] = num / den;
    }
    return nc;
}

/* The t of least signed distance among the candidates: the middle of those within BOX_TIE of it. */
static double best_candidate(const double *p0, const double *u, const double *h, const double *cands, int nc)
{
    double sds[40], best = INFINITY;
    for (int k = 0; k < nc; k++) {
        double t = cands[k];
        if (!(t >= 0.0 && t <= 1.0)) { /* numpy clamps it onto the candidate 0 or 1, already evaluated */
            sds[k] = INFINITY;
            continue;
        }
        double p[3] = {p0[0] + t * u[0], p0[1] + t * u[1], p0[2] + t * u[2]};
        sds[k] = box_sd(p, h);
        if (sds[k] < best)
            best = sds[k];
    }
    double tmin = INFINITY, tmax = -INFINITY;
    for (int k = 0; k < nc; k++)
        if (sds[k] <= best + BOX_TIE) {
            if (cands[k] < tmin) tmin = cands[k];
            if (cands[k] > tmax) tmax = cands[k];
        }
    return 0.5 * (tmin + tmax);
}

/* The box point w nearest to p and the unit normal n from the box towards p, both in the box frame (R:
 * the box's rotation, for the mid-plane's tie). Outside: the clamped point; inside: the nearest face, or
 * the mean normal of the faces as near (an edge). */
static void box_witness(const double *p, const double *h, const double *R, double *w, double *n)
{
    double q[3] = {fabs(p[0]) - h[0], fabs(p[1]) - h[1], fabs(p[2]) - h[2]}, qmax = fmax(q[0], fmax(q[1], q[2]));
    memset(n, 0, 3 * sizeof(double));
    if (qmax > 0.0) {
        for (int i = 0; i < 3; i++)
            w[i] = p[i] < -h[i] ? -h[i] : (p[i] > h[i] ? h[i] : p[i]);
        double v[3] = {p[0] - w[0], p[1] - w[1], p[2] - w[2]}, l = sqrt(dot3(v, v));
        for (int i = 0; i < 3; i++)
            n[i] = v[i] / l;
        return;
    }
    double l = 0.0;
    memcpy(w, p, 3 * sizeof(double));
    for (int i = 0; i < 3; i++)
        if (q[i] >= qmax - BOX_FACE_TIE) { /* on the mid-plane: the face whose normal points up */
            double sg = fabs(p[i]) > BOX_FACE_TIE ? (p[i] > 0.0 ? 1.0 : -1.0) : up_sign(R[i], R[3 + i], R[6 + i]);
            w[i] = sg * h[i];
            n[i] = sg;
            l += 1.0;
        }
    l = sqrt(l);
    for (int i = 0; i < 3; i++)
        n[i] /= l;
}

/* Exact signed distance from the segment a + t dl (t in [0, 1]) to a box (centre c, rotation R
 * row-major, half extents h): geometry.segment_box_distance, the same candidate list. Writes t, the
 * witness on the box surface and the unit normal from the box towards P_r (world frame). */
static double segment_box(const double *a, const double *dl, const double *c, const double *R, const double *h,
                          double *t_out, double *witness, double *normal)
{
    double p0[3], u[3], rel[3] = {a[0] - c[0], a[1] - c[1], a[2] - c[2]};
    for (int i = 0; i < 3; i++) { /* R^T (a - c), R^T dl */
        p0[i] = R[i] * rel[0] + R[3 + i] * rel[1] + R[6 + i] * rel[2];
        u[i] = R[i] * dl[0] + R[3 + i] * dl[1] + R[6 + i] * dl[2];
    }
    double cands[40], faces[6], w[3], n[3];
    int nf, nc = 2;
    cands[0] = 0.0;
    cands[1] = 1.0;
    nc += plane_candidates(p0, u, h, cands + 2, faces, &nf);
    nc = bisector_candidates(p0, u, h, cands, nc);
    nc = piece_candidates(p0, u, h, faces, nf, cands, nc);
    double t = best_candidate(p0, u, h, cands, nc);
    double p[3] = {p0[0] + t * u[0], p0[1] + t * u[1], p0[2] + t * u[2]};
    box_witness(p, h, R, w, n);
    for (int i = 0; i < 3; i++) { /* to the world frame */
        witness[i] = c[i] + R[3 * i] * w[0] + R[3 * i + 1] * w[1] + R[3 * i + 2] * w[2];
        normal[i] = R[3 * i] * n[0] + R[3 * i + 1] * n[1] + R[3 * i + 2] * n[2];
    }
    *t_out = t;
    return box_sd(p, h);
}

/* The running minimum of closest_pair: the best movable pair and the clearance over all segments. */
typedef struct {
    double best, clearance, x;
    int segment;
    Py_ssize_t obstacle;
} Search;

/* The link segments of one step, with their bounding spheres. */
typedef struct {
    double a[NS_MAX][3], dl[NS_MAX][3], len2[NS_MAX], inv[NS_MAX], centre[NS_MAX][3], half[NS_MAX];
    int movable[NS_MAX], joint[NS_MAX];
} Segments;

/* d = dist - ro - lr matters only if below the bound (the best movable pair for a movable segment,
 * the clearance for the base), i.e. if dist < limit. */
SCAN_INLINE double search_limit(const Search *st, int movable, double ro, double lr)
{
    return (movable ? st->best : st->clearance) + ro + lr;
}

/* |centre_o - centre_s| - half_s - half_o <= dist (half_o: the obstacle's circumradius about c; a signed
 * distance to a convex shape is never below that to a ball holding it): an exact test that rules most far
 * pairs out. */
SCAN_INLINE int far_apart(const Segments *sg, int s, const double *c, double half_o, double limit)
{
    if (!(limit < INFINITY))
        return 0;
    double L = limit + sg->half[s] + half_o;
    if (L <= 0.0)
        return 1;
    double g0 = c[0] - sg->centre[s][0], g1 = c[1] - sg->centre[s][1], g2 = c[2] - sg->centre[s][2];
    return g0 * g0 + g1 * g1 + g2 * g2 >= L * L;
}

SCAN_INLINE void search_update(Search *st, const Segments *sg, int s, Py_ssize_t m, double dist, double limit, double ro,
                          double lr, double x)
{
    if (!(dist < limit)) /* also skips NaN */
        return;
    double d = dist - ro - lr;
    if (d < st->clearance)
        st->clearance = d;
    if (sg->movable[s] && (d < st->best || (d == st->best && (m < st->obstacle || (m == st->obstacle && s < st->segment))))) {
        st->best = d;
        st->segment = s;
        st->obstacle = m;
        st->x = x;
    }
}

/* Distance from segment s's axis to a sphere's centre, eqs. (6)-(8); x in *x. */
SCAN_INLINE double segment_point(const Segments *sg, int s, const double *p, double *x)
{
    double dp0 = p[0] - sg->a[s][0], dp1 = p[1] - sg->a[s][1], dp2 = p[2] - sg->a[s][2];
    double t = (sg->dl[s][0] * dp0 + sg->dl[s][1] * dp1 + sg->dl[s][2] * dp2) * sg->inv[s];
    t = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
    double f0 = dp0 - t * sg->dl[s][0], f1 = dp1 - t * sg->dl[s][1], f2 = dp2 - t * sg->dl[s][2];
    *x = t;
    return sqrt(f0 * f0 + f1 * f1 + f2 * f2);
}

/* The link segments at this configuration: ends, directions, bounding spheres, movability. */
static void segments_of(const Chain *ch, const Kinematics *k, Segments *sg)
{
    for (int s = 0; s < ch->ns; s++) {
        const double *row = ch->segments + 3 * s;
        const double *a = k->P[(int)row[0]], *b = k->P[(int)row[1]];
        for (int i = 0; i < 3; i++) {
            sg->a[s][i] = a[i];
            sg->dl[s][i] = b[i] - a[i];
            sg->centre[s][i] = a[i] + 0.5 * (b[i] - a[i]);
        }
        sg->len2[s] = dot3(sg->dl[s], sg->dl[s]);
        sg->inv[s] = sg->len2[s] > DEGENERATE_LENGTH2 ? 1.0 / sg->len2[s] : 0.0; /* a zero-length segment is its point */
        sg->half[s] = 0.5 * sqrt(sg->len2[s]);
        sg->movable[s] = ((int)row[2]) > 0;
        sg->joint[s] = (int)row[2];
    }
}

/* far_apart for a box of circumradius half_o about c, then the tighter exact bound: the box's signed
 * distance from any point P is at least |P - c| - half_o, so from the segment at least its distance
 * to c less half_o (a point-segment distance, cheap beside segment_box). */
SCAN_INLINE int box_far_apart(const Segments *sg, int s, const double *c, double half_o, double limit)
{
    double x;
    if (far_apart(sg, s, c, half_o, limit))
        return 1;
    return limit < INFINITY && segment_point(sg, s, c, &x) - half_o >= limit;
}

/* Centre and half length of capsule m's core (a sphere: its centre, 0), for far_apart. */
SCAN_INLINE void capsule_bound(const ObstacleSet *o, Py_ssize_t m, double *c, double *half)
{
    const double *pa = o->a + 3 * m, *pb = o->b + 3 * m;
    if (o->spheres) {
        memcpy(c, pa, 3 * sizeof(double));
        *half = 0.0;
        return;
    }
    double dd[3] = {pb[0] - pa[0], pb[1] - pa[1], pb[2] - pa[2]};
    for (int i = 0; i < 3; i++)
        c[i] = 0.5 * (pa[i] + pb[i]);
    *half = 0.5 * sqrt(dot3(dd, dd));
}

/* The obstacle's point P_o closest to P_r, the unit normal from it towards P_r (zero on a capsule's
 * core) and its velocity: obstacles.CapsuleGroup/BoxGroup.witness. */
static void witness(const ObstacleSet *o, Py_ssize_t m, const double *pr, double *po, double *normal, double *vel)
{
    if (m < o->M) {
        const double *pa = o->a + 3 * m, *pb = o->b + 3 * m, *va = o->va + 3 * m, *vb = o->vb + 3 * m;
        double dl[3] = {pb[0] - pa[0], pb[1] - pa[1], pb[2] - pa[2]}, rel[3] = {pr[0] - pa[0], pr[1] - pa[1], pr[2] - pa[2]};
        double L2 = dot3(dl, dl), t = 0.0;
        if (L2 > 0.0) {
            t = dot3(rel, dl) / L2;
            t = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
        }
        double v[3];
        for (int i = 0; i < 3; i++) {
            po[i] = pa[i] + t * dl[i];
            v[i] = pr[i] - po[i];
            vel[i] = va[i] + t * (vb[i] - va[i]);
        }
        double n = sqrt(dot3(v, v));
        for (int i = 0; i < 3; i++)
            normal[i] = n > DIRECTION_EPS ? v[i] / n : 0.0;
        return;
    }
    const Py_ssize_t k = m - o->M;
    const double *bc = o->bc + 3 * k, zero[3] = {0.0, 0.0, 0.0};
    double t, w_rel[3], wxr[3];
    segment_box(pr, zero, bc, o->bR + 9 * k, o->bh + 3 * k, &t, po, normal);
    for (int i = 0; i < 3; i++)
        w_rel[i] = po[i] - bc[i];
    cross3(o->bw + 3 * k, w_rel, wxr);
    for (int i = 0; i < 3; i++)
        vel[i] = o->bv[3 * k + i] + wxr[i];
}

/* Translational Jacobian J_0p (3 x nj) of a point rigidly attached to joint jc, eq. (10). */
static void point_jacobian(const Kinematics *k, int nj, int jc, const double *pt, double *J0p)
{
    memset(J0p, 0, sizeof(double) * 3 * (size_t)nj);
    for (int j = 1; j <= jc; j++) {
        double r[3], c[3];
        for (int i = 0; i < 3; i++)
            r[i] = pt[i] - k->p[j][i];
        cross3(k->w[j], r, c);
        for (int i = 0; i < 3; i++)
            J0p[i * nj + (j - 1)] = c[i];
    }
}

/* Radius r of a link's region of influence for an obstacle speed (Fig. 4a). */
static double safety_radius(double speed, const Prm *p)
{
    if (speed <= p->v_inf)
        return p->r_inf;
    if (speed >= p->v_sup)
        return p->r_sup;
    return p->r_inf + (speed - p->v_inf) / (p->v_sup - p->v_inf) * (p->r_sup - p->r_inf);
}

/* Activation factor a_v, eq. (13). */
static double activation(double d, double r, double r_min)
{
    if (d <= r_min)
        return 1.0;
    if (d >= r)
        return 0.0;
    double t = (d - r) / (r_min - r);
    return t * t;
}

/* Sign convention of an undirected unit vector: first non-zero of z, y, x positive. */
static void orient_up(double *m)
{
    double sg = up_sign(m[0], m[1], m[2]);
    for (int i = 0; i < 3; i++)
        m[i] *= sg;
}

/* Two unit vectors spanning the plane perpendicular to the unit vector n (deterministic). */
static void plane_basis(const double *n, double *e1, double *e2)
{
    const double z[3] = {0.0, 0.0, 1.0}, x[3] = {1.0, 0.0, 0.0};
    cross3(n, z, e1);
    double l = sqrt(dot3(e1, e1));
    if (l < 1e-6) {
        cross3(n, x, e1);
        l = sqrt(dot3(e1, e1));
    }
    for (int i = 0; i < 3; i++)
        e1[i] /= l;
    cross3(n, e1, e2);
}

/* The unit vector m in the plane perpendicular to n maximising m^T G m (G symmetric 3 x 3), in closed
 * form (e1 where G is isotropic in the plane to MOBILITY_TIE); returns the maximum (0 when G vanishes
 * on the plane). */
static double best_in_plane(const double *G, const double *n, double *m)
{
    double e1[3], e2[3], Ge1[3], Ge2[3];
    plane_basis(n, e1, e2);
    mat3_vec(G, e1, Ge1);
    mat3_vec(G, e2, Ge2);
    double a = dot3(e1, Ge1), b = dot3(e1, Ge2), c = dot3(e2, Ge2);
    int tie = hypot(2.0 * b, a - c) <= MOBILITY_TIE * (fabs(a) + fabs(c)); /* isotropic: e1 */
    double th = tie ? 0.0 : 0.5 * atan2(2.0 * b, a - c);
    double ct = cos(th), st = sin(th);
    for (int i = 0; i < 3; i++)
        m[i] = ct * e1[i] + st * e2[i];
    return ct * ct * a + 2.0 * ct * st * b + st * st * c;
}

/*
 * d-hat_o of eq. (11) from the shape's normal (zero: none) for P_r on a segment with axis `axis` and the
 * point Jacobian J_0p (3 x nj); see geometry.repulsion_direction for the rules. Writes the direction
 * and, when the direction's first-order motion is (nearly) blocked, an escape direction m (unit,
 * perpendicular to the direction) with its weight in [0, 1] (0: no escape).
 */
static void repulsion_direction(const double *normal, const double *axis, const double *obs_v, const double *J0p,
                                int nj, double *dir, double *esc, double *esc_w)
{
    double G[9], u[3] = {0.0, 0.0, 1.0};
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            G[3 * i + j] = dot_n(J0p + i * nj, J0p + j * nj, nj);
    double la = sqrt(dot3(axis, axis));
    if (la > 1e-12)
        for (int i = 0; i < 3; i++)
            u[i] = axis[i] / la;
    double trace = G[0] + G[4] + G[8];
    *esc_w = 0.0;
    memset(esc, 0, 3 * sizeof(double));
    if (!(dot3(normal, normal) > 0.0)) { /* P_r on the core: the most mobile direction across the segment */
        if (best_in_plane(G, u, dir) <= 0.0) { /* an immobile link: any fixed perpendicular */
            double e2[3];
            plane_basis(u, dir, e2);
        }
        if (fabs(dot3(dir, obs_v)) > 1e-12) { /* away from where the obstacle goes */
            if (dot3(dir, obs_v) > 0.0)
                for (int i = 0; i < 3; i++)
                    dir[i] = -dir[i];
        } else {
            orient_up(dir);
        }
        return;
    }
    memcpy(dir, normal, 3 * sizeof(double));
    if (!(trace > 0.0))
        return;
    double row[NJ_MAX]; /* d^T G d = |d^T J_0p|^2, a sum of squares: accurate near rho = 0 */
    for (int j = 0; j < nj; j++)
        row[j] = dir[0] * J0p[j] + dir[1] * J0p[nj + j] + dir[2] * J0p[2 * nj + j];
    double rho = sqrt(dot_n(row, row, nj) / trace);
    if (rho >= RHO_BLOCKED)
        return;
    /* blocked: the escape is the most mobile motion across both the direction and the axis */
    double Pu[9], PGP[9], T[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            Pu[3 * i + j] = (i == j ? 1.0 : 0.0) - u[i] * u[j];
    mat3_mul(Pu, G, T);
    mat3_mul(T, Pu, PGP);
    if (best_in_plane(PGP, dir, esc) <= 1e-12 * trace) {
        memset(esc, 0, 3 * sizeof(double));
        return;
    }
    double sv = dot3(esc, obs_v);
    if (fabs(sv) > 1e-12) {
        if (sv > 0.0)
            for (int i = 0; i < 3; i++)
                esc[i] = -esc[i];
    } else {
        orient_up(esc);
    }
    *esc_w = 1.0 - rho / RHO_BLOCKED;
}

/* Perturbation term of mode I (eq. 11), II (eqs. 14-15) or III (eqs. 16-17): J_mode* [x-dot_0; 0]. */
static void perturbation(int mode, const double *J0p, const double *J, int nj, const double *xdot0, const Prm *p,
                         double *qrep)
{
    double A[6 * NJ_MAX], rhs[6] = {0, 0, 0, 0, 0, 0}, s2;
    int rows = mode == 1 ? 3 : (mode == 2 ? 5 : 6);
    memcpy(A, J0p, sizeof(double) * 3 * (size_t)nj);
    if (rows > 3)
        memcpy(A + 3 * nj, J + 3 * nj, sizeof(double) * (size_t)((rows - 3) * nj));
    for (int i = 0; i < 3; i++)
        rhs[i] = xdot0[i];
    dls_solve(A, rows, nj, rhs, p->eps, p->lmax, qrep, &s2);
}

/*
 * Escape term for a blocked repulsion direction: joint velocities moving P_r along `esc` at `speed`,
 * in the exact null space of the direction's row d^T J_0p and of the mode's orientation rows, so it
 * never changes the normal velocity nor the mode's rotations. Added to qrep.
 */
static void escape(int mode, const double *J0p, const double *J, int nj, const double *dir, const double *esc,
                   double speed, const Prm *p, double *qrep)
{
    double B[4][NJ_MAX], r[NJ_MAX];
    int nb = 0, rows = 1 + (mode == 1 ? 0 : (mode == 2 ? 2 : 3));
    for (int k = 0; k < rows; k++) { /* Gram-Schmidt of [d^T J_0p; orientation rows] */
        double *row = B[nb];
        for (int j = 0; j < nj; j++)
            row[j] = k == 0 ? dir[0] * J0p[j] + dir[1] * J0p[nj + j] + dir[2] * J0p[2 * nj + j] : J[(2 + k) * nj + j];
        for (int i = 0; i < nb; i++) {
            double c = dot_n(row, B[i], nj);
            for (int j = 0; j < nj; j++)
                row[j] -= c * B[i][j];
        }
        double l = sqrt(dot_n(row, row, nj));
        if (l > 1e-9) {
            for (int j = 0; j < nj; j++)
                row[j] /= l;
            nb++;
        }
    }
    for (int j = 0; j < nj; j++)
        r[j] = esc[0] * J0p[j] + esc[1] * J0p[nj + j] + esc[2] * J0p[2 * nj + j];
    for (int i = 0; i < nb; i++) {
        double c = dot_n(r, B[i], nj);
        for (int j = 0; j < nj; j++)
            r[j] -= c * B[i][j];
    }
    double rr = dot_n(r, r, nj);
    double den = rr + damping_factor(sqrt(rr), p->eps, p->lmax);
    if (den <= 1e-24)
        return;
    for (int j = 0; j < nj; j++)
        qrep[j] += r[j] * (speed / den);
}

/* ----------------------------------------------------------------------------------------------
 * One step's state, and the contacts of the laws (controller._contact, laws.Contact)
 * -------------------------------------------------------------------------------------------- */

typedef struct {
    const Chain *ch;
    const Prm *prm;
    const ObstacleSet *obs;
    const double *q, *p_d, *R_d, *v_d, *w_d;  /* the state and the target */
    const double *link_r;                       /* ns */
    const double *last_qd, *last_qdd;           /* the previous result's command and its acceleration */
    const double *last_joint_limited;           /* ... and its joints the position limits changed (bits) */
    const double *last_qd_raw, *last_held;      /* ... the law's command and its solve's held bounds (held_mask) */
    const double *qdd_max, *qddd_max;           /* nj each, inf: none */
    const double *joint_range;                  /* 3 nj: lower, upper [rad], braking deceleration [rad/s^2] */
    int mode, avoidance, relative, scale, law, limits, qdd_finite;
    double delay;                               /* limits.reaction_time, [s] (0 without limits) */
    int ssm, iso;                               /* layout.KERNEL_SSM code; radius_model "iso15066" */
    const double *person;                       /* M + K: Obstacles.classes(): 1 a person's limb (kind "human:*"),
                                                   -1 a fixture, 0 else; NULL: none is either */
    const double *decel;                        /* nj: separation.StopData.deceleration, [rad/s^2] */
    double reaction;                            /* T_r of eq. (1): dt + data age + ssm_latency, [s] */
    double region;                              /* controller._region: r_sup, or ISO_RADIUS_MAX with iso15066 [m] */
    double iso_seg[NS_MAX], iso_horizon;        /* iso_radius_bounds: per segment and per obstacle speed [m], [s] */
    Kinematics k;
    TaskTerm task;
    Segments sg;
    Pair pair;
} Step;

/* One (segment, obstacle) pair as a law sees it (laws.Contact). */
typedef struct {
    int segment;
    Py_ssize_t obstacle;
    double distance, x, point[3], witness[3], normal[3], velocity[3], J0p[3 * NJ_MAX];
    double radius, activation, direction[3], escape[3], escape_weight;
    double hold;     /* the distance the smooth law's damper keeps, in [m]; < 0: from P_o's speed (hold_distance) */
    double recover;  /* the share of the gap below the hold the damper recovers (laws.Contact.recover), 0..1 */
    long long order; /* position in controller._pairs' list: segment-major obstacle pairs, then the extra ones */
    int jacobian;    /* J0p computed */
    int directed;    /* direction, escape and escape_weight computed (contact_direction) */
    int environment; /* a floor or self contact (extra_contacts): no escape, its side from `side` */
    double side[3];  /* an environment contact's P_o velocity under the previous command, for the side of d-hat_o */
} Contact;

/* The position of obstacle pair (s, m) in controller._pairs' segment-major list (the environment's
 * contacts follow all of them: extra_contacts). */
static long long pair_order(const Step *st, int s, Py_ssize_t m)
{
    return (long long)s * (long long)(st->obs->M + st->obs->K) + (long long)m;
}

/* J_0p of the contact's P_r (eq. 10), once. */
static void contact_jacobian(const Step *st, Contact *c)
{
    if (!c->jacobian)
        point_jacobian(&st->k, st->ch->nj, st->sg.joint[c->segment], c->point, c->J0p);
    c->jacobian = 1;
}

/* ----------------------------------------------------------------------------------------------
 * Speed and separation monitoring, ISO/TS 15066 eq. (1) (separation.py, controller._monitor and
 * controller._iso_radius)
 * -------------------------------------------------------------------------------------------- */

/* Whether obstacle m is a person's limb (kind "human:*": class 1). */
static int is_person(const Step *st, Py_ssize_t m) { return st->person != NULL && st->person[m] > 0.0; }
/* Whether obstacle m is a fixture of the cell (obstacles.is_fixture: class -1). */
static int is_fixture(const Step *st, Py_ssize_t m) { return st->person != NULL && st->person[m] < 0.0; }

/* T_dec = D = max_j |qd_j| / alpha_j of the stop, in [s] (separation._motion_terms). */
static double stop_duration(const Step *st, const double *qd)
{
    double D = 0.0;
    for (int j = 0; j < st->ch->nj; j++) {
        const double t = fabs(qd[j]) / st->decel[j];
        D = t > D ? t : D;
    }
    return D;
}

/* separation._motion_terms of one row n^T J_0p: w = max(0, n^T J qd), the speed of P_r towards the
 * obstacle, and B = sum_j max(0, (n^T J)_j qd_j), in [m/s]. */
static void motion_terms(const double *row, const double *qd, int nj, double *w, double *B)
{
    double sum = 0.0, positive = 0.0;
    for (int j = 0; j < nj; j++) {
        const double c = row[j] * qd[j];
        sum += c;
        positive += c > 0.0 ? c : 0.0;
    }
    *w = sum > 0.0 ? sum : 0.0;
    *B = positive;
}

/* separation.human_speeds of one pair: v_h in [m/s], ISO 13855's 2.0 m/s within REACH_DISTANCE_M else
 * 1.6 m/s, or the measured approach speed if larger, for a person; the measured speed (>= 0) otherwise. */
static double human_speed(double approach, double distance, int person)
{
    const double measured = approach > 0.0 ? approach : 0.0;
    const double iso = distance < REACH_DISTANCE_M ? REACHING_SPEED_M_S : WALKING_SPEED_M_S;
    return person && iso > measured ? iso : measured;
}

/* separation.largest_feasible: the largest x >= 0 with a2 x^2 + a1 x + a0 <= 0 (a2, a1 >= 0). */
static double largest_feasible(double a2, double a1, double a0)
{
    const double disc = a1 * a1 - 4.0 * a2 * a0;
    const double denom = a1 + sqrt(disc > 0.0 ? disc : 0.0);
    if (a0 > 0.0)
        return 0.0;
    return denom > 0.0 ? -2.0 * a0 / denom : INFINITY;
}

/* S_p(1) of eq. (1), in [m]: v_h (T_r + tau + D) + w T_r + B tau + B D / 2 + M
 * (separation.protective_separation at s = 1). */
static double protective_separation(const Step *st, double v_h, double w, double B, double D)
{
    const double tau = st->prm->ssm_stop_latency, tr = st->reaction;
    return v_h * (tr + tau + D) + w * tr + B * tau + B * D / 2.0 + st->prm->ssm_margin;
}

/* separation.speed_scales of one pair: the largest s in [0, 1] with S_p(s) <= d. */
static double speed_scale(const Step *st, double distance, double v_h, double w, double B, double D)
{
    const double tau = st->prm->ssm_stop_latency, tr = st->reaction;
    const double s = largest_feasible(0.5 * B * D, v_h * D + w * tr + B * tau,
                                      v_h * (tr + tau) + st->prm->ssm_margin - distance);
    return s < 1.0 ? s : 1.0;
}

/* The row n^T J_0p with n-hat from P_r towards the obstacle (-normal), eq. (1)'s w and B. */
static void normal_row(const double *normal, const double *J0p, int nj, double *row)
{
    for (int j = 0; j < nj; j++)
        row[j] = -normal[0] * J0p[j] + -normal[1] * J0p[nj + j] + -normal[2] * J0p[2 * nj + j];
}

/* Obstacles.speed_bounds of obstacle m: a capsule's faster end; a box's centre speed plus |w| times its
 * half diagonal, in [m/s]. */
static double speed_bound(const ObstacleSet *o, Py_ssize_t m)
{
    if (m < o->M) {
        const double a = sqrt(dot3(o->va + 3 * m, o->va + 3 * m)), b = sqrt(dot3(o->vb + 3 * m, o->vb + 3 * m));
        return a > b ? a : b;
    }
    const Py_ssize_t k = m - o->M;
    const double *v = o->bv + 3 * k, *w = o->bw + 3 * k, *h = o->bh + 3 * k;
    return sqrt(dot3(v, v)) + sqrt(dot3(w, w)) * sqrt(dot3(h, h));
}

/* d_o of segment s (its capsule's surface) and obstacle m (Obstacles.distances less the link radius), in
 * [m]; P_r's position along the segment in *x. */
static double pair_distance(const Step *st, int s, Py_ssize_t m, double *x)
{
    const ObstacleSet *o = st->obs;
    const Segments *sg = &st->sg;
    double t, w[3], n[3];
    if (m < o->M) {
        const double *pa = o->a + 3 * m, *pb = o->b + 3 * m;
        const double d = o->spheres ? segment_point(sg, s, pa, x)
                                    : segment_segment(sg->a[s], sg->dl[s], sg->len2[s], pa, pb, x, &t);
        return d - o->r[m] - st->link_r[s];
    }
    const Py_ssize_t k = m - o->M;
    return segment_box(sg->a[s], sg->dl[s], o->bc + 3 * k, o->bR + 9 * k, o->bh + 3 * k, x, w, n) - st->link_r[s];
}

/* controller._monitor's choice for every segment s: the watched obstacle (a person, or moving faster
 * than STILL_SPEED) within SSM_RANGE of least margin d - v_bound * horizon, the first on ties (numpy's argmin), in
 * worst[s] (-1 if none is watched), its d_o and P_r's position in distance[s], x[s]. */
static void watched_obstacles(const Step *st, double horizon, Py_ssize_t *worst, double *distance, double *x)
{
    const ObstacleSet *o = st->obs;
    const int ns = st->ch->ns;
    double least[NS_MAX];
    for (int s = 0; s < ns; s++)
        worst[s] = -1;
    for (Py_ssize_t m = 0; m < o->M + o->K; m++) {
        const int person = is_person(st, m);
        const double v = speed_bound(o, m);
        if (!person && !(v > STILL_SPEED))
            continue;
        const double reach = (person && REACHING_SPEED_M_S > v ? REACHING_SPEED_M_S : v) * horizon;
        for (int s = 0; s < ns; s++) {
            double xm, d = pair_distance(st, s, m, &xm);
            if (!(d < SSM_RANGE)) /* beyond the range: never hides a nearer obstacle of this segment */
                continue;
            if (worst[s] < 0 || d - reach < least[s]) {
                worst[s] = m;
                least[s] = d - reach;
                distance[s] = d;
                x[s] = xm;
            }
        }
    }
}

/* controller._monitor and separation.monitor for the candidate qd [rad/s]: for every segment (the base
 * included) its watched obstacle within SSM_RANGE, P_r, its witness, n-hat, n^T J_0p, v_h (ISO 13855);
 * *scale the least speed scale of the pairs, *gap d - S_p(1) of the most limiting pair (the least
 * scale's when it is below 1, else the least gap's). Returns the number of pairs (0: scale 1, gap inf). */
static int monitor(const Step *st, const double *qd, double *scale, double *gap)
{
    const int nj = st->ch->nj;
    const double D = stop_duration(st, qd), horizon = st->reaction + st->prm->ssm_stop_latency + D;
    double least_gap = INFINITY, gap_at_least = INFINITY, dist[NS_MAX], xs[NS_MAX];
    Py_ssize_t worst[NS_MAX];
    int pairs = 0;
    *scale = INFINITY;
    watched_obstacles(st, horizon, worst, dist, xs);
    for (int s = 0; s < st->ch->ns; s++) {
        double point[3], po[3], normal[3], vel[3], J0p[3 * NJ_MAX], row[NJ_MAX], w, B;
        const Py_ssize_t m = worst[s];
        const double d = dist[s], x = xs[s];
        if (m < 0 || !(d < SSM_RANGE))
            continue;
        for (int i = 0; i < 3; i++)
            point[i] = st->sg.a[s][i] + x * st->sg.dl[s][i];
        witness(st->obs, m, point, po, normal, vel);
        point_jacobian(&st->k, nj, st->sg.joint[s], point, J0p);
        normal_row(normal, J0p, nj, row);
        motion_terms(row, qd, nj, &w, &B);
        const double v_h = human_speed(dot3(normal, vel), d, is_person(st, m));
        const double sc = speed_scale(st, d, v_h, w, B, D), g = d - protective_separation(st, v_h, w, B, D);
        if (pairs == 0 || sc < *scale) {
            *scale = sc;
            gap_at_least = g;
        }
        least_gap = pairs == 0 || g < least_gap ? g : least_gap;
        pairs++;
    }
    if (pairs == 0) {
        *scale = 1.0;
        *gap = INFINITY;
        return 0;
    }
    *gap = *scale < 1.0 ? gap_at_least : least_gap;
    return pairs;
}

/* The separation phase of controller._step_numpy: the monitor on the task's q-dot (not on obstacle data
 * that is not finite: the step stops then), the scale (mode "stop": 0 unless 1), and the task's rhs and
 * q-dot scaled by it; the scale and the gap in *scale, *gap. */
static void separation(Step *st, int nonfinite, double *scale, double *gap)
{
    double s;
    *scale = 1.0;
    *gap = INFINITY;
    if (st->ssm == SSM_OFF || nonfinite || st->obs->M + st->obs->K == 0 || monitor(st, st->task.qd, &s, gap) == 0)
        return;
    *scale = st->ssm == SSM_SCALE ? s : (double)(s >= 1.0);
    if (!(*scale < 1.0))
        return;
    for (int i = 0; i < 6; i++) {
        st->task.xdot[i] = *scale * st->task.xdot[i];
        st->task.ff[i] = *scale * st->task.ff[i];
    }
    for (int j = 0; j < st->ch->nj; j++)
        st->task.qd[j] = *scale * st->task.qd[j];
}

/* controller._iso_radius: r = S_p(1) of the pair for the arm's current motion (the previous command),
 * eq. (1), within [r_inf, ISO_RADIUS_MAX], in [m]; c->normal points from the obstacle towards P_r. */
static double iso_radius(const Step *st, Contact *c)
{
    const int nj = st->ch->nj;
    double row[NJ_MAX], w, B;
    contact_jacobian(st, c);
    const double v_h = human_speed(dot3(c->normal, c->velocity), c->distance, is_person(st, c->obstacle));
    normal_row(c->normal, c->J0p, nj, row);
    motion_terms(row, st->last_qd, nj, &w, &B);
    double r = protective_separation(st, v_h, w, B, stop_duration(st, st->last_qd));
    r = r > st->prm->r_inf ? r : st->prm->r_inf;
    return r < ISO_RADIUS_MAX ? r : ISO_RADIUS_MAX;
}

/* controller._floor_radius: r_min + S_p(1) of a floor pair with v_h = 0 (the table does not move), for
 * the previous command, within [r_inf, ISO_RADIUS_MAX], in [m]; `normal` points from the table to P_r. */
static double floor_radius(const Step *st, const double *normal, const double *J0p)
{
    const int nj = st->ch->nj;
    double row[NJ_MAX], w, B;
    normal_row(normal, J0p, nj, row);
    motion_terms(row, st->last_qd, nj, &w, &B);
    double r = st->prm->r_min + protective_separation(st, 0.0, w, B, stop_duration(st, st->last_qd));
    r = r > st->prm->r_inf ? r : st->prm->r_inf;
    return r < ISO_RADIUS_MAX ? r : ISO_RADIUS_MAX;
}

/* controller._iso_radius_bounds, the terms of the bound of S_p for the previous command: per segment
 * its faster end's speed times T_r plus B tau + B D / 2 (B from the larger column norm of the two ends'
 * J_0p), and T_r + tau + D (the factor of the obstacle's speed bound); iso_radius_bound combines them. */
static void iso_radius_bounds(Step *st)
{
    const int nj = st->ch->nj;
    const double *qd = st->last_qd, tau = st->prm->ssm_stop_latency, D = stop_duration(st, qd);
    st->iso_horizon = st->reaction + tau + D;
    for (int s = 0; s < st->ch->ns; s++) {
        double J[2][3 * NJ_MAX], speed = 0.0, B = 0.0;
        point_jacobian(&st->k, nj, st->sg.joint[s], st->sg.a[s], J[0]);
        point_jacobian(&st->k, nj, st->sg.joint[s], st->k.P[(int)st->ch->segments[3 * s + 1]], J[1]);
        for (int e = 0; e < 2; e++) {
            double v[3] = {dot_n(J[e], qd, nj), dot_n(J[e] + nj, qd, nj), dot_n(J[e] + 2 * nj, qd, nj)};
            const double ve = sqrt(dot3(v, v));
            speed = ve > speed ? ve : speed;
        }
        for (int j = 0; j < nj; j++) {
            double ca = 0.0, cb = 0.0;
            for (int i = 0; i < 3; i++) {
                ca += J[0][i * nj + j] * J[0][i * nj + j];
                cb += J[1][i * nj + j] * J[1][i * nj + j];
            }
            B += (ca > cb ? sqrt(ca) : sqrt(cb)) * fabs(qd[j]);
        }
        st->iso_seg[s] = speed * st->reaction + B * tau + B * D / 2.0;
    }
}

/* The upper bound of pair (s, m)'s r = S_p (controller._iso_radius_bounds): v_h at most the obstacle's
 * speed bound (at least REACHING_SPEED_M_S for a person), within [r_inf, ISO_RADIUS_MAX], in [m]. */
static double iso_radius_bound(const Step *st, int s, Py_ssize_t m)
{
    const double v = speed_bound(st->obs, m);
    const double v_h = is_person(st, m) && REACHING_SPEED_M_S > v ? REACHING_SPEED_M_S : v;
    const double s_p = v_h * st->iso_horizon + st->iso_seg[s] + st->prm->ssm_margin;
    const double r = s_p < ISO_RADIUS_MAX ? s_p : ISO_RADIUS_MAX;
    return r > st->prm->r_inf ? r : st->prm->r_inf;
}

/* controller._contact without the direction: P_r at x on segment s, obstacle m's witness P_o, its
 * normal and velocity (relative to P_r under the previous command with radius_speed "relative", which
 * needs J_0p; otherwise contact_jacobian computes it when the contact is used), r (Fig. 4a, or
 * iso_radius with radius_model "iso15066"), a_v (eq. 13; 0 with avoidance off) and the hold distance
 * (r_min for a person's limb, whatever its speed; else from P_o's speed: laws.hold_distance). */
static void contact(const Step *st, int s, Py_ssize_t m, double distance, double x, Contact *c)
{
    const int nj = st->ch->nj;
    c->segment = s;
    c->obstacle = m;
    c->distance = distance;
    c->x = x;
    c->hold = is_person(st, m) ? st->prm->r_min : -1.0; /* a person: r_min (laws.hold_distance) */
    c->recover = 1.0;
    c->order = pair_order(st, s, m);
    for (int i = 0; i < 3; i++)
        c->point[i] = st->sg.a[s][i] + x * st->sg.dl[s][i];
    witness(st->obs, m, c->point, c->witness, c->normal, c->velocity);
    c->jacobian = 0;
    c->directed = 0;
    c->environment = 0;
    if (st->relative) {
        contact_jacobian(st, c);
        for (int i = 0; i < 3; i++)
            c->velocity[i] -= dot_n(c->J0p + i * nj, st->last_qd, nj);
    }
    c->radius = st->iso ? iso_radius(st, c) : safety_radius(sqrt(dot3(c->velocity, c->velocity)), st->prm);
    c->activation = st->avoidance ? activation(distance, c->radius, st->prm->r_min) : 0.0;
}

/* The contact's J_0p, d-hat_o, escape direction and escape weight (geometry.repulsion_direction), once, when a
 * law reads them. An environment contact's side is from P_o's velocity (its own velocity is zero) and it has
 * no escape row (controller._extra_contacts). */
static void contact_direction(const Step *st, Contact *c)
{
    if (c->directed)
        return;
    c->directed = 1;
    contact_jacobian(st, c);
    repulsion_direction(c->normal, st->sg.dl[c->segment], c->environment ? c->side : c->velocity, c->J0p, st->ch->nj,
                        c->direction, c->escape, &c->escape_weight);
    if (c->environment) {
        memset(c->escape, 0, sizeof(c->escape));
        c->escape_weight = 0.0;
    }
}

/* ----------------------------------------------------------------------------------------------
 * The environment's pair sources (environment.Floor, environment.SelfPairs, controller._extra_contacts)
 * -------------------------------------------------------------------------------------------- */

#define EXTRA_MAX (NS_MAX + SELF_PAIRS_MAX + SELF_CAPSULES_MAX)
/* How much further than the region a self pair's lower bounds must put its axes for it to be skipped
 * unmeasured, in [m] (self_candidates): the bounds are exact, the slack only covers their rounding. */
#define SELF_CULL_SLACK 1e-9

/* One pair of a source (environment.Candidate). */
typedef struct {
    int segment, carrier;           /* the segment pushed; the joint carrying P_o (0: the world) */
    Py_ssize_t code;                /* Contact.obstacle: FLOOR_CODE or SELF_CODE - k */
    double distance, x, point[3], witness[3], normal[3];
    double hold;                    /* the damper's hold distance [m]; < 0: r_min */
    double recover;                 /* the share of the gap below the hold the damper recovers (laws.Contact.recover) */
} Candidate;

/* environment.Floor.candidates: for every segment the floor can approach, its lower end's distance
 * from the plane z = h, d_o = min(a_z, b_z) - h - r_link (the middle for a level segment), n = +z,
 * P_o = P_r projected on the plane; those with d_o < below. Returns their number. */
static int floor_candidates(const Step *st, double below, Candidate *out)
{
    const Segments *sg = &st->sg;
    const double h = st->prm->floor_height;
    int n = 0;
    if (isnan(h))
        return 0;
    for (int s = 0; s < st->ch->ns; s++) {
        if (st->ch->env[2 * s] == 0.0)
            continue;
        const double az = sg->a[s][2], bz = st->k.P[(int)st->ch->segments[3 * s + 1]][2];
        const double x = az < bz ? 0.0 : (bz < az ? 1.0 : 0.5);
        Candidate *c = out + n;
        for (int i = 0; i < 3; i++)
            c->point[i] = sg->a[s][i] + x * sg->dl[s][i];
        double d = c->point[2] - h - st->link_r[s];
        if (!(d < below))
            continue;
        c->segment = s;
        c->carrier = 0;
        c->code = FLOOR_CODE;
        c->distance = d;
        c->x = x;
        c->witness[0] = c->point[0];
        c->witness[1] = c->point[1];
        c->witness[2] = h;
        c->normal[0] = c->normal[1] = 0.0;
        c->normal[2] = 1.0;
        c->hold = -1.0;
        c->recover = 0.0; /* environment.Candidate.recover: no source recovers by itself */
        n++;
    }
    return n;
}

/* Whether segment s is at least L + half(o) from segment o's middle (squared, no root): every point of o is
 * within half(o) of its middle, so the two axes are then at least L apart (self_candidates). */
SCAN_INLINE int far_from_middle(const Segments *sg, int s, int o, double L)
{
    const double *p = sg->centre[o], R = L + sg->half[o];
    double dp0 = p[0] - sg->a[s][0], dp1 = p[1] - sg->a[s][1], dp2 = p[2] - sg->a[s][2];
    double t = (sg->dl[s][0] * dp0 + sg->dl[s][1] * dp1 + sg->dl[s][2] * dp2) * sg->inv[s];
    t = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
    double f0 = dp0 - t * sg->dl[s][0], f1 = dp1 - t * sg->dl[s][1], f2 = dp2 - t * sg->dl[s][2];
    return f0 * f0 + f1 * f1 + f2 * f2 >= R * R;
}

/* environment.SelfPairs._capsule_candidates: the self-only capsule pairs nearer than `below`: capsule k on
 * segment seg's line, a + t (b - a) for t in [t0, t1], with its own radius; P_r on the distal core, P_o on the
 * proximal capsule's surface, x = P_r's place on the distal segment's line; held at the pair's hold, never
 * pushed apart (recover 0). Returns their number. */
static int capsule_candidates(const Step *st, double below, Candidate *out)
{
    const Segments *sg = &st->sg;
    int n = 0;
    for (int k = 0; k < st->ch->ncaps; k++) {
        const double *cp = st->ch->caps + 9 * k;
        const int s = (int)cp[0], o = (int)cp[4];
        double p0[3], d0[3], p1[3], q1[3], x, y, po[3], g[3];
        Candidate *c = out + n;
        for (int i = 0; i < 3; i++) {
            p0[i] = sg->a[s][i] + cp[1] * sg->dl[s][i];
            d0[i] = (cp[2] - cp[1]) * sg->dl[s][i];
            p1[i] = sg->a[o][i] + cp[5] * sg->dl[o][i];
            q1[i] = sg->a[o][i] + cp[6] * sg->dl[o][i];
        }
        segment_segment(p0, d0, dot3(d0, d0), p1, q1, &x, &y);
        for (int i = 0; i < 3; i++) {
            c->point[i] = p0[i] + x * d0[i];
            po[i] = p1[i] + y * (q1[i] - p1[i]);
            g[i] = c->point[i] - po[i];
        }
        const double gap_ = sqrt(dot3(g, g));
        const double d = gap_ - cp[3] - cp[7];
        if (!(d < below))
            continue;
        for (int i = 0; i < 3; i++) {
            c->normal[i] = gap_ > SELF_GAP_EPS ? g[i] / gap_ : 0.0;
            c->witness[i] = po[i] + c->normal[i] * cp[7];
        }
        c->segment = s;
        c->carrier = (int)st->ch->segments[3 * o + 2];
        c->code = SELF_CODE - o;
        c->distance = d;
        c->x = cp[1] + x * (cp[2] - cp[1]);
        c->hold = cp[8];
        c->recover = 0.0;
        n++;
    }
    return n;
}

/* environment.SelfPairs.candidates: for every listed (distal s, proximal o) pair, the segments' closest
 * points (segment_segment), d_o = |P_r - P| - r_fitted(o) - r_link(s), the normal from P towards P_r
 * (zero when they meet), P_o on o's fitted capsule; those with d_o < below. Returns their number.
 * A pair is skipped unmeasured when a bound shows its axes at least L = below + r_fitted(o) + r_link(s) +
 * SELF_CULL_SLACK apart: the segments' bounding spheres (far_apart), or segment s's distance from o's middle
 * less o's half length (far_from_middle). Its d_o is then at least below + SELF_CULL_SLACK, and the exact test
 * (d_o < below) would leave it out too (the slack is far above the rounding of d_o, ~1e-16 m). The robot's
 * self-only capsule pairs follow (capsule_candidates), as in environment.SelfPairs.candidates. */
static int self_candidates(const Step *st, double below, Candidate *out)
{
    const Segments *sg = &st->sg;
    const double *fitted_of = st->ch->env + 1; /* stride 2 */
    int n = 0;
    for (int k = 0; k < st->ch->npairs; k++) {
        const int s = (int)st->ch->pairs[2 * k], o = (int)st->ch->pairs[2 * k + 1];
        double x, y, p2[3], g[3];
        Candidate *c = out + n;
        const double L = below + fitted_of[2 * o] + st->link_r[s] + SELF_CULL_SLACK;
        if (far_apart(sg, s, sg->centre[o], sg->half[o], L) || far_from_middle(sg, s, o, L))
            continue;
        segment_segment(sg->a[s], sg->dl[s], sg->len2[s], sg->a[o], st->k.P[(int)st->ch->segments[3 * o + 1]], &x, &y);
        for (int i = 0; i < 3; i++) {
            c->point[i] = sg->a[s][i] + x * sg->dl[s][i];
            p2[i] = sg->a[o][i] + y * sg->dl[o][i];
            g[i] = c->point[i] - p2[i];
        }
        const double gap_ = sqrt(dot3(g, g)), r_o = fitted_of[2 * o];
        const double d = gap_ - r_o - st->link_r[s];
        if (!(d < below))
            continue;
        for (int i = 0; i < 3; i++) {
            c->normal[i] = gap_ > SELF_GAP_EPS ? g[i] / gap_ : 0.0;
            c->witness[i] = p2[i] + c->normal[i] * r_o; /* the other capsule's surface point nearest P_r */
        }
        c->segment = s;
        c->carrier = (int)st->ch->segments[3 * o + 2];
        c->code = SELF_CODE - o;
        c->distance = d;
        c->x = x;
        c->hold = -1.0;
        c->recover = 0.0;
        n++;
    }
    return n + capsule_candidates(st, below, out + n);
}

/* J_r(P_r) - J_o(P_o) in Jrel and J_o(P_o) in Jo (3 x nj each): point_jacobian of P_r carried by joint jr and of
 * P_o carried by joint jo (0, the world: zero), and their difference, in one pass (the same arithmetic). */
static void relative_jacobian(const Kinematics *k, int nj, int jr, const double *pr, int jo, const double *po,
                              double *Jrel, double *Jo)
{
    for (int j = 1; j <= nj; j++) {
        double r[3], cr[3] = {0.0, 0.0, 0.0}, co[3] = {0.0, 0.0, 0.0};
        if (j <= jr) {
            for (int i = 0; i < 3; i++)
                r[i] = pr[i] - k->p[j][i];
            cross3(k->w[j], r, cr);
        }
        if (j <= jo) {
            for (int i = 0; i < 3; i++)
                r[i] = po[i] - k->p[j][i];
            cross3(k->w[j], r, co);
        }
        for (int i = 0; i < 3; i++) {
            Jo[i * nj + (j - 1)] = co[i];
            Jrel[i * nj + (j - 1)] = cr[i] - co[i];
        }
    }
}

/* controller._extra_contacts: the sources' candidates within the region (st->region) as contacts: J_0p the
 * relative Jacobian J_r(P_r) - J_o(P_o) of the two points (J_o zero for the world's carrier 0, the floor), so the
 * row n^T J_0p qd is d(d_o)/dt and the witness velocity is zero; r (Fig. 4a) from P_o's velocity under
 * the previous command (relative to P_r's, -J_0p last_qd, with radius_speed "relative"), a_v (eq. 13),
 * d-hat_o without an escape; held at r_min by the smooth law's damper. Pairs whose normal row n^T J_0p
 * is zero are left out. Their order follows the obstacle pairs' (`first`). Returns their number. */
static int extra_contacts(const Step *st, Contact *out)
{
    Candidate cand[EXTRA_MAX];
    const int nj = st->ch->nj;
    const double below = st->region;
    int nc = floor_candidates(st, below, cand);
    nc += self_candidates(st, below, cand + nc);
    const long long first = (long long)st->ch->ns * (long long)(st->obs->M + st->obs->K);
    int n = 0;
    for (int k = 0; k < nc; k++) {
        const Candidate *cd = cand + k;
        Contact *c = out + n;
        const int s = cd->segment;
        double Jo[3 * NJ_MAX];
        relative_jacobian(&st->k, nj, st->sg.joint[s], cd->point, cd->carrier, cd->witness, c->J0p, Jo);
        double row_max = 0.0;
        for (int j = 0; j < nj; j++) {
            double r = fabs(cd->normal[0] * c->J0p[j] + cd->normal[1] * c->J0p[nj + j] + cd->normal[2] * c->J0p[2 * nj + j]);
            row_max = r > row_max ? r : row_max;
        }
        if (row_max < IMMOBILE_ROW)
            continue;
        c->jacobian = 1;
        c->segment = s;
        c->obstacle = cd->code;
        c->distance = cd->distance;
        c->x = cd->x;
        memcpy(c->point, cd->point, sizeof(c->point));
        memcpy(c->witness, cd->witness, sizeof(c->witness));
        memcpy(c->normal, cd->normal, sizeof(c->normal));
        /* P_o's velocity under the previous command, for r and the escape's side; relative to P_r's with
         * radius_speed "relative", and always for the floor (its region from P_r's own speed,
         * controller._extra_contacts; its normal is z, so the side is never read) */
        const int relative = st->relative || cd->code == FLOOR_CODE;
        double v[3];
        for (int i = 0; i < 3; i++)
            v[i] = relative ? -dot_n(c->J0p + i * nj, st->last_qd, nj) : dot_n(Jo + i * nj, st->last_qd, nj);
        c->radius = safety_radius(sqrt(dot3(v, v)), st->prm);
        if (cd->code == FLOOR_CODE && st->iso) { /* and its stopping distance (controller._floor_radius) */
            const double rf = floor_radius(st, cd->normal, c->J0p);
            c->radius = rf > c->radius ? rf : c->radius;
        }
        c->activation = st->avoidance ? activation(c->distance, c->radius, st->prm->r_min) : 0.0;
        c->hold = cd->hold >= 0.0 ? cd->hold : st->prm->r_min;
        c->recover = cd->recover;
        c->order = first + n;
        c->environment = 1; /* d-hat_o from v, no escape row: contact_direction, when a law reads it */
        c->directed = 0;
        memcpy(c->side, v, sizeof(v));
        memset(c->velocity, 0, sizeof(c->velocity)); /* the approach is in the relative row */
        n++;
    }
    return n;
}

/* ----------------------------------------------------------------------------------------------
 * The engaged pairs of the smooth law (controller._pairs, laws.strongest)
 * -------------------------------------------------------------------------------------------- */

/* The engaged pairs kept so far: at most SMOOTH_MAX_PAIRS, a min-heap with the weakest at the root. */
typedef struct {
    Contact pool[SMOOTH_MAX_PAIRS];
    int heap[SMOOTH_MAX_PAIRS]; /* indices into pool */
    int count;
} Strongest;

/* p ranks before q (laws.strongest): a larger a_v, or the same and earlier in the segment-major order. */
static int stronger(const Contact *p, const Contact *q)
{
    if (p->activation != q->activation)
        return p->activation > q->activation;
    return p->order < q->order;
}

static void heap_swap(int *heap, int i, int j)
{
    int t = heap[i];
    heap[i] = heap[j];
    heap[j] = t;
}

/* Keep contact c if there is room or it is stronger than the weakest kept. */
static void keep_strongest(Strongest *h, const Contact *c)
{
    int i;
    if (h->count < SMOOTH_MAX_PAIRS) {
        i = h->count++;
        h->pool[i] = *c;
        h->heap[i] = i;
        for (int up = (i - 1) / 2; i > 0 && stronger(&h->pool[h->heap[up]], &h->pool[h->heap[i]]); up = (i - 1) / 2) {
            heap_swap(h->heap, i, up);
            i = up;
        }
        return;
    }
    if (!stronger(c, &h->pool[h->heap[0]]))
        return;
    h->pool[h->heap[0]] = *c;
    for (i = 0;;) { /* sift the new root down */
        int weakest = i, l = 2 * i + 1, r = l + 1;
        if (l < h->count && stronger(&h->pool[h->heap[weakest]], &h->pool[h->heap[l]]))
            weakest = l;
        if (r < h->count && stronger(&h->pool[h->heap[weakest]], &h->pool[h->heap[r]]))
            weakest = r;
        if (weakest == i)
            break;
        heap_swap(h->heap, i, weakest);
        i = weakest;
    }
}

/* Whether a pair (s, m) with d_o >= d_lower cannot be kept: the heap is full and even the largest a_v
 * it can have (r <= r_sup, and a_v grows with r) does not rank it before the weakest kept pair. Pairs
 * are skipped on this proof only, so the pairs kept are those of laws.strongest exactly. */
static int cannot_enter(const Step *st, const Strongest *h, int s, Py_ssize_t m, double d_lower)
{
    if (h->count < SMOOTH_MAX_PAIRS)
        return 0;
    const Contact *weakest = &h->pool[h->heap[0]];
    double most = activation(d_lower, st->region, st->prm->r_min);
    if (most != weakest->activation)
        return most < weakest->activation;
    return weakest->order < pair_order(st, s, m);
}

/* A pair with d_o < the region (r_sup, or ISO_RADIUS_MAX with iso15066): its contact, kept if engaged (a_v > 0). */
static void candidate(const Step *st, Strongest *h, int s, Py_ssize_t m, double d, double x)
{
    Contact c;
    if (!(d < st->region) || cannot_enter(st, h, s, m, d) || (st->iso && !(d < iso_radius_bound(st, s, m))))
        return; /* (controller._pairs: with iso15066 only the pairs that S_p's bound can engage) */
    contact(st, s, m, d, x, &c);
    if (c.activation > 0.0)
        keep_strongest(h, &c);
}

/* Capsule m's pairs with every segment, for closest_pair: the search and, with `h`, the smooth law's
 * candidates. `slack` [m] widens the bounds of both (cloud_pairs, which visits capsules out of order). */
SCAN_INLINE void capsule_pairs(const Step *st, Strongest *h, Search *se, Py_ssize_t m, double slack)
{
    const ObstacleSet *o = st->obs;
    const Segments *sg = &st->sg;
    const double *pa = o->a + 3 * m, *pb = o->b + 3 * m, ro = o->r[m], *link_r = st->link_r;
    double c[3], half, x, t, dist;
    capsule_bound(o, m, c, &half);
    for (int s = 0; s < st->ch->ns; s++) {
        double limit = search_limit(se, sg->movable[s], ro, link_r[s]) + slack;
        double reach = st->region + ro + link_r[s] + slack;
        int collect = h && sg->movable[s];
        double bound = collect && reach > limit ? reach : limit; /* dist >= 0 here */
        if (!(bound > 0.0) || far_apart(sg, s, c, half, bound))
            continue;
        dist = o->spheres ? segment_point(sg, s, pa, &x) : segment_segment(sg->a[s], sg->dl[s], sg->len2[s], pa, pb, &x, &t);
        search_update(se, sg, s, m, dist, limit, ro, link_r[s], x);
        if (collect)
            candidate(st, h, s, m, dist - ro - link_r[s], x);
    }
}

/* ----------------------------------------------------------------------------------------------
 * A cloud's blocks (clouds.CloudIndex): closest_pair's capsule pass without touching the far points
 *
 * obstacles.Obstacles.from_points groups a large cloud's points by voxel once, when it is built: block b
 * has a centre c_b and a radius R_b >= |c_m - c_b| + half_m + r_m for each of its members m (the index
 * holds them block by block, in `order`). For segment s, every member's d_o = |core_m - segment s| -
 * r_m - r_s >= |c_b - segment s| - R_b - r_s (a distance to a set is 1-Lipschitz), so a block whose bound
 * exceeds the best pair's d_o (>= the clearance) and, while the smooth law collects pairs, r_sup, cannot
 * change the search and is skipped whole. The nearest block is searched first, which brings the best
 * pair's d_o down before the others are judged. The points are visited out of index order: the pairs'
 * bounds are widened by CLOUD_SLACK and search_update breaks exact ties by index, so the result is that
 * of the plain pass over every point, in order.
 * -------------------------------------------------------------------------------------------- */

#define CLOUD_SLACK 1e-9 /* [m], beyond the rounding of the bounds (the index inflates R_b for its own) */
#define BLOCK_FIELDS 6   /* centre (3), R_b [m], first position in `order`, count */

/* Block b's lower bound of d_o over its members and every segment (the base included). */
static double block_bound(const Step *st, Py_ssize_t b)
{
    const double *blk = st->obs->blocks + BLOCK_FIELDS * b;
    double x, v = INFINITY;
    for (int s = 0; s < st->ch->ns; s++) {
        double d = segment_point(&st->sg, s, blk, &x) - st->link_r[s];
        v = d < v ? d : v;
    }
    return v - blk[3];
}

/* Block b's members through capsule_pairs, unless its bound exceeds what could change the search. */
static void block_pairs(const Step *st, Strongest *h, Search *se, Py_ssize_t b, double bound)
{
    double above = h && st->region > se->best ? st->region : se->best;
    if (bound > above + CLOUD_SLACK)
        return;
    const double *blk = st->obs->blocks + BLOCK_FIELDS * b;
    const Py_ssize_t first = (Py_ssize_t)blk[4], count = (Py_ssize_t)blk[5];
    for (Py_ssize_t k = first; k < first + count; k++) {
        Py_ssize_t m = (Py_ssize_t)st->obs->order[k];
        if (m >= 0 && m < st->obs->M) /* (a malformed order: never read out of bounds) */
            capsule_pairs(st, h, se, m, CLOUD_SLACK);
    }
}

/* closest_pair's capsule pass over a cloud's blocks: the nearest block, then the others. */
static void cloud_pairs(const Step *st, Strongest *h, Search *se)
{
    const Py_ssize_t nb = st->obs->nb;
    double *bound = PyMem_RawMalloc(sizeof(double) * (size_t)nb);
    Py_ssize_t nearest = 0;
    if (bound == NULL) { /* (no memory: every block, in order) */
        for (Py_ssize_t b = 0; b < nb; b++)
            block_pairs(st, h, se, b, -INFINITY);
        return;
    }
    for (Py_ssize_t b = 0; b < nb; b++) {
        bound[b] = block_bound(st, b);
        nearest = bound[b] < bound[nearest] ? b : nearest;
    }
    block_pairs(st, h, se, nearest, bound[nearest]);
    for (Py_ssize_t b = 0; b < nb; b++)
        if (b != nearest)
            block_pairs(st, h, se, b, bound[b]);
    PyMem_RawFree(bound);
}

/* The boxes' pairs of controller._pairs that closest_pair left: those whose lower bound (the distance
 * from the box's circumscribed ball) is beyond r_min, which the heap can prove out before their exact
 * distance once it holds pairs as strong as any of these can be (cannot_enter). */
static void far_box_pairs(const Step *st, Strongest *h)
{
    const ObstacleSet *o = st->obs;
    const Segments *sg = &st->sg;
    for (Py_ssize_t kb = 0; kb < o->K; kb++) {
        const double *bc = o->bc + 3 * kb, *bR = o->bR + 9 * kb, *hh = o->bh + 3 * kb;
        double half = sqrt(dot3(hh, hh)), x, w[3], n[3];
        for (int s = 0; s < st->ch->ns; s++) {
            double lr = st->link_r[s];
            if (!sg->movable[s] || box_far_apart(sg, s, bc, half, st->region + lr))
                continue;
            double lower = segment_point(sg, s, bc, &x) - half - lr;
            if (lower <= st->prm->r_min || cannot_enter(st, h, s, o->M + kb, lower))
                continue;
            double dist = segment_box(sg->a[s], sg->dl[s], bc, bR, hh, &x, w, n);
            candidate(st, h, s, o->M + kb, dist - lr, x);
        }
    }
}

/* Whether closest_pair's box pass also needs the exact distance of box kb from segment s for the pairs:
 * a movable segment, within reach of r_sup, a lower bound within r_min, not proved out already. */
static int near_box_pair(const Step *st, const Strongest *h, int s, Py_ssize_t kb, double half)
{
    const Segments *sg = &st->sg;
    const double *bc = st->obs->bc + 3 * kb, lr = st->link_r[s];
    double x;
    if (!sg->movable[s] || box_far_apart(sg, s, bc, half, st->region + lr))
        return 0;
    double lower = segment_point(sg, s, bc, &x) - half - lr;
    return lower <= st->prm->r_min && !cannot_enter(st, h, s, st->obs->M + kb, lower);
}

/*
 * Closest obstacle-link pair, eqs. (6)-(8), over the movable segments, and the clearance over all
 * segments (the fixed base included), for capsules (spheres) and boxes. Ties resolve as numpy's
 * argmin over the (segment, obstacle) table: obstacle-major here, but a later obstacle must be
 * strictly closer, and equal distances only arise for the same or coincident obstacles.
 * With `h` (the smooth law), the same pass collects controller._pairs as the law takes them: every
 * (movable segment, obstacle) pair with d_o < r_sup and a_v > 0, of which the SMOOTH_MAX_PAIRS of
 * largest a_v are kept (laws.strongest), each distance computed once for both. The order in which
 * pairs are visited changes the work, not the pairs kept: the boxes that cannot be within r_min come
 * last (far_box_pairs), and not at all once the heap is full of pairs with a_v = 1.
 */
static void closest_pair(const Step *st, Strongest *h, Pair *pair)
{
    const ObstacleSet *o = st->obs;
    const Segments *sg = &st->sg;
    const double *link_r = st->link_r;
    Search se = {INFINITY, INFINITY, 0.0, -1, -1};
    if (h)
        h->count = 0;
    if (o->nb > 0)
        cloud_pairs(st, h, &se);
    else
        for (Py_ssize_t m = 0; m < o->M; m++)
            capsule_pairs(st, h, &se, m, 0.0);
    for (Py_ssize_t kb = 0; kb < o->K; kb++) {
        const double *bc = o->bc + 3 * kb, *bR = o->bR + 9 * kb, *hh = o->bh + 3 * kb;
        double half = sqrt(dot3(hh, hh)), x, w[3], n[3];
        for (int s = 0; s < st->ch->ns; s++) {
            double limit = search_limit(&se, sg->movable[s], 0.0, link_r[s]); /* box distances are signed */
            int closer = !box_far_apart(sg, s, bc, half, limit), collect = h && near_box_pair(st, h, s, kb, half);
            if (!closer && !collect)
                continue;
            double dist = segment_box(sg->a[s], sg->dl[s], bc, bR, hh, &x, w, n);
            search_update(&se, sg, s, o->M + kb, dist, limit, 0.0, link_r[s], x);
            if (collect)
                candidate(st, h, s, o->M + kb, dist - link_r[s], x);
        }
    }
    if (h && !(h->count == SMOOTH_MAX_PAIRS && h->pool[h->heap[0]].activation >= 1.0))
        far_box_pairs(st, h); /* (else every box pair beyond r_min has a_v < 1 and cannot enter) */
    pair->segment = se.segment;
    pair->obstacle = se.obstacle;
    pair->distance = se.best;
    pair->x = se.x;
    pair->clearance = se.clearance;
    memset(pair->point, 0, sizeof(pair->point));
    memset(pair->witness, 0, sizeof(pair->witness));
    if (se.segment >= 0)
        for (int i = 0; i < 3; i++)
            pair->point[i] = sg->a[se.segment][i] + se.x * sg->dl[se.segment][i];
}

/* The pairs kept, as pool indices in controller._pairs' order (segment-major obstacle pairs, then the
 * environment's) written to `order`; returns their number. */
static int kept_pairs(const Strongest *h, int *order)
{
    for (int i = 0; i < h->count; i++) { /* insertion sort */
        const Contact *ci = &h->pool[i];
        int j = i;
        for (; j > 0; j--) {
            const Contact *cj = &h->pool[order[j - 1]];
            if (cj->order < ci->order)
                break;
            order[j] = order[j - 1];
        }
        order[j] = i;
    }
    return h->count;
}

/* ----------------------------------------------------------------------------------------------
 * The smooth law's rows (laws.smooth_rows, row_target, escape_target, hold_distance)
 * -------------------------------------------------------------------------------------------- */

#define ROWS_MAX (2 * SMOOTH_MAX_PAIRS + 3)

/* Weighted rows: A_k q-dot >= b_k (one-sided) or = b_k, each with its weight. */
typedef struct {
    int count;
    double A[ROWS_MAX][NJ_MAX], b[ROWS_MAX], w[ROWS_MAX];
    int one_sided[ROWS_MAX];
} Rows;

/* laws.hold_distance: the distance kept from an obstacle moving at `speed` [m/s]: 0 at or below v_inf,
 * r_min at or above v_sup, linear between (the ramp of Fig. 4a applied to the margin). */
static double hold_distance(double speed, const Prm *p)
{
    if (speed <= p->v_inf)
        return 0.0;
    if (speed >= p->v_sup)
        return p->r_min;
    return p->r_min * (speed - p->v_inf) / (p->v_sup - p->v_inf);
}

/* laws._gap: the approach speed of the obstacle's closest point towards P_r [m/s], and d - d_hold [m]
 * (d_hold: Contact.hold where given, r_min for the floor and self pairs, times `yield` for those: 1 for
 * the floor's, laws.yielded); below the hold scaled by `recover` (Contact.recover, raised by yielded). */
static double gap(const Contact *c, const Prm *p, double yield, double recover, double *approach)
{
    *approach = dot3(c->direction, c->velocity);
    const double g = c->distance - (c->hold >= 0.0 ? yield * c->hold : hold_distance(sqrt(dot3(c->velocity, c->velocity)), p));
    return g >= 0.0 ? g : recover * g;
}

/* laws._braking: the acceleration the joints can plan to brake with along `row` (inf without limits). */
static double braking(const Step *st, const double *row)
{
    return st->qdd_finite ? BRAKING_SHARE * capacity(row, st->qdd_max, st->ch->nj) : INFINITY;
}

/* laws.row_target: the least normal speed of the contact's repulsion row `row`, in [m/s]: the approach
 * speed less k_e (d - d_hold), a velocity damper with the CLIK gain, shaped so the joints can brake it. */
static double row_target(const Step *st, const Contact *c, const double *row, double yield, double recover)
{
    double approach, g = gap(c, st->prm, yield, recover, &approach);
    double sg = g > 0.0 ? 1.0 : (g < 0.0 ? -1.0 : 0.0);
    return approach - sg * shaped_gain(fabs(g), st->prm->k_e, braking(st, row), st->delay);
}

/* laws.escape_target: the least speed along a blocked contact's escape row `row`, in [m/s]. */
static double escape_target(const Step *st, const Contact *c, const double *row, double yield, double recover)
{
    double approach, g = gap(c, st->prm, yield, recover, &approach);
    if (g >= 0.0)
        return 0.0;
    return c->escape_weight * shaped_gain(-g, st->prm->k_e, braking(st, row), st->delay);
}

/* Append one row v^T J_0p (v: a unit direction) with its target and weight. */
static double *add_row(Rows *R, const double *v, const double *J0p, int nj, double w, int one_sided)
{
    double *row = R->A[R->count];
    for (int j = 0; j < nj; j++)
        row[j] = v[0] * J0p[j] + v[1] * J0p[nj + j] + v[2] * J0p[2 * nj + j];
    R->w[R->count] = w;
    R->one_sided[R->count] = one_sided;
    return row;
}

/* laws.margin_recovery: the share of the gap below its hold that the arm's own margins recover, max over
 * the engaged obstacle pairs (obstacle >= 0) of a_v min(1, |v_o| / MARGIN_RECOVER_SPEED), at most 1. */
static double margin_recovery(Contact *const *engaged, int ne)
{
    double share = 0.0;
    for (int i = 0; i < ne; i++) {
        const Contact *e = engaged[i];
        if (e->obstacle < 0 || !(e->activation > 0.0))
            continue;
        const double v = sqrt(dot3(e->velocity, e->velocity)) / MARGIN_RECOVER_SPEED;
        const double s = e->activation * (v < 1.0 ? v : 1.0);
        if (s > share)
            share = s;
    }
    return share < 1.0 ? share : 1.0;
}

/* laws.yielded: the factor 1 - a of a self pair's hold distance, a the largest a_v of an obstacle's pair
 * (obstacle >= 0) among the engaged on either of its segments (the contact's and SELF_CODE - code); 1 for
 * an obstacle's own pair and for the floor's (the table does not move: its margin holds). `recover`: the
 * contact's Contact.recover, raised for the floor's and the self pairs' to `share` (margin_recovery) when
 * an obstacle engages the arm. */
static double yielded(const Contact *c, Contact *const *engaged, int ne, double share, double *recover)
{
    *recover = c->recover;
    if (c->obstacle >= 0)
        return 1.0;
    double a = 0.0; /* on the pair's two segments (self pairs) */
    const Py_ssize_t other = SELF_CODE - c->obstacle;
    for (int i = 0; i < ne && c->obstacle <= SELF_CODE; i++) {
        const Contact *e = engaged[i];
        if (e->obstacle >= 0 && (e->segment == c->segment || e->segment == other) && e->activation > a)
            a = e->activation;
    }
    if (*recover < share)
        *recover = share;
    return 1.0 - a;
}

/* laws.task_yield_factor: min(1, TASK_YIELD_GAIN a_v), the share of the task's feedback that yields. */
static double task_yield_factor(double a)
{
    const double y = TASK_YIELD_GAIN * a;
    return y < 1.0 ? y : 1.0;
}

/* laws.yielding_task: with Params.task_yield the task's x-dot_d + K e with its feedback yielding to the
 * obstacles pressing the arm, x-dot_d + (1 - y) K e, y = task_yield_factor(a), a the largest a_v of an
 * engaged pair with an obstacle (obstacle >= 0) that is not a fixture; without it x-dot_d + K e unchanged. */
static void yielding_task(const Step *st, Contact *const *engaged, int ne, double *rhs)
{
    double a = 0.0;
    for (int i = 0; i < ne && st->prm->task_yield != 0.0; i++)
        if (engaged[i]->obstacle >= 0 && !is_fixture(st, engaged[i]->obstacle) && engaged[i]->activation > a)
            a = engaged[i]->activation;
    const double y = task_yield_factor(a);
    for (int i = 0; i < 6; i++)
        rhs[i] = a > 0.0 ? st->task.ff[i] + (1.0 - y) * (st->task.xdot[i] - st->task.ff[i]) : st->task.xdot[i];
}

/* laws.smooth_rows: each engaged pair's one-sided repulsion row (and its escape row where blocked),
 * weighted W a_v, the self pairs' margins yielding to the obstacles' (yielded), then the mode's
 * rotation rows (equalities, weight W_o W max a_v, targets the yielding task's `rhs`). Returns max a_v. */
static double smooth_rows(const Step *st, Contact *const *engaged, int ne, const double *rhs, Rows *R)
{
    const int nj = st->ch->nj, held = st->mode == 1 ? 0 : (st->mode == 2 ? 2 : 3);
    double top = 0.0;
    R->count = 0;
    const double share = margin_recovery(engaged, ne);
    for (int i = 0; i < ne; i++) {
        const Contact *c = engaged[i];
        double recover, yield = yielded(c, engaged, ne, share, &recover);
        double *row = add_row(R, c->direction, c->J0p, nj, PRIORITY_WEIGHT * c->activation, 1);
        R->b[R->count++] = row_target(st, c, row, yield, recover);
        if (c->escape_weight > 0.0) { /* the blocked row's push, across it */
            row = add_row(R, c->escape, c->J0p, nj, PRIORITY_WEIGHT * c->activation * c->escape_weight, 1);
            R->b[R->count++] = escape_target(st, c, row, yield, recover);
        }
        if (c->activation > top)
            top = c->activation;
    }
    for (int i = 0; i < held && ne > 0; i++, R->count++) {
        memcpy(R->A[R->count], st->k.J + (3 + i) * nj, sizeof(double) * (size_t)nj);
        R->b[R->count] = rhs[3 + i];
        R->w[R->count] = ORIENTATION_WEIGHT * PRIORITY_WEIGHT * top;
        R->one_sided[R->count] = 0;
    }
    return top;
}

/* ----------------------------------------------------------------------------------------------
 * The smooth law's solve (laws.weighted_solve: stacked_system, least_squares, _objective, newton_step,
 * line_search)
 * -------------------------------------------------------------------------------------------- */

#define STACK_MAX (6 + NJ_MAX + ROWS_MAX)

/* laws.stacked_system: || M q - y ||^2 with M = [J; lambda I; sqrt(w_k) A_k], column-major. */
typedef struct {
    int m;                       /* rows */
    double M[NJ_MAX][STACK_MAX]; /* M[j]: column j */
    double y[STACK_MAX];
} Stacked;

/* The system with the active rows (the lambda I rows left out when lambda = 0: they are zero). */
static void stacked_system(const Rows *R, const int *active, const double *J, int n, const double *rhs, double lam2,
                           Stacked *S)
{
    int m = 0;
    for (int i = 0; i < 6; i++, m++) {
        for (int j = 0; j < n; j++)
            S->M[j][m] = J[i * n + j];
        S->y[m] = rhs[i];
    }
    for (int i = 0; i < n && lam2 > 0.0; i++, m++) {
        for (int j = 0; j < n; j++)
            S->M[j][m] = i == j ? sqrt(lam2) : 0.0;
        S->y[m] = 0.0;
    }
    for (int k = 0; k < R->count; k++) {
        if (!active[k])
            continue;
        double sw = sqrt(R->w[k]);
        for (int j = 0; j < n; j++)
            S->M[j][m] = R->A[k][j] * sw;
        S->y[m++] = R->b[k] * sw;
    }
    S->m = m;
}

/* Householder QR of the m x nf matrix C (columns), applied to r too: C's top nf x nf becomes R
 * (upper triangular, written row-major to Rm, zero rows where m < nf), r becomes Q^T r. Reflection k is
 * I - 2 v v^T / |v|^2 with v = (v0[k], C[k][k+1..m-1]) below row k (v0[k] = 0: none); `v0` may be NULL. */
static void householder_qr(double (*C)[STACK_MAX], int m, int nf, double *r, double *Rm, double *v0s)
{
    memset(Rm, 0, sizeof(double) * (size_t)(nf * nf));
    for (int k = 0; k < nf && k < m; k++) {
        double norm2 = 0.0;
        for (int i = k; i < m; i++)
            norm2 += C[k][i] * C[k][i];
        double norm = sqrt(norm2), alpha = C[k][k] > 0.0 ? -norm : norm, v0 = C[k][k] - alpha;
        double vn2 = 2.0 * norm * (norm + fabs(C[k][k])); /* |v|^2, without cancellation */
        if (v0s)
            v0s[k] = 0.0;
        if (norm > 0.0 && vn2 > 0.0) { /* reflect the later columns and r by I - 2 v v^T / |v|^2 */
            for (int j = k + 1; j <= nf; j++) {
                double *c = j < nf ? C[j] : r, dot = v0 * c[k];
                for (int i = k + 1; i < m; i++)
                    dot += C[k][i] * c[i];
                double f = 2.0 * dot / vn2;
                c[k] -= f * v0;
                for (int i = k + 1; i < m; i++)
                    c[i] -= f * C[k][i];
            }
            C[k][k] = alpha;
            if (v0s)
                v0s[k] = v0;
        }
        for (int j = k; j < nf; j++)
            Rm[k * nf + j] = C[j][k];
    }
}

/* R^-1 (row-major, upper triangular) of an upper triangular R (row-major nf x nf) into Ri, column by
 * column from the diagonal up; returns 0 (Ri partly written) if a diagonal entry is zero. */
static int triangular_inverse(const double *Rm, int nf, double *Ri)
{
    double inv[NJ_MAX];
    for (int i = 0; i < nf; i++) {
        if (!(Rm[i * nf + i] != 0.0))
            return 0;
        inv[i] = 1.0 / Rm[i * nf + i];
    }
    for (int c = 0; c < nf; c++) {
        Ri[c * nf + c] = inv[c];
        for (int i = c - 1; i >= 0; i--) {
            double acc = 0.0;
            for (int j = i + 1; j <= c; j++)
                acc += Rm[i * nf + j] * Ri[j * nf + c];
            Ri[i * nf + c] = -acc * inv[i];
        }
        for (int i = c + 1; i < nf; i++)
            Ri[i * nf + c] = 0.0;
    }
    return 1;
}

/* Whether ||R||_F ||R^-1||_F < 1/LSTSQ_RCOND, which proves sigma_min > LSTSQ_RCOND sigma_max; R^-1 is
 * written to Ri (for the solve, x = R^-1 c). */
static int well_conditioned(const double *Rm, int nf, double *Ri)
{
    double norm2 = 0.0, inv2 = 0.0;
    if (!triangular_inverse(Rm, nf, Ri))
        return 0;
    for (int i = 0; i < nf; i++)
        for (int j = i; j < nf; j++) {
            norm2 += Rm[i * nf + j] * Rm[i * nf + j];
            inv2 += Ri[i * nf + j] * Ri[i * nf + j];
        }
    return norm2 * inv2 * LSTSQ_RCOND * LSTSQ_RCOND < 1.0;
}

/* The minimum-norm least-squares solution of R x = c (nf x nf) through R's SVD by one-sided Jacobi
 * rotations, singular values below LSTSQ_RCOND of the largest left out (numpy.linalg.lstsq's rcond).
 * A column whose norm is below JACOBI_NEGLIGIBLE ||R||_F is not rotated with the others: such a pair's
 * rotation angle is below JACOBI_NEGLIGIBLE ||R||_F / |other column|, so it moves a kept column (norm >=
 * LSTSQ_RCOND sigma_max) and V by less than 1e-24 relative, and the small column itself is left out
 * (below LSTSQ_RCOND). Without this a zero singular value's column, rounded to ~1e-156 (a rank-deficient
 * M: the Panda's 6 task rows for its 7 joints), never met the orthogonality test and every solve ran the
 * 60 sweeps (~65 us). */
#define JACOBI_NEGLIGIBLE 1e-30
static void jacobi_svd_solve(const double *Rm, int nf, const double *c, double *x)
{
    double W[NJ_MAX * NJ_MAX], V[NJ_MAX * NJ_MAX], s[NJ_MAX], smax = 0.0, tiny = 0.0;
    memcpy(W, Rm, sizeof(double) * (size_t)(nf * nf));
    for (int i = 0; i < nf * nf; i++)
        tiny += W[i] * W[i];
    tiny *= JACOBI_NEGLIGIBLE * JACOBI_NEGLIGIBLE;
    for (int i = 0; i < nf * nf; i++)
        V[i] = i % (nf + 1) == 0 ? 1.0 : 0.0;
    for (int sweep = 0, rotated = 1; sweep < 60 && rotated; sweep++) {
        rotated = 0;
        for (int p = 0; p < nf - 1; p++)
            for (int q = p + 1; q < nf; q++) {
                double al = 0.0, be = 0.0, ga = 0.0;
                for (int i = 0; i < nf; i++) {
                    al += W[i * nf + p] * W[i * nf + p];
                    be += W[i * nf + q] * W[i * nf + q];
                    ga += W[i * nf + p] * W[i * nf + q];
                }
                if (ga == 0.0 || fabs(ga) <= 1e-15 * sqrt(al * be) || al <= tiny || be <= tiny)
                    continue; /* orthogonal, or a column too small to move the others (see above) */
                rotated = 1;
                double zeta = (be - al) / (2.0 * ga), t = (zeta >= 0.0 ? 1.0 : -1.0) / (fabs(zeta) + sqrt(1.0 + zeta * zeta));
                double cs = 1.0 / sqrt(1.0 + t * t), sn = cs * t;
                for (double *X = W; X; X = X == W ? V : NULL)
                    for (int i = 0; i < nf; i++) {
                        double xp = X[i * nf + p], xq = X[i * nf + q];
                        X[i * nf + p] = cs * xp - sn * xq;
                        X[i * nf + q] = sn * xp + cs * xq;
                    }
            }
    }
    for (int k = 0; k < nf; k++) {
        double acc = 0.0;
        for (int i = 0; i < nf; i++)
            acc += W[i * nf + k] * W[i * nf + k];
        s[k] = sqrt(acc);
        smax = s[k] > smax ? s[k] : smax;
    }
    memset(x, 0, sizeof(double) * (size_t)nf);
    for (int k = 0; k < nf; k++) { /* x += v_k (u_k . c) / s_k, u_k = W_k / s_k */
        if (!(s[k] > 0.0) || s[k] < LSTSQ_RCOND * smax)
            continue;
        double uc = 0.0;
        for (int i = 0; i < nf; i++)
            uc += W[i * nf + k] * c[i];
        for (int i = 0; i < nf; i++)
            x[i] += V[i * nf + k] * (uc / (s[k] * s[k]));
    }
}

/*
 * The minimum-norm solution of the underdetermined M_f x = y (m < nf rows, the columns `free_` of S),
 * when M_f has full row rank and is proved well conditioned: M_f^T = Q R (Householder), x = Q R^-T y.
 * All of M_f's m singular values then exceed LSTSQ_RCOND of the largest, so numpy.linalg.lstsq keeps
 * them all and its solution (the pseudo-inverse's) is this one. Returns 0 (x untouched) otherwise.
 */
static int min_norm_solve(const Stacked *S, const double *y, const int *free_, int nf, double *xf)
{
    double C[NJ_MAX][STACK_MAX], Rm[NJ_MAX * NJ_MAX], Ri[NJ_MAX * NJ_MAX], v0[NJ_MAX], scratch[STACK_MAX] = {0};
    double z[NJ_MAX];
    const int m = S->m;
    for (int i = 0; i < m; i++) /* column i of M_f^T: row i of M_f */
        for (int a = 0; a < nf; a++)
            C[i][a] = S->M[free_[a]][i];
    householder_qr(C, nf, m, scratch, Rm, v0);
    if (!well_conditioned(Rm, m, Ri))
        return 0;
    for (int i = 0; i < m; i++) { /* z = R^-T y */
        double acc = 0.0;
        for (int j = 0; j <= i; j++)
            acc += Ri[j * m + i] * y[j];
        z[i] = acc;
    }
    for (int a = 0; a < nf; a++)
        xf[a] = a < m ? z[a] : 0.0;
    for (int k = m - 1; k >= 0; k--) { /* x = H_0 H_1 ... H_{m-1} [z; 0] */
        if (v0[k] == 0.0)
            continue;
        double dot = v0[k] * xf[k], vn2 = v0[k] * v0[k];
        for (int a = k + 1; a < nf; a++) {
            dot += C[k][a] * xf[a];
            vn2 += C[k][a] * C[k][a];
        }
        double f = 2.0 * dot / vn2;
        xf[k] -= f * v0[k];
        for (int a = k + 1; a < nf; a++)
            xf[a] -= f * C[k][a];
    }
    return 1;
}

/*
 * laws.least_squares over the joints not held: x minimising || M_f x_f - y || with x = 0 on the held
 * joints, minimum norm where singular. Fewer rows than free joints (a 7-joint arm's 6 task rows with
 * lambda = 0 and no row active): min_norm_solve where it applies. Else Householder QR of M_f; where R
 * is proved well conditioned (well_conditioned) x_f = R^-1 Q^T y, else the SVD of R.
 */
static void least_squares(const Stacked *S, const double *y, const int *held, int n, double *x)
{
    double C[NJ_MAX][STACK_MAX], r[STACK_MAX], Rm[NJ_MAX * NJ_MAX], Ri[NJ_MAX * NJ_MAX], xf[NJ_MAX];
    int free_[NJ_MAX], nf = 0;
    for (int j = 0; j < n; j++)
        if (!held[j])
            free_[nf++] = j;
    memset(x, 0, sizeof(double) * (size_t)n);
    if (nf == 0)
        return;
    if (S->m < nf && min_norm_solve(S, y, free_, nf, xf)) {
        for (int a = 0; a < nf; a++)
            x[free_[a]] = xf[a];
        return;
    }
    memcpy(r, y, sizeof(double) * (size_t)S->m);
    for (int a = 0; a < nf; a++)
        memcpy(C[a], S->M[free_[a]], sizeof(double) * (size_t)S->m);
    householder_qr(C, S->m, nf, r, Rm, NULL);
    for (int i = S->m; i < nf; i++)
        r[i] = 0.0;
    if (well_conditioned(Rm, nf, Ri))
        for (int i = 0; i < nf; i++) { /* x_f = R^-1 Q^T y */
            double acc = 0.0;
            for (int j = i; j < nf; j++)
                acc += Ri[i * nf + j] * r[j];
            xf[i] = acc;
        }
    else
        jacobi_svd_solve(Rm, nf, r, xf);
    for (int a = 0; a < nf; a++)
        x[free_[a]] = xf[a];
}

/* laws._objective: f(x) = sum_eq w r^2 + sum_one-sided w min(r, 0)^2 + ||J x - rhs||^2 + lam2 ||x||^2,
 * r = A x - b. */
static double objective(const Rows *R, const double *J, int n, const double *rhs, double lam2, const double *x)
{
    double rows = 0.0, task = 0.0;
    for (int k = 0; k < R->count; k++) {
        double r = dot_n(R->A[k], x, n) - R->b[k];
        if (R->one_sided[k] && r > 0.0)
            r = 0.0;
        rows += R->w[k] * (r * r);
    }
    for (int i = 0; i < 6; i++) {
        double e = dot_n(J + i * n, x, n) - rhs[i];
        task += e * e;
    }
    return rows + task + lam2 * dot_n(x, x, n);
}

/* The rows active at x: the equalities and the one-sided rows x violates (A_k x < b_k). */
static void active_rows(const Rows *R, int n, const double *x, int *active)
{
    for (int k = 0; k < R->count; k++)
        active[k] = !R->one_sided[k] || dot_n(R->A[k], x, n) < R->b[k];
}

/* laws.newton_step: the Newton step at x for || M q - y ||^2 with the `held` joints fixed (step 0), the
 * free ones solving || M_f s + (M x - y) || (least_squares), and half the gradient, grad = M^T (M x - y). */
static void newton_step(const Stacked *S, const double *x, int n, const int *held, double *step, double *grad)
{
    double resid[STACK_MAX], neg[STACK_MAX];
    for (int i = 0; i < S->m; i++) {
        double acc = -S->y[i];
        for (int j = 0; j < n; j++)
            acc += S->M[j][i] * x[j];
        resid[i] = acc;
        neg[i] = -acc;
    }
    for (int j = 0; j < n; j++) {
        double g = 0.0;
        for (int i = 0; i < S->m; i++)
            g += S->M[j][i] * resid[i];
        grad[j] = g;
    }
    least_squares(S, neg, held, n, step);
}

/* The box lo <= q-dot <= hi of weighted_solve, per joint, in rad/s. */
typedef struct {
    double lo[NJ_MAX], hi[NJ_MAX];
} Box;

static double clip(double v, const Box *B, int j) { return v < B->lo[j] ? B->lo[j] : (v > B->hi[j] ? B->hi[j] : v); }

/* laws.feasible_fraction: the largest t in [0, 1] with lo <= x + t step <= hi, and in *block the joint
 * whose bound stops it (-1: none); the first in index order among equals. */
static double feasible_fraction(const double *x, const double *step, int n, const Box *B, int *block)
{
    double t = 1.0;
    *block = -1;
    for (int j = 0; j < n; j++) {
        double r;
        if (step[j] > 0.0 && x[j] + step[j] > B->hi[j])
            r = (B->hi[j] - x[j]) / step[j];
        else if (step[j] < 0.0 && x[j] + step[j] < B->lo[j])
            r = (B->lo[j] - x[j]) / step[j];
        else
            continue;
        if (r < t) {
            t = r;
            *block = j;
        }
    }
    return t > 0.0 ? t : 0.0;
}

/* laws.release: the held joint whose gradient points most into the box (-1: none, x is the minimiser). */
static int release(const int *held, const double *x, const double *grad, int n, const Box *B)
{
    double best = 0.0;
    int joint = -1;
    for (int j = 0; j < n; j++) {
        if (!held[j] || !(B->lo[j] < B->hi[j])) /* a joint whose box has no width stays */
            continue;
        double inward = x[j] <= B->lo[j] ? -grad[j] : grad[j];
        if (inward > best) {
            best = inward;
            joint = j;
        }
    }
    return joint;
}

/* laws.line_search: Armijo backtracking along x + t step, t = t_max, t_max/2, ... >= MIN_STEP (clipped
 * for rounding); the first trial with f <= f(x) + ARMIJO t grad_f . step and f < f(x) replaces x, *f and
 * *t. Returns 0 if none does. */
static int line_search(const Rows *R, const double *J, int n, const double *rhs, double lam2, const Box *B,
                       const double *step, const double *grad, double t_max, double *x, double *f, double *t_out)
{
    double trial[NJ_MAX], slope = 2.0 * dot_n(grad, step, n);
    for (double t = t_max; t >= MIN_STEP; t *= 0.5) {
        for (int j = 0; j < n; j++)
            trial[j] = clip(x[j] + t * step[j], B, j);
        double f_trial = objective(R, J, n, rhs, lam2, trial);
        if (f_trial <= *f + ARMIJO * t * slope && f_trial < *f) {
            memcpy(x, trial, sizeof(double) * (size_t)n);
            *f = f_trial;
            *t_out = t;
            return 1;
        }
    }
    return 0;
}

/* One iteration of weighted_solve's active-set loop on (qd, held, f); returns 0 when the solve is done. */
static int solve_iteration(const Rows *R, const double *J, int n, const double *rhs, double lam2, const Box *B,
                           double *qd, int *held, double *f)
{
    Stacked S;
    double step[NJ_MAX], grad[NJ_MAX], top = 0.0, t;
    int active[ROWS_MAX], block = -1;
    active_rows(R, n, qd, active);
    stacked_system(R, active, J, n, rhs, lam2, &S);
    newton_step(&S, qd, n, held, step, grad);
    for (int j = 0; j < n; j++)
        top = fabs(step[j]) > top ? fabs(step[j]) : top;
    double t_max = top > NEWTON_TOL ? feasible_fraction(qd, step, n, B, &block) : 0.0;
    if (top > NEWTON_TOL && block >= 0 && t_max * top <= NEWTON_TOL) { /* a free joint on its bound (to
                                                                        * rounding) that the step would
                                                                        * leave: hold it */
        qd[block] = step[block] > 0.0 ? B->hi[block] : B->lo[block];
        held[block] = 1;
        *f = objective(R, J, n, rhs, lam2, qd);
        return 1;
    }
    if (top <= NEWTON_TOL) { /* the free joints' last step, within the tolerance: taken (laws.weighted_solve) */
        for (int j = 0; j < n; j++)
            qd[j] = clip(qd[j] + step[j], B, j);
        *f = objective(R, J, n, rhs, lam2, qd);
    }
    if (top <= NEWTON_TOL || !line_search(R, J, n, rhs, lam2, B, step, grad, t_max, qd, f, &t)) {
        /* the free joints are optimal (no step, or none that decreases f): free the held joint the
         * gradient pulls in */
        int joint = release(held, qd, grad, n, B);
        if (joint < 0)
            return 0;
        held[joint] = 0;
        return 1;
    }
    if (block >= 0 && t == t_max) { /* the bound of `block` stopped the step: hold it there */
        qd[block] = step[block] > 0.0 ? B->hi[block] : B->lo[block];
        held[block] = 1;
        *f = objective(R, J, n, rhs, lam2, qd);
    }
    return 1;
}

/* laws.held_sides: -1 where x is at its lower bound (a box of no width too), +1 at its upper, 0 inside. */
static void held_sides(const double *x, int n, const Box *B, double *side)
{
    for (int j = 0; j < n; j++)
        side[j] = x[j] <= B->lo[j] ? -1.0 : (x[j] >= B->hi[j] ? 1.0 : 0.0);
}

/* laws.held_mask: the sides as the result vector's `held` slot (bit j: lower bound, bit NJ_MAX + j: upper). */
static double held_mask(const double *side, int n)
{
    double mask = 0.0;
    for (int j = 0; j < n; j++)
        mask += side[j] < 0.0 ? ldexp(1.0, j) : (side[j] > 0.0 ? ldexp(1.0, NJ_MAX + j) : 0.0);
    return mask;
}

/* laws.mask_sides: the inverse of held_mask for n joints (a slot that is no such mask: none held). */
static void mask_sides(double mask, int n, double *side)
{
    const long m = mask >= 0.0 && mask < ldexp(1.0, 2 * NJ_MAX) ? (long)mask : 0;
    for (int j = 0; j < n; j++)
        side[j] = (m >> j) & 1 ? -1.0 : ((m >> (NJ_MAX + j)) & 1 ? 1.0 : 0.0);
}

/* laws.warm_start: the previous step's solution x_prev clipped into the box, the joints it held (side
 * -1: lower, +1: upper bound) on the same finite bound of this box, into x; 0 (x untouched: start cold)
 * when x_prev (NULL: none) is not finite. */
static int warm_start(const double *x_prev, const double *side, int n, const Box *B, double *x)
{
    if (x_prev == NULL)
        return 0;
    for (int j = 0; j < n; j++)
        if (!isfinite(x_prev[j]))
            return 0;
    for (int j = 0; j < n; j++) {
        x[j] = clip(x_prev[j], B, j);
        if (side[j] < 0.0 && isfinite(B->lo[j]))
            x[j] = B->lo[j];
        if (side[j] > 0.0 && isfinite(B->hi[j]))
            x[j] = B->hi[j];
    }
    return 1;
}

/*
 * laws.weighted_solve with the bounds lo <= q-dot <= hi: the minimiser of
 *   f = sum_eq w (A q - b)^2 + sum_one-sided w max(0, b - A q)^2 + ||J q - rhs||^2 + lam2 ||q||^2
 * by an active-set method on the joint bounds with Newton steps (solve_iteration), from the previous
 * step's solution (warm_start: x_prev and the bounds it held, `side`; x_prev NULL: none) or else (cold)
 * the equalities' and the task's minimiser clipped into the box, the joints at a bound held. Writes
 * q-dot; returns whether a bound is active.
 */
/* laws.solve_damping: the task's lambda^2, at least REDUNDANT_DAMPING on a redundant arm (n > 6). */
static double solve_damping(double lam2, int n)
{
    return n > 6 && lam2 < REDUNDANT_DAMPING ? REDUNDANT_DAMPING : lam2;
}

static int weighted_solve(const Rows *R, const double *J, int n, const double *rhs, double lam2, const Box *B,
                          const double *x_prev, const double *side, double *qd)
{
    Stacked S;
    double f;
    int active[ROWS_MAX], none[NJ_MAX] = {0}, held[NJ_MAX], any = 0;
    lam2 = solve_damping(lam2, n);
    if (!warm_start(x_prev, side, n, B, qd)) { /* cold */
        for (int k = 0; k < R->count; k++)
            active[k] = !R->one_sided[k];
        stacked_system(R, active, J, n, rhs, lam2, &S);
        least_squares(&S, S.y, none, n, qd);
        for (int j = 0; j < n; j++)
            qd[j] = clip(qd[j], B, j);
    }
    for (int j = 0; j < n; j++)
        held[j] = qd[j] <= B->lo[j] || qd[j] >= B->hi[j];
    f = objective(R, J, n, rhs, lam2, qd);
    for (int it = 0; it < NEWTON_ITERATIONS && solve_iteration(R, J, n, rhs, lam2, B, qd, held, &f); it++)
        ;
    for (int j = 0; j < n; j++)
        any |= qd[j] <= B->lo[j] || qd[j] >= B->hi[j];
    return any;
}

/* ----------------------------------------------------------------------------------------------
 * The laws (laws.PaperLaw, laws.SmoothLaw) and the limits stage
 * -------------------------------------------------------------------------------------------- */

/* laws.PROJECTOR_TOL: singular values below it (relative to max(1, sigma_max)) are zero in the exact
 * null-space projectors of null_space_first. */
#define PROJECTOR_TOL 1e-9

/* One-sided Jacobi rotations of the `cols` columns of W (column c at W + c * len) until they are mutually
 * orthogonal: W becomes M^T Y for M^T the columns given, Y (cols x cols, row-major; NULL: not kept)
 * orthogonal, so the columns' norms are M's singular values and W_c / |W_c| its right singular vectors.
 * Columns below JACOBI_NEGLIGIBLE of the whole are left alone (jacobi_svd_solve). */
static void jacobi_columns(double *W, int len, int cols, double *Y)
{
    double tiny = 0.0;
    for (int i = 0; i < len * cols; i++)
        tiny += W[i] * W[i];
    tiny *= JACOBI_NEGLIGIBLE * JACOBI_NEGLIGIBLE;
    for (int i = 0; Y && i < cols * cols; i++)
        Y[i] = i % (cols + 1) == 0 ? 1.0 : 0.0;
    for (int sweep = 0, rotated = 1; sweep < 60 && rotated; sweep++) {
        rotated = 0;
        for (int p = 0; p < cols - 1; p++)
            for (int q = p + 1; q < cols; q++) {
                double *wp = W + p * len, *wq = W + q * len;
                double al = dot_n(wp, wp, len), be = dot_n(wq, wq, len), ga = dot_n(wp, wq, len);
                if (ga == 0.0 || fabs(ga) <= 1e-15 * sqrt(al * be) || al <= tiny || be <= tiny)
                    continue;
                rotated = 1;
                double zeta = (be - al) / (2.0 * ga), t = (zeta >= 0.0 ? 1.0 : -1.0) / (fabs(zeta) + sqrt(1.0 + zeta * zeta));
                double cs = 1.0 / sqrt(1.0 + t * t), sn = cs * t;
                for (int i = 0; i < len; i++) {
                    double xp = wp[i], xq = wq[i];
                    wp[i] = cs * xp - sn * xq;
                    wq[i] = sn * xp + cs * xq;
                }
                for (int i = 0; Y && i < cols; i++) {
                    double xp = Y[i * cols + p], xq = Y[i * cols + q];
                    Y[i * cols + p] = cs * xp - sn * xq;
                    Y[i * cols + q] = sn * xp + cs * xq;
                }
            }
    }
}

/* The singular values of the columns jacobi_columns orthogonalised (their norms) into s; returns the
 * largest. */
static double column_norms(const double *W, int len, int cols, double *s)
{
    double smax = 0.0;
    for (int c = 0; c < cols; c++) {
        s[c] = sqrt(dot_n(W + c * len, W + c * len, len));
        smax = s[c] > smax ? s[c] : smax;
    }
    return smax;
}

/*
 * laws.null_space_first: the perturbation of a redundant arm (nj > 6), the task's null space first,
 *   q_n = N (A N)*[xdot0; 0],  q_rep = q_n + A*([xdot0; 0] - A q_n),
 * N = I - J^+ J from J's SVD (laws.null_projector), (A N)* the damped inverse on A N's range only
 * (laws._range_pinv: its damping set by the smallest singular value kept), A* eq. (4) (dls_solve). The
 * SVDs by one-sided Jacobi rotations of J^T's and (A N)^T's columns, which keep the small singular
 * values that decide the ranks accurate (those of J^T J would be off by ~1e-8 sigma_max).
 */
static void null_space_first(int mode, const double *J0p, const double *J, int nj, const double *xdot0, const Prm *p,
                             double *qrep)
{
    double W[6 * NJ_MAX], Y[36], s[6], N[NJ_MAX * NJ_MAX], A[6 * NJ_MAX], target[6] = {0, 0, 0, 0, 0, 0};
    double pinv_t[NJ_MAX] = {0}, q_null[NJ_MAX], rest[6], corr[NJ_MAX], smin;
    const int rows = mode == 1 ? 3 : (mode == 2 ? 5 : 6);
    memcpy(A, J0p, sizeof(double) * 3 * (size_t)nj);
    if (rows > 3)
        memcpy(A + 3 * nj, J + 3 * nj, sizeof(double) * (size_t)((rows - 3) * nj));
    for (int i = 0; i < 3; i++)
        target[i] = xdot0[i];
    memcpy(W, J, sizeof(double) * 6 * (size_t)nj); /* J^T's columns: J's rows */
    jacobi_columns(W, nj, 6, NULL);
    double smax = column_norms(W, nj, 6, s), tol = PROJECTOR_TOL * (smax > 1.0 ? smax : 1.0);
    for (int i = 0; i < nj * nj; i++)
        N[i] = i % (nj + 1) == 0 ? 1.0 : 0.0;
    for (int c = 0; c < 6; c++) /* N = I - sum v v^T over the kept right singular vectors v = W_c / s_c */
        if (s[c] > tol)
            for (int i = 0; i < nj; i++)
                for (int j = 0; j < nj; j++)
                    N[i * nj + j] -= (W[c * nj + i] / s[c]) * (W[c * nj + j] / s[c]);
    for (int r = 0; r < rows; r++) /* (A N)^T's columns: the rows of A N */
        for (int j = 0; j < nj; j++) {
            double acc = 0.0;
            for (int i = 0; i < nj; i++)
                acc += A[r * nj + i] * N[i * nj + j];
            W[r * nj + j] = acc;
        }
    jacobi_columns(W, nj, rows, Y);
    smax = column_norms(W, nj, rows, s);
    tol = PROJECTOR_TOL * (smax > 1.0 ? smax : 1.0);
    smin = INFINITY;
    for (int c = 0; c < rows; c++)
        if (s[c] > tol && s[c] < smin)
            smin = s[c];
    if (smin < INFINITY) { /* (A N)* target = sum over kept c of W_c (Y_c . target) / (s_c^2 + lambda^2) */
        double lam2 = damping_factor(smin, p->eps, p->lmax);
        for (int c = 0; c < rows; c++) {
            if (!(s[c] > tol))
                continue;
            double yt = 0.0;
            for (int i = 0; i < rows; i++)
                yt += Y[i * rows + c] * target[i];
            for (int j = 0; j < nj; j++)
                pinv_t[j] += W[c * nj + j] * (yt / (s[c] * s[c] + lam2));
        }
    }
    for (int i = 0; i < nj; i++)
        q_null[i] = dot_n(N + i * nj, pinv_t, nj);
    for (int r = 0; r < rows; r++)
        rest[r] = target[r] - dot_n(A + r * nj, q_null, nj);
    dls_solve(A, rows, nj, rest, p->eps, p->lmax, corr, &smin);
    for (int j = 0; j < nj; j++)
        qrep[j] = q_null[j] + corr[j];
}

/* laws.PaperLaw: CLIK plus the closest pair's perturbation (+ escape), eqs. (11), (14), (16); c: the
 * closest of the obstacle pair and the environment's contacts (NULL: none). Returns a_v. */
static double paper_law(const Step *st, const Contact *c, double *qd)
{
    const int nj = st->ch->nj;
    memcpy(qd, st->task.qd, sizeof(double) * (size_t)nj);
    if (c == NULL || !(c->activation > 0.0))
        return 0.0;
    double speed = c->activation * st->prm->v_rep, qrep[NJ_MAX];
    double xdot0[3] = {speed * c->direction[0], speed * c->direction[1], speed * c->direction[2]};
    if (nj > 6) /* a redundant arm: the task's null space first */
        null_space_first(st->mode, c->J0p, st->k.J, nj, xdot0, st->prm, qrep);
    else
        perturbation(st->mode, c->J0p, st->k.J, nj, xdot0, st->prm, qrep);
    if (c->escape_weight > 0.0)
        escape(st->mode, c->J0p, st->k.J, nj, c->direction, c->escape, c->escape_weight * speed, st->prm, qrep);
    for (int j = 0; j < nj; j++)
        qd[j] += qrep[j];
    return c->activation;
}

/* controller._reach: the box of the law's solve. With pairs engaged and acceleration limits, the joint
 * velocities reachable from the previous command within the reaction time, last_qd +- qdd_max delay,
 * within the speed limit; else the speed limit +-qd_max alone. */
static void reach(const Step *st, int engaged, Box *B)
{
    const double cap = st->prm->qd_max, tau = st->delay;
    for (int j = 0; j < st->ch->nj; j++) {
        double lo = -cap, hi = cap;
        if (engaged && st->limits) {
            double v = st->last_qd[j], a = st->qdd_max[j] * tau; /* inf without a limit: the speed limit */
            lo = v - a < -cap ? -cap : (v - a > cap ? cap : v - a);
            hi = v + a > cap ? cap : (v + a < -cap ? -cap : v + a);
        }
        B->lo[j] = lo;
        B->hi[j] = hi;
    }
}

/* laws.SmoothLaw on the pairs closest_pair collected: CLIK alone while nothing is engaged and it is
 * within the speed limit; else the weighted solve of smooth_rows, started from the previous step's
 * (warm_start). Returns the largest a_v of the rows; *bounded: a bound is active; `held`: the bound each
 * joint ended at (held_sides; 0 without the solve). */
static double smooth_law(const Step *st, Strongest *h, double *qd, int *bounded, double *held)
{
    const int nj = st->ch->nj;
    Rows R;
    Contact *engaged[SMOOTH_MAX_PAIRS];
    int order[SMOOTH_MAX_PAIRS], ne = kept_pairs(h, order), within = 1;
    memcpy(qd, st->task.qd, sizeof(double) * (size_t)nj);
    memset(held, 0, sizeof(double) * NJ_MAX);
    *bounded = 0;
    for (int j = 0; j < nj; j++)
        within &= st->task.qd[j] >= -st->prm->qd_max && st->task.qd[j] <= st->prm->qd_max;
    if (ne == 0 && within && solve_damping(st->task.lam2, nj) == st->task.lam2) /* (laws.SmoothLaw) */
        return 0.0;
    for (int i = 0; i < ne; i++) {
        engaged[i] = &h->pool[order[i]];
        contact_direction(st, engaged[i]);
    }
    double rhs[6];
    yielding_task(st, engaged, ne, rhs);
    double top = smooth_rows(st, engaged, ne, rhs, &R);
    Box B;
    double side[NJ_MAX];
    reach(st, ne > 0, &B);
    mask_sides(*st->last_held, nj, side);
    weighted_solve(&R, st->k.J, nj, rhs, st->task.lam2, &B, st->last_qd_raw, side, qd);
    held_sides(qd, nj, &B, held);
    for (int j = 0; j < nj; j++) /* the law's saturation: a joint at its speed limit */
        *bounded |= qd[j] <= -st->prm->qd_max || qd[j] >= st->prm->qd_max;
    return top;
}

/* controller._limit: the jerk-limited tracking of the law's command from the previous one
 * (limits.track); without limits the command itself and its acceleration by finite difference.
 * Returns whether the limits changed the command (by more than LIMITED_TOL on some joint). */
static int limit(const Step *st, double *qd, double *qdd)
{
    const int nj = st->ch->nj;
    double target[NJ_MAX], a[NJ_MAX];
    if (!st->limits) {
        for (int j = 0; j < nj; j++)
            qdd[j] = (qd[j] - st->last_qd[j]) / st->prm->dt;
        return 0;
    }
    memcpy(target, qd, sizeof(double) * (size_t)nj);
    for (int j = 0; j < nj; j++) /* a joint the position limits held restarts from zero acceleration */
        a[j] = ((int)*st->last_joint_limited >> j) & 1 ? 0.0 : st->last_qdd[j];
    track(st->last_qd, a, target, st->qdd_max, st->qddd_max, st->prm->dt, nj, qd, qdd);
    for (int j = 0; j < nj; j++)
        if (fabs(qd[j] - target[j]) > LIMITED_TOL)
            return 1;
    return 0;
}

/* limits.braking_speed: the largest speed towards a limit `distance` [rad] away from which slowing by
 * accel dt per step stops exactly at it: v = (m + theta) accel dt with s = distance / (accel dt^2), m the
 * largest integer with m (m + 1) / 2 <= s, theta = (s - m (m + 1) / 2) / (m + 1). */
static double braking_speed(double distance, double accel, double dt)
{
    double d = distance > 0.0 ? distance : 0.0;
    if (isinf(d))
        return INFINITY;
    if (!isfinite(accel))
        return d / dt;
    double per_step = accel * dt, s = d / (per_step * dt);
    double m = floor((sqrt(1.0 + 8.0 * s) - 1.0) / 2.0);
    if ((m + 1.0) * (m + 2.0) / 2.0 <= s) /* the float floor, made exact */
        m = m + 1.0;
    if (m * (m + 1.0) / 2.0 > s)
        m = m - 1.0;
    return (m + (s - m * (m + 1.0) / 2.0) / (m + 1.0)) * per_step;
}

/* controller._position_limit (limits.position_limit): q-dot within [-braking_speed(q - lo),
 * braking_speed(hi - q)] per joint; a joint it changed (changed[j] = 1) gets the acceleration
 * (q-dot - previous)/dt. */
static void position_limit(const Step *st, double *qd, double *qdd, int *changed)
{
    const int nj = st->ch->nj;
    const double *lower = st->joint_range, *upper = lower + nj, *accel = upper + nj, dt = st->prm->dt;
    for (int j = 0; j < nj; j++) {
        double hi = braking_speed(upper[j] - st->q[j], accel[j], dt);
        double lo = -braking_speed(st->q[j] - lower[j], accel[j], dt);
        changed[j] = qd[j] > hi || qd[j] < lo;
        if (!changed[j])
            continue;
        qd[j] = qd[j] > hi ? hi : lo;
        qdd[j] = (qd[j] - st->last_qd[j]) / dt;
    }
}

/* Joint-speed saturation at +-qd_max: per joint ("clip", the paper) or the whole vector ("scale").
 * Returns 1 if the command changed. */
static int saturate(double *qd, int nj, double qd_max, int scale)
{
    double peak = 0.0;
    for (int j = 0; j < nj; j++)
        if (fabs(qd[j]) > peak)
            peak = fabs(qd[j]);
    if (!(peak > qd_max))
        return 0;
    for (int j = 0; j < nj; j++) {
        double v = scale ? qd[j] * (qd_max / peak) : qd[j];
        qd[j] = v > qd_max ? qd_max : (v < -qd_max ? -qd_max : v); /* (after scale: its rounding) */
    }
    return 1;
}

/* Write the result vector (layout.FIELDS). */
static void pack(double *out, int nj, const Kinematics *k, const TaskTerm *t, const Pair *pair, const double *dir,
                 double radius, double a_v, const double *qd_raw, const double *qd, int saturated, int nonfinite)
{
    memset(out, 0, sizeof(double) * OUT_SIZE);
    for (int j = 0; j < nj; j++) {
        out[OUT_QD + j] = qd[j];
        out[OUT_QD_RAW + j] = qd_raw[j];
    }
    out[OUT_SATURATED] = saturated;
    out[OUT_SEGMENT] = pair->segment;
    out[OUT_OBSTACLE] = (double)pair->obstacle;
    out[OUT_DISTANCE] = pair->distance;
    out[OUT_X] = pair->x;
    for (int i = 0; i < 3; i++) {
        out[OUT_POINT + i] = pair->point[i];
        out[OUT_WITNESS + i] = pair->witness[i];
        out[OUT_DIRECTION + i] = dir[i];
        out[OUT_EE_POS + i] = k->pee[i];
    }
    out[OUT_CLEARANCE] = pair->clearance;
    out[OUT_RADIUS] = radius;
    out[OUT_ACTIVATION] = a_v;
    for (int i = 0; i < 6; i++)
        out[OUT_ERROR + i] = t->e[i];
    out[OUT_SIGMA_MIN] = t->sigma_min;
    out[OUT_DAMPED] = t->lam2 > 0.0;
    for (int i = 0; i < 9; i++)
        out[OUT_EE_ROT + i] = k->Ree[i];
    out[OUT_NONFINITE] = nonfinite;
}

/* ----------------------------------------------------------------------------------------------
 * The Python entry point
 * -------------------------------------------------------------------------------------------- */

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

/* plan()'s arguments: the controller's constants (arrays, then the flags). */
enum { P_CHAIN, P_LINK_R, P_QDD_MAX, P_QDDD_MAX, P_JOINT_RANGE, P_STOP_DECEL, N_PLAN_ARRAYS };
#define N_FLAGS 8
#define PLAN_NAME "cobot_avoidance._kernel.plan"

/* step()'s arguments: the plan, then the arrays of one cycle (argv index = enum value). */
enum {
    A_PLAN, A_PRM, A_Q, A_PD, A_RD, A_VD, A_WD, A_CAP_A, A_CAP_B, A_CAP_VA, A_CAP_VB, A_CAP_R, A_BOX_C, A_BOX_R,
    A_BOX_H, A_BOX_V, A_BOX_W, A_CLOUD_BLOCKS, A_CLOUD_ORDER, A_PERSON, A_LAST, N_ARGS
};

/* A controller's constants, checked and copied once (plan()): the chain (its pointers into `data`), the link
 * radii, the limits, the stop decelerations and the flags. Immutable: what step() reads is what plan() checked. */
typedef struct {
    Chain ch;
    const double *link_r, *qdd_max, *qddd_max, *joint_range, *decel; /* ns, nj, nj, 3 nj, nj: into data */
    int flag[N_FLAGS]; /* mode, avoidance, relative, scale, law, limits, ssm, iso */
    double data[];
} Plan;

static void plan_free(PyObject *capsule)
{
    PyMem_RawFree(PyCapsule_GetPointer(capsule, PLAN_NAME));
}

/* plan(chain, link_r, qdd_max, qddd_max, joint_range, stop_deceleration, mode, avoidance, relative, scale, law,
 * limits, ssm, iso): the constants of step() (see there), checked and copied, as an opaque capsule. */
static PyObject *kernel_plan(PyObject *self, PyObject *const *argv, Py_ssize_t argc)
{
    static const char *names[N_PLAN_ARRAYS] = {"chain", "link_r", "qdd_max", "qddd_max", "joint_range",
                                               "stop_deceleration"};
    (void)self;
    double *ptr[N_PLAN_ARRAYS];
    Py_ssize_t len[N_PLAN_ARRAYS], total = 0;
    int flag[N_FLAGS];
    Chain ch;
    if (argc != N_PLAN_ARRAYS + N_FLAGS) {
        PyErr_Format(PyExc_TypeError, "plan() takes %d arguments", N_PLAN_ARRAYS + N_FLAGS);
        return NULL;
    }
    for (int i = 0; i < N_PLAN_ARRAYS; i++) {
        if ((ptr[i] = array_data(argv[i], -1, 0, names[i], &len[i])) == NULL)
            return NULL;
        total += len[i];
    }
    for (int i = 0; i < N_FLAGS; i++) {
        long v = PyLong_AsLong(argv[N_PLAN_ARRAYS + i]);
        if (v == -1 && PyErr_Occurred())
            return NULL;
        flag[i] = (int)v;
    }
    if (parse_chain(ptr[P_CHAIN], len[P_CHAIN], &ch) != 0) {
        PyErr_SetString(PyExc_ValueError, "chain: inconsistent header or sizes (see _kernel.c)");
        return NULL;
    }
    const int nj = ch.nj;
    if (len[P_LINK_R] != ch.ns || len[P_QDD_MAX] != nj || len[P_QDDD_MAX] != nj || len[P_JOINT_RANGE] != 3 * nj
        || len[P_STOP_DECEL] != nj) {
        PyErr_Format(PyExc_TypeError, "qdd_max, qddd_max, stop_deceleration: expected %d values, joint_range %d, "
                     "link_r %d", nj, 3 * nj, ch.ns);
        return NULL;
    }
    if (flag[4] != LAW_PAPER && flag[4] != LAW_SMOOTH && flag[4] != LAW_CLIK) {
        PyErr_SetString(PyExc_ValueError, "law: unknown code (layout.KERNEL_LAWS)");
        return NULL;
    }
    if (flag[6] != SSM_OFF && flag[6] != SSM_STOP && flag[6] != SSM_SCALE) {
        PyErr_SetString(PyExc_ValueError, "ssm: unknown code (layout.KERNEL_SSM)");
        return NULL;
    }
    Plan *pl = PyMem_RawMalloc(sizeof(Plan) + sizeof(double) * (size_t)total);
    if (pl == NULL)
        return PyErr_NoMemory();
    const double **copies[N_PLAN_ARRAYS] = {NULL, &pl->link_r, &pl->qdd_max, &pl->qddd_max, &pl->joint_range,
                                            &pl->decel};
    double *at = pl->data;
    for (int i = 0; i < N_PLAN_ARRAYS; i++) {
        memcpy(at, ptr[i], sizeof(double) * (size_t)len[i]);
        if (copies[i] != NULL)
            *copies[i] = at;
        at += len[i];
    }
    parse_chain(pl->data, len[P_CHAIN], &pl->ch); /* checked above: the same values */
    memcpy(pl->flag, flag, sizeof(flag));
    PyObject *capsule = PyCapsule_New(pl, PLAN_NAME, plan_free);
    if (capsule == NULL)
        PyMem_RawFree(pl);
    return capsule;
}

/* step()'s arrays (checked float64 and C-contiguous, their sizes where fixed) into ptr and len (by argv index). */
static int read_args(PyObject *const *argv, Py_ssize_t argc, const Plan *pl, double **ptr, Py_ssize_t *len)
{
    static const char *names[N_ARGS] = {"plan", "prm", "q", "target.position", "target.rotation",
                                        "target.linear_velocity", "target.angular_velocity", "obstacles.positions",
                                        "obstacles.ends", "obstacles.velocities", "obstacles.end_velocities",
                                        "obstacles.radii", "boxes.centres", "boxes.rotations", "boxes.half_extents",
                                        "boxes.velocities", "boxes.angular_velocities", "cloud.blocks", "cloud.order",
                                        "person", "last_out"};
    const Py_ssize_t sizes[N_ARGS] = {0, PRM_SIZE, pl->ch.nj, 3, 9, 3, 3, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1,
                                      -1, -1, OUT_SIZE};
    for (int i = A_PRM; i < N_ARGS; i++)
        if ((ptr[i] = array_data(argv[i], sizes[i], 0, names[i], &len[i])) == NULL)
            return -1;
    (void)argc;
    return 0;
}

/* Whether the index fits the capsules it came with: read-only arrays (so unchanged since it was built),
 * `order` one entry per capsule, and blocks that cover it in turn. */
static int cloud_index_valid(PyObject *const *argv, const ObstacleSet *o)
{
    static const int frozen[] = {A_CAP_A, A_CAP_B, A_CAP_R, A_CLOUD_BLOCKS, A_CLOUD_ORDER};
    if (o->nb == 0 || o->n_order != o->M)
        return 0;
    for (size_t i = 0; i < sizeof(frozen) / sizeof(frozen[0]); i++)
        if (PyArray_ISWRITEABLE((PyArrayObject *)argv[frozen[i]]))
            return 0;
    double next = 0.0;
    for (Py_ssize_t b = 0; b < o->nb; b++) {
        const double *blk = o->blocks + BLOCK_FIELDS * b;
        if (blk[4] != next || !(blk[5] >= 1.0))
            return 0;
        next += blk[5];
    }
    return next == (double)o->M;
}

/* The obstacle set of step()'s arrays, its sizes checked against the radii (M) and the box centres (K);
 * -1 with a Python exception. */
static int parse_obstacles(PyObject *const *argv, double *const *ptr, const Py_ssize_t *len, ObstacleSet *obs)
{
    ObstacleSet o = {len[A_CAP_R], len[A_BOX_C] / 3, ptr[A_CAP_A], ptr[A_CAP_B], ptr[A_CAP_VA], ptr[A_CAP_VB],
                     ptr[A_CAP_R], 0, ptr[A_BOX_C], ptr[A_BOX_R], ptr[A_BOX_H], ptr[A_BOX_V], ptr[A_BOX_W]};
    o.spheres = argv[A_CAP_B] == argv[A_CAP_A] && argv[A_CAP_VB] == argv[A_CAP_VA];
    o.nb = len[A_CLOUD_BLOCKS] / BLOCK_FIELDS;
    o.n_order = len[A_CLOUD_ORDER];
    o.blocks = ptr[A_CLOUD_BLOCKS];
    o.order = ptr[A_CLOUD_ORDER];
    if (len[A_CLOUD_BLOCKS] % BLOCK_FIELDS != 0 || !cloud_index_valid(argv, &o))
        o.nb = 0; /* no index, or not this cloud's: every capsule, in order (the same result) */
    *obs = o;
    const Py_ssize_t M = o.M, K = o.K;
    if (len[A_CAP_A] != 3 * M || len[A_CAP_B] != 3 * M || len[A_CAP_VA] != 3 * M || len[A_CAP_VB] != 3 * M
        || len[A_BOX_C] != 3 * K || len[A_BOX_R] != 9 * K || len[A_BOX_H] != 3 * K || len[A_BOX_V] != 3 * K
        || len[A_BOX_W] != 3 * K) {
        PyErr_SetString(PyExc_TypeError, "obstacles: ends and velocities must be (M, 3) for radii (M,), box "
                        "centres, half extents, velocities (K, 3) and rotations (K, 3, 3)");
        return -1;
    }
    return 0;
}

/* The state, target, limits and flags of step() into `st` (its arrays' sizes already checked). */
static void fill_step(Step *st, const Plan *pl, double *const *ptr, const Py_ssize_t *len)
{
    const int *flag = pl->flag;
    st->q = ptr[A_Q];
    st->p_d = ptr[A_PD];
    st->R_d = ptr[A_RD];
    st->v_d = ptr[A_VD];
    st->w_d = ptr[A_WD];
    st->link_r = pl->link_r;
    st->last_qd = ptr[A_LAST] + OUT_QD;
    st->last_qdd = ptr[A_LAST] + OUT_QDD;
    st->last_joint_limited = ptr[A_LAST] + OUT_JOINT_LIMITED;
    st->last_qd_raw = ptr[A_LAST] + OUT_QD_RAW;
    st->last_held = ptr[A_LAST] + OUT_HELD;
    st->qdd_max = pl->qdd_max;
    st->qddd_max = pl->qddd_max;
    st->joint_range = pl->joint_range;
    st->mode = flag[0];
    st->avoidance = flag[1];
    st->relative = flag[2];
    st->scale = flag[3];
    st->law = flag[4];
    st->limits = flag[5];
    st->ssm = flag[6];
    st->iso = flag[7];
    st->person = len[A_PERSON] > 0 ? ptr[A_PERSON] : NULL;
    st->decel = pl->decel;
    st->reaction = st->prm->dt + st->prm->data_age + st->prm->ssm_latency;
    st->region = st->iso ? ISO_RADIUS_MAX : st->prm->r_sup;
    st->qdd_finite = 1;
    for (int j = 0; j < st->ch->nj; j++)
        st->qdd_finite &= isfinite(st->qdd_max[j]) != 0;
    st->delay = st->limits ? reaction_time(st->qdd_max, st->qddd_max, st->prm->dt, st->ch->nj) : 0.0;
}

/* The arguments of step() into `st` (and the structures it points to); -1 with a Python exception. */
static int parse_step(PyObject *const *argv, Py_ssize_t argc, Step *st, Prm *prm, ObstacleSet *obs)
{
    double *ptr[N_ARGS];
    Py_ssize_t len[N_ARGS];
    if (argc != N_ARGS) {
        PyErr_Format(PyExc_TypeError, "step() takes %d arguments", N_ARGS);
        return -1;
    }
    const Plan *pl = PyCapsule_GetPointer(argv[A_PLAN], PLAN_NAME);
    if (pl == NULL)
        return -1;
    if (read_args(argv, argc, pl, ptr, len) != 0)
        return -1;
    if (parse_obstacles(argv, ptr, len, obs) != 0)
        return -1;
    if (len[A_PERSON] != 0 && len[A_PERSON] != obs->M + obs->K) {
        PyErr_SetString(PyExc_TypeError, "person: expected one flag per obstacle (capsules, then boxes) or none");
        return -1;
    }
    *prm = parse_prm(ptr[A_PRM]);
    st->ch = &pl->ch;
    st->prm = prm;
    st->obs = obs;
    fill_step(st, pl, ptr, len);
    return 0;
}

/* Whether q and the target are finite (else nothing can be computed from them). */
static int finite_state(const Step *st)
{
    double c = 0.0;
    for (int j = 0; j < st->ch->nj; j++)
        c += st->q[j] * 0.0;
    for (int i = 0; i < 3; i++)
        c += st->p_d[i] * 0.0 + st->v_d[i] * 0.0 + st->w_d[i] * 0.0;
    for (int i = 0; i < 9; i++)
        c += st->R_d[i] * 0.0;
    return c == 0.0;
}

/* The result of a non-finite state, as controller._step_numpy writes it: no command, no pair. */
static void pack_nonfinite(double *out, int nonfinite)
{
    memset(out, 0, sizeof(double) * OUT_SIZE);
    out[OUT_SEGMENT] = out[OUT_OBSTACLE] = -1.0;
    out[OUT_DISTANCE] = out[OUT_CLEARANCE] = INFINITY;
    out[OUT_SIGMA_MIN] = NAN;
    for (int i = 0; i < 3; i++)
        out[OUT_EE_POS + i] = NAN;
    for (int i = 0; i < 9; i++)
        out[OUT_EE_ROT + i] = NAN;
    for (int i = 0; i < 6; i++)
        out[OUT_ERROR + i] = NAN;
    out[OUT_NONFINITE] = 2 | nonfinite;
    out[OUT_ENGAGED] = -1.0;
}

/* obstacle_flags over all the obstacle set's arrays: bit 0 non-finite values, bit 2 a negative radius. */
static int obstacle_set_flags(const ObstacleSet *o)
{
    const Py_ssize_t M = o->M, K = o->K;
    const Py_ssize_t Mb = o->spheres ? 0 : M; /* b and vb are a and va: read once */
    const double *arrays[10] = {o->a, o->b, o->va, o->vb, o->r, o->bc, o->bR, o->bh, o->bv, o->bw};
    const Py_ssize_t lengths[10] = {3 * M, 3 * Mb, 3 * M, 3 * Mb, M, 3 * K, 9 * K, 3 * K, 3 * K, 3 * K};
    return obstacle_flags(arrays, lengths, 10, o->r, M);
}

/* closest_pair and the environment's contacts (controller._step_numpy's law_closest): the obstacle
 * pair's contact in `closest` (zeroed if none), the floor's and self contacts in `extras`, the smooth
 * law's pairs in `heap` (controller._pairs). Returns the law's closest contact, NULL if none. */
static const Contact *law_contacts(Step *st, Strongest *heap, Contact *closest, Contact *extras)
{
    const int collect = st->law == LAW_SMOOTH && st->avoidance;
    heap->count = 0;
    closest_pair(st, collect ? heap : NULL, &st->pair);
    memset(closest, 0, sizeof(*closest));
    if (st->pair.segment >= 0) {
        contact(st, st->pair.segment, st->pair.obstacle, st->pair.distance, st->pair.x, closest);
        contact_direction(st, closest);
        memcpy(st->pair.witness, closest->witness, sizeof(closest->witness));
    }
    Contact *law_closest = st->pair.segment >= 0 ? closest : NULL;
    const int n_extra = extra_contacts(st, extras); /* floor, self (environment) */
    for (int i = 0; i < n_extra; i++) {
        if (law_closest == NULL || extras[i].distance < law_closest->distance)
            law_closest = &extras[i];
        if (collect && extras[i].activation > 0.0) /* controller._pairs' tail */
            keep_strongest(heap, &extras[i]);
    }
    if (st->law == LAW_PAPER && law_closest != NULL && law_closest->activation > 0.0)
        contact_direction(st, law_closest); /* paper_law reads it (the smooth law: its engaged pairs') */
    return law_closest;
}

/* The law's q-dot made safe to send: qd_raw its copy, a non-finite command replaced by zero (returns
 * bit 1 of the flags then), saturated for the paper and clik laws (the smooth law keeps q-dot within
 * the bounds itself and set *saturated). */
static int sendable(const Step *st, double *qd, double *qd_raw, int *saturated)
{
    const int nj = st->ch->nj;
    int bad = 0;
    for (int j = 0; j < nj; j++) {
        qd_raw[j] = qd[j];
        bad |= !isfinite(qd[j]);
    }
    if (bad)
        memset(qd, 0, sizeof(double) * NJ_MAX);
    if (st->law != LAW_SMOOTH)
        *saturated = saturate(qd, nj, st->prm->qd_max, st->scale);
    return bad ? 2 : 0;
}

/* The limits stages (limit, position_limit) on qd, then the result vector (pack and the stages' fields). */
static void limits_and_pack(Step *st, double *qd, const double *qd_raw, const double *held, const Contact *closest,
                            const Contact *law_closest, double a_v, int saturated, int nonfinite, double *out)
{
    const int nj = st->ch->nj;
    double qdd[NJ_MAX];
    int joint_limited[NJ_MAX], bits = 0;
    int limited = limit(st, qd, qdd);
    position_limit(st, qd, qdd, joint_limited);
    pack(out, nj, &st->k, &st->task, &st->pair, closest->direction, closest->radius, a_v, qd_raw, qd, saturated,
         nonfinite);
    for (int j = 0; j < nj; j++) {
        out[OUT_QDD + j] = qdd[j];
        bits |= joint_limited[j] << j;
    }
    out[OUT_LIMITED] = limited;
    out[OUT_JOINT_LIMITED] = bits;
    out[OUT_HELD] = held_mask(held, nj);
    out[OUT_ENGAGED] = law_closest != NULL && !(a_v <= 0.0) ? (double)law_closest->obstacle : -1.0;
}

/* One control cycle: the phases of controller._step_numpy, in its order. */
static void step(Step *st, double *out)
{
    Contact closest, extras[EXTRA_MAX]; /* the obstacle pair's contact; the environment's (floor, self) */
    Strongest heap;                     /* the smooth law's pairs */
    double qd[NJ_MAX], qd_raw[NJ_MAX], held[NJ_MAX] = {0}, a_v = 0.0, scale, gap;
    int saturated = 0, nonfinite = obstacle_set_flags(st->obs);
    if (!finite_state(st)) {
        pack_nonfinite(out, nonfinite);
        return;
    }
    kinematics(st->ch, st->q, &st->k);
    task_term(&st->k, st->ch->nj, st->p_d, st->R_d, st->v_d, st->w_d, st->prm, st->qdd_max, st->qdd_finite,
              st->law == LAW_SMOOTH && st->limits, st->delay, &st->task);
    segments_of(st->ch, &st->k, &st->sg);
    separation(st, nonfinite, &scale, &gap); /* ISO/TS 15066 */
    if (st->iso && st->law == LAW_SMOOTH && st->avoidance)
        iso_radius_bounds(st);
    const Contact *law_closest = law_contacts(st, &heap, &closest, extras);
    if (st->law == LAW_SMOOTH)
        a_v = smooth_law(st, &heap, qd, &saturated, held);
    else if (st->law == LAW_PAPER)
        a_v = paper_law(st, law_closest, qd);
    else /* laws.ClikLaw: the task alone */
        memcpy(qd, st->task.qd, sizeof(double) * (size_t)st->ch->nj);
    nonfinite |= sendable(st, qd, qd_raw, &saturated);
    limits_and_pack(st, qd, qd_raw, held, &closest, law_closest, a_v, saturated, nonfinite, out);
    out[OUT_SPEED_SCALE] = scale;
    out[OUT_SSM_GAP] = gap;
}

/*
 * step(plan, prm, q, p_d, R_d, v_d, w_d, cap_a, cap_b, cap_va, cap_vb, cap_r, box_c, box_R, box_h, box_v, box_w,
 *      cloud_blocks, cloud_order, person, last_out) -> out
 * plan: plan(chain, link_r, qdd_max, qddd_max, joint_range, stop_deceleration, mode, avoidance, relative, scale,
 * law, limits, ssm, iso), the controller's constants: qdd_max, qddd_max: the joints' acceleration and jerk
 * limits (nj each, inf: none); joint_range: the joints' lower and upper position limits and braking
 * decelerations (nj each, controller._joint_range); stop_deceleration: separation.StopData.deceleration (nj);
 * law: LAW_PAPER, LAW_SMOOTH or LAW_CLIK (layout.KERNEL_LAWS); limits: 1 to apply the limits stage (and, for the
 * smooth law, shape the feedback terms); ssm: SSM_OFF, SSM_STOP or SSM_SCALE (layout.KERNEL_SSM); iso: 1 for
 * radius_model "iso15066" (r = S_p, the region ISO_RADIUS_MAX).
 * Per cycle: prm (layout.PARAMS, then prm[PRM_DATA_AGE]: the obstacle data's age, part of T_r); capsules (M):
 * ends a, b (M x 3; b may be the same array as a: spheres), their velocities, radii (M); boxes (K):
 * obstacles.BoxSet's centres, rotations (K x 3 x 3), half extents, velocities, angular velocities, read in place;
 * cloud_blocks, cloud_order: the capsules' clouds.CloudIndex (empty: none; used only while it and the capsules'
 * arrays are read-only, see cloud_pairs); person: one flag per obstacle (capsules, then boxes), 1 for a person's
 * limb (empty: none is); last_out: the previous result vector (its q-dot feeds the relative-speed ramp, its q-dot
 * and q-ddot the limits stage). Returns the new result vector (layout.py).
 */
static PyObject *kernel_step(PyObject *self, PyObject *const *argv, Py_ssize_t argc)
{
    (void)self;
    Step st;
    Prm prm;
    ObstacleSet obs;
    if (parse_step(argv, argc, &st, &prm, &obs) != 0)
        return NULL;
    npy_intp size = OUT_SIZE;
    PyObject *out = PyArray_SimpleNew(1, &size, NPY_DOUBLE);
    if (out == NULL)
        return NULL;
    step(&st, (double *)PyArray_DATA((PyArrayObject *)out));
    return out;
}

/*
 * environment_candidates(plan, prm, q) -> ((segment, code, distance, x), ...)
 * The floor's and the self pairs' candidates (floor_candidates, self_candidates) within the region at q, in
 * step()'s order: what environment.Floor/SelfPairs.candidates list, for tests of the pairs self_candidates
 * skips unmeasured (tests/test_kernel_pairs.py).
 */
static PyObject *kernel_environment_candidates(PyObject *self, PyObject *const *argv, Py_ssize_t argc)
{
    (void)self;
    if (argc != 3) {
        PyErr_SetString(PyExc_TypeError, "environment_candidates() takes 3 arguments");
        return NULL;
    }
    const Plan *pl = PyCapsule_GetPointer(argv[0], PLAN_NAME);
    if (pl == NULL)
        return NULL;
    const double *prm_a = array_data(argv[1], PRM_SIZE, 0, "prm", NULL), *q = array_data(argv[2], pl->ch.nj, 0, "q",
                                                                                           NULL);
    if (prm_a == NULL || q == NULL)
        return NULL;
    Step st;
    Prm prm = parse_prm(prm_a);
    Candidate cand[EXTRA_MAX];
    memset(&st, 0, sizeof(st));
    st.ch = &pl->ch;
    st.prm = &prm;
    st.q = q;
    st.link_r = pl->link_r;
    st.iso = pl->flag[7];
    st.region = st.iso ? ISO_RADIUS_MAX : prm.r_sup;
    kinematics(st.ch, q, &st.k);
    segments_of(st.ch, &st.k, &st.sg);
    int n = floor_candidates(&st, st.region, cand);
    n += self_candidates(&st, st.region, cand + n);
    PyObject *out = PyTuple_New(n);
    for (int i = 0; out != NULL && i < n; i++) {
        PyObject *e = Py_BuildValue("(indd)", cand[i].segment, cand[i].code, cand[i].distance, cand[i].x);
        if (e == NULL) {
            Py_CLEAR(out);
            break;
        }
        PyTuple_SET_ITEM(out, i, e);
    }
    return out;
}

/* ----------------------------------------------------------------------------------------------
 * clouds.cloud_index: a cloud's voxels and its points voxel by voxel (the index cloud_pairs reads)
 * -------------------------------------------------------------------------------------------- */

/* The voxel grid of a cloud: its corner lo, the voxel's side [m] and the grid's shape, about one voxel
 * per `per_block` points over the bounding box, and never more than 2 P / per_block + 8 voxels. */
typedef struct {
    double lo[3], side;
    Py_ssize_t shape[3], cells;
} VoxelGrid;

static void voxel_grid(const double *p, Py_ssize_t n, long per_block, VoxelGrid *g)
{
    double hi[3], span[3], volume = 1.0, widest = 0.0;
    for (int i = 0; i < 3; i++)
        g->lo[i] = hi[i] = p[i];
    for (Py_ssize_t k = 0; k < n; k++)
        for (int i = 0; i < 3; i++) {
            double x = p[3 * k + i];
            g->lo[i] = x < g->lo[i] ? x : g->lo[i];
            hi[i] = x > hi[i] ? x : hi[i];
        }
    for (int i = 0; i < 3; i++) {
        span[i] = fmax(hi[i] - g->lo[i], 1e-9);
        volume *= span[i];
        widest = fmax(widest, span[i]);
    }
    g->side = fmax(cbrt(volume * (double)per_block / (double)n), widest / 1048576.0);
    for (;;) {
        g->cells = 1;
        for (int i = 0; i < 3; i++) {
            g->shape[i] = (Py_ssize_t)floor(span[i] / g->side) + 1;
            g->cells *= g->shape[i];
        }
        if (g->cells <= 2 * n / per_block + 8)
            return;
        g->side *= 1.26; /* (a flat or thin cloud: fewer, larger voxels) */
    }
}

/* Point k's voxel (row-major over the shape). */
SCAN_INLINE Py_ssize_t voxel_of(const VoxelGrid *g, const double *pk)
{
    Py_ssize_t key = 0;
    for (int i = 0; i < 3; i++) {
        Py_ssize_t c = (Py_ssize_t)((pk[i] - g->lo[i]) * (1.0 / g->side)); /* >= 0: pk >= lo */
        key = key * g->shape[i] + (c < g->shape[i] ? c : g->shape[i] - 1);
    }
    return key;
}

/* The points voxel by voxel (a counting sort, ascending within a voxel) into `order`; `start` (cells + 1)
 * receives each voxel's first position. */
static void voxel_sort(const VoxelGrid *g, const double *p, Py_ssize_t n, Py_ssize_t *key, Py_ssize_t *start,
                       double *order)
{
    memset(start, 0, sizeof(Py_ssize_t) * (size_t)(g->cells + 1));
    for (Py_ssize_t k = 0; k < n; k++) {
        key[k] = voxel_of(g, p + 3 * k);
        start[key[k] + 1]++;
    }
    for (Py_ssize_t c = 0; c < g->cells; c++)
        start[c + 1] += start[c];
    for (Py_ssize_t k = 0; k < n; k++)
        order[start[key[k]]++] = (double)k;
    for (Py_ssize_t c = g->cells; c > 0; c--) /* back to each voxel's first position */
        start[c] = start[c - 1];
    start[0] = 0;
}

/* The occupied voxels' rows of clouds.CloudIndex.blocks: centre, R_b (>= |p - centre| + r over its points,
 * inflated beyond the rounding of both sides' arithmetic), first position in `order`, count. */
static void voxel_blocks(const VoxelGrid *g, const double *p, const double *r, const double *order,
                         const Py_ssize_t *start, double scale, double *blocks)
{
    Py_ssize_t b = 0;
    for (Py_ssize_t c = 0; c < g->cells; c++) {
        if (start[c + 1] == start[c])
            continue;
        double *blk = blocks + BLOCK_FIELDS * b++, reach = 0.0;
        Py_ssize_t rest = c;
        for (int i = 2; i >= 0; i--) {
            blk[i] = g->lo[i] + ((double)(rest % g->shape[i]) + 0.5) * g->side;
            rest /= g->shape[i];
        }
        for (Py_ssize_t j = start[c]; j < start[c + 1]; j++) {
            Py_ssize_t k = (Py_ssize_t)order[j];
            double d0 = p[3 * k] - blk[0], d1 = p[3 * k + 1] - blk[1], d2 = p[3 * k + 2] - blk[2];
            double e = sqrt(d0 * d0 + d1 * d1 + d2 * d2) + r[k];
            reach = e > reach ? e : reach;
        }
        blk[3] = reach * (1.0 + 1e-12) + 1e-12 * scale;
        blk[4] = (double)start[c];
        blk[5] = (double)(start[c + 1] - start[c]);
    }
}

/* The number of occupied voxels, and the cloud's scale (its largest |coordinate| and radius). */
static Py_ssize_t occupied(const VoxelGrid *g, const Py_ssize_t *start, const double *p, const double *r,
                           Py_ssize_t n, double *scale)
{
    Py_ssize_t b = 0;
    double top = 0.0, r_top = 0.0;
    for (Py_ssize_t c = 0; c < g->cells; c++)
        b += start[c + 1] > start[c];
    for (Py_ssize_t k = 0; k < n; k++) {
        for (int i = 0; i < 3; i++)
            top = fmax(top, fabs(p[3 * k + i]));
        r_top = fmax(r_top, r[k]);
    }
    *scale = top + r_top;
    return b;
}

/* cloud_index(points, radii, per_block) -> (blocks, order): clouds.CloudIndex of finite (P, 3) points
 * (P >= 1) with radii (P,) >= 0, about per_block points per voxel. */
static PyObject *kernel_cloud_index(PyObject *self, PyObject *const *argv, Py_ssize_t argc)
{
    (void)self;
    Py_ssize_t n3, n;
    const double *p, *r;
    long per_block;
    if (argc != 3) {
        PyErr_SetString(PyExc_TypeError, "cloud_index() takes 3 arguments");
        return NULL;
    }
    if ((p = array_data(argv[0], -1, 0, "points", &n3)) == NULL || (r = array_data(argv[1], -1, 0, "radii", &n)) == NULL)
        return NULL;
    if ((per_block = PyLong_AsLong(argv[2])) == -1 && PyErr_Occurred())
        return NULL;
    double c = 0.0;
    for (Py_ssize_t k = 0; k < n3; k++) /* (non-finite: no voxel) */
        c += p[k] * 0.0;
    for (Py_ssize_t k = 0; k < n && n3 == 3 * n; k++)
        c += r[k] < 0.0 ? NAN : r[k] * 0.0;
    if (n < 1 || n3 != 3 * n || per_block < 1 || c != 0.0) {
        PyErr_SetString(PyExc_ValueError, "cloud_index: finite points (P, 3) and radii (P,) >= 0, P >= 1, per_block >= 1");
        return NULL;
    }
    VoxelGrid g;
    voxel_grid(p, n, per_block, &g);
    npy_intp dims_order[1] = {n};
    PyObject *order = PyArray_SimpleNew(1, dims_order, NPY_DOUBLE), *blocks = NULL;
    Py_ssize_t *key = PyMem_RawMalloc(sizeof(Py_ssize_t) * (size_t)n);
    Py_ssize_t *start = PyMem_RawMalloc(sizeof(Py_ssize_t) * (size_t)(g.cells + 1));
    if (order != NULL && key != NULL && start != NULL) {
        double scale, *o = (double *)PyArray_DATA((PyArrayObject *)order);
        voxel_sort(&g, p, n, key, start, o);
        npy_intp dims_blocks[2] = {occupied(&g, start, p, r, n, &scale), BLOCK_FIELDS};
        if ((blocks = PyArray_SimpleNew(2, dims_blocks, NPY_DOUBLE)) != NULL)
            voxel_blocks(&g, p, r, o, start, scale, (double *)PyArray_DATA((PyArrayObject *)blocks));
    } else if (order != NULL) {
        PyErr_NoMemory();
    }
    PyMem_RawFree(key);
    PyMem_RawFree(start);
    if (blocks == NULL) {
        Py_XDECREF(order);
        return NULL;
    }
    return Py_BuildValue("(NN)", blocks, order);
}

static PyMethodDef methods[] = {
    {"plan", (PyCFunction)(void (*)(void))kernel_plan, METH_FASTCALL,
     "A controller's constants for step(), checked and copied once (see _kernel.c)."},
    {"step", (PyCFunction)(void (*)(void))kernel_step, METH_FASTCALL,
     "One control cycle (see controller.py); returns the result vector."},
    {"environment_candidates", (PyCFunction)(void (*)(void))kernel_environment_candidates, METH_FASTCALL,
     "The floor's and the self pairs' candidates at q (tests; see _kernel.c)."},
    {"cloud_index", (PyCFunction)(void (*)(void))kernel_cloud_index, METH_FASTCALL,
     "A cloud's voxels and its points voxel by voxel (clouds.CloudIndex)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_kernel", "Compiled control step of cobot_avoidance.",
                                    -1, methods};

/* LAYOUT: ((name, offset, size), ...) as compiled, checked against layout.py at import. */
static PyObject *layout_tuple(void)
{
    static const struct { const char *name; int off, size; } entries[OUT_NFIELDS] = {OUT_LAYOUT_ENTRIES};
    PyObject *t = PyTuple_New(OUT_NFIELDS);
    if (t == NULL)
        return NULL;
    for (int i = 0; i < OUT_NFIELDS; i++) {
        PyObject *e = Py_BuildValue("(sii)", entries[i].name, entries[i].off, entries[i].size);
        if (e == NULL) {
            Py_DECREF(t);
            return NULL;
        }
        PyTuple_SET_ITEM(t, i, e);
    }
    return t;
}

/* CONSTANTS: ((name, value), ...) as compiled (layout.KERNEL_CONSTANTS), checked at import. */
static PyObject *constants_tuple(void)
{
    static const struct { const char *name; double value; } entries[N_CONSTANTS] = {CONSTANT_ENTRIES};
    PyObject *t = PyTuple_New(N_CONSTANTS);
    if (t == NULL)
        return NULL;
    for (int i = 0; i < N_CONSTANTS; i++) {
        PyObject *e = Py_BuildValue("(sd)", entries[i].name, entries[i].value);
        if (e == NULL) {
            Py_DECREF(t);
            return NULL;
        }
        PyTuple_SET_ITEM(t, i, e);
    }
    return t;
}

/* LAWS: the laws' names by code (layout.KERNEL_LAWS). */
static PyObject *laws_tuple(void)
{
    static const char *names[N_LAWS] = {LAW_ENTRIES};
    PyObject *t = PyTuple_New(N_LAWS);
    if (t == NULL)
        return NULL;
    for (int i = 0; i < N_LAWS; i++) {
        PyObject *e = PyUnicode_FromString(names[i]);
        if (e == NULL) {
            Py_DECREF(t);
            return NULL;
        }
        PyTuple_SET_ITEM(t, i, e);
    }
    return t;
}

PyMODINIT_FUNC PyInit__kernel(void)
{
    import_array();
    PyObject *m = PyModule_Create(&module);
    if (m == NULL)
        return NULL;
    PyObject *layout = layout_tuple();
    if (layout == NULL || PyModule_AddObject(m, "LAYOUT", layout) < 0) {
        Py_XDECREF(layout);
        Py_DECREF(m);
        return NULL;
    }
    PyObject *consts = constants_tuple(), *laws = laws_tuple();
    if (consts == NULL || laws == NULL || PyModule_AddObject(m, "CONSTANTS", consts) < 0) {
        Py_XDECREF(consts);
        Py_XDECREF(laws);
        Py_DECREF(m);
        return NULL;
    }
    if (PyModule_AddObject(m, "LAWS", laws) < 0) {
        Py_DECREF(laws);
        Py_DECREF(m);
        return NULL;
    }
    PyModule_AddIntConstant(m, "NJ_MAX", NJ_MAX);
    PyModule_AddIntConstant(m, "NP_MAX", NP_MAX);
    PyModule_AddIntConstant(m, "NS_MAX", NS_MAX);
    PyModule_AddIntConstant(m, "PRM_SIZE", PRM_SIZE);
    return m;
}
