/* Compiled forward and adjoint sweep of the ride model over a horizon (torsioride_env.control.horizon).

   Optional: without this extension horizon.py runs the same recursion in numpy; both agree to
   rounding (tests).  Pure arithmetic on matrices built by horizon.py: no physics is defined here.

   cost_grad(M, inp, x0, cmd, c0, prm, grad[, Pt, qt]) -> (J, lift_steps)

   M: tuple of float64 buffers (C-contiguous) of the model (horizon.HorizonModel):
       Phi (ns, ns)   one internal step of dt; rows < nm (mechanical) read only columns < nm
       R1  (nb, nm)   bar-rate rows of the step without extra damping: (Rot Phi - Rot) / dt
       GtB (ns, nb)   state response to the bar torques held over the step
       G   (nb, nb)   bar-rate response to bar torque, Rot GtB / dt
       Ctf (4, nm)    tire forces of the mechanical state
       Gl  (ns, 4)    state response to the lift-off forces
       GlR (nb, 4)    bar-rate response to the lift-off forces
       Cw  (3, ns)    ISO-weighted seat accelerations x, y, z
       wts (3,)       their comfort weights
       Rot (nb, nm)   bar rotations (travel penalty)
       PhiT, R1T, GtBT  the transposes of Phi, R1, GtB (C-contiguous: the forward sweep reads columns)
   inp: tuple (gw (T, ns), rw (T, nb), Fw (T, 4)): the terrain's part of each internal step
        (held inputs), of its mean bar rates, of the start-of-step tire forces (with the static load)
   x0 (ns,): state at the horizon start; cmd (H, nl) commanded damping per control step and link;
   c0 (nl,) applied damping at the start; prm = [lag_mean, lag_end, w_travel, r_travel, n_sub,
   want_grad] followed by ct_min (nl,);  grad (H, nl) written (dJ/dcmd) when want_grad.

   Recursion (T = H n_sub internal steps, k = i / n_sub the control step of internal step i):
       a_k      applied damping at the start of control step k (a_0 = c0)
       c_k      = cmd_k + (a_k - cmd_k) lag_mean     (the step's mean applied damping)
       a_{k+1}  = cmd_k + (a_k - cmd_k) lag_end
       D_k      = diag(c_k - ct_min) on both bars of each link (link-major bar order)
       F        = Ctf x_i + Fw_i;  fl = max(-F, 0)     (tire lift-off, eq. 19)
       r        = R1 x_i + rw_i + GlR fl
       s        = (I - G D_k)^-1 r                     (mean bar rates, implicit damper)
       x_{i+1}  = Phi x_i + gw_i + Gl fl + GtB D_k s
   cost, at the control instants i = n_sub (k + 1):
       J = (1/H) sum_k [ sum_a wts_a (Cw_a x)^2 + w_travel sum_b max(0, |Rot_b x| - r_travel)^2 ]
           + (1/H) (x_T' Pt x_T + qt' x_T)         (optional terminal cost, Pt (ns, ns) symmetric, qt (ns,))
   adjoint (lam = dJ/dx_{i+1}), per internal step backwards:
       mu = GtB^T lam,  nu = (I - G^T D_k)^-1 mu = mu + G^T W_k^-T D_k mu,  dJ/dD_k += s nu (elementwise)
       dJ/dx_i = Phi^T lam + R1^T (D_k nu) - Ctf^T diag(F < 0) (Gl^T lam + GlR^T D_k nu)
   and dJ/dcmd through the lag's transpose.  The lift-off switch is differentiated where it is
   smooth (almost everywhere). */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdlib.h>
#include <string.h>
#include <math.h>

#define NB_MAX 16

/* inverse of the n x n matrix A (row-major, destroyed) into B, Gauss-Jordan with partial pivoting */
static int invert(int n, double *A, double *B)
{
    for (int p = 0; p < n; p++)
        for (int q = 0; q < n; q++)
            B[p * n + q] = (p == q) ? 1.0 : 0.0;
    for (int c = 0; c < n; c++) {
        int piv = c;
        double best = fabs(A[c * n + c]);
        for (int p = c + 1; p < n; p++)
            if (fabs(A[p * n + c]) > best) {
                best = fabs(A[p * n + c]);
                piv = p;
            }
        if (best == 0.0)
            return -1;
        if (piv != c)
            for (int q = 0; q < n; q++) {
                double t = A[c * n + q];
                A[c * n + q] = A[piv * n + q];
                A[piv * n + q] = t;
                t = B[c * n + q];
                B[c * n + q] = B[piv * n + q];
                B[piv * n + q] = t;
            }
        double inv = 1.0 / A[c * n + c];
        for (int q = 0; q < n; q++) {
            A[c * n + q] *= inv;
            B[c * n + q] *= inv;
        }
        for (int p = 0; p < n; p++) {
            if (p == c)
                continue;
            double f = A[p * n + c];
            if (f != 0.0)
                for (int q = 0; q < n; q++) {
                    A[p * n + q] -= f * A[c * n + q];
                    B[p * n + q] -= f * B[c * n + q];
                }
        }
    }
    return 0;
}

/* a . b with four partial sums (a fixed order: deterministic) */
static inline double dot(const double *a, const double *b, Py_ssize_t n)
{
    double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
    Py_ssize_t j = 0;
    for (; j + 4 <= n; j += 4) {
        s0 += a[j] * b[j];
        s1 += a[j + 1] * b[j + 1];
        s2 += a[j + 2] * b[j + 2];
        s3 += a[j + 3] * b[j + 3];
    }
    for (; j < n; j++)
        s0 += a[j] * b[j];
    return (s0 + s1) + (s2 + s3);
}

/* y[p0:p1] += sum_{j0 <= j < j1} A[j, p0:p1] v[j] (A row-major with row length ld), four rows of A
   at a time in a fixed order (deterministic) */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__)
/* AVX2 and baseline clones (the same operations per element: identical results without FMA contraction) */
#define CLONES __attribute__((target_clones("avx2", "default")))
#else
#define CLONES
#endif

CLONES static void axpy4(double *restrict y, const double *restrict A, const double *restrict v, Py_ssize_t j0,
                         Py_ssize_t j1, Py_ssize_t p0, Py_ssize_t p1, Py_ssize_t ld)
{
    Py_ssize_t j = j0;
    for (; j + 4 <= j1; j += 4) {
        const double v0 = v[j], v1 = v[j + 1], v2 = v[j + 2], v3 = v[j + 3];
        const double *a0 = A + j * ld, *a1 = a0 + ld, *a2 = a1 + ld, *a3 = a2 + ld;
        for (Py_ssize_t p = p0; p < p1; p++)
            y[p] += ((a0[p] * v0 + a1[p] * v1) + (a2[p] * v2 + a3[p] * v3));
    }
    for (; j < j1; j++) {
        const double vj = v[j];
        const double *a = A + j * ld;
        for (Py_ssize_t p = p0; p < p1; p++)
            y[p] += a[p] * vj;
    }
}

typedef struct {
    Py_buffer b[16];
    int n;
} bufs;

static void release(bufs *B)
{
    for (int i = 0; i < B->n; i++)
        PyBuffer_Release(&B->b[i]);
    B->n = 0;
}

static int get(bufs *B, PyObject *o, Py_ssize_t len, int writable, const char *what)
{
    Py_buffer *v = &B->b[B->n];
    if (PyObject_GetBuffer(o, v, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0)) < 0)
        return -1;
    B->n++;
    if (v->itemsize != 8 || (v->format && strcmp(v->format, "d") != 0)) {
        PyErr_Format(PyExc_TypeError, "%s must be float64", what);
        return -1;
    }
    if (len >= 0 && v->len != len * 8) {
        PyErr_Format(PyExc_ValueError, "%s: expected %zd values, got %zd", what, len, v->len / 8);
        return -1;
    }
    return 0;
}

static PyObject *cost_grad(PyObject *self, PyObject *args)
{
    PyObject *oM, *oI, *ox0, *ocmd, *oc0, *oprm, *ograd, *oPt = NULL, *oqt = NULL;
    if (!PyArg_ParseTuple(args, "O!O!OOOOO|OO", &PyTuple_Type, &oM, &PyTuple_Type, &oI, &ox0, &ocmd, &oc0, &oprm,
                          &ograd, &oPt, &oqt))
        return NULL;
    if (oPt == Py_None)
        oPt = NULL;
    if (PyTuple_GET_SIZE(oM) != 13 || PyTuple_GET_SIZE(oI) != 3) {
        PyErr_SetString(PyExc_ValueError, "model: 13 arrays, inputs: 3 arrays");
        return NULL;
    }
    bufs MB = {.n = 0}, IB = {.n = 0}, VB = {.n = 0};
    PyObject *ret = NULL;
    double *X = NULL, *S = NULL, *Wi = NULL, *gD = NULL, *cm = NULL, *Px = NULL;
    char *lift = NULL;
    /* sizes from x0, G, cmd, R1 */
    if (get(&VB, ox0, -1, 0, "x0") < 0 || get(&VB, ocmd, -1, 0, "cmd") < 0 || get(&VB, oc0, -1, 0, "c0") < 0 ||
        get(&VB, oprm, -1, 0, "prm") < 0)
        goto done;
    const Py_ssize_t ns = VB.b[0].len / 8, nl = VB.b[2].len / 8, nb = 2 * nl;
    if (nb > NB_MAX || nl < 1) {
        PyErr_SetString(PyExc_ValueError, "1 .. 8 links");
        goto done;
    }
    const Py_ssize_t H = VB.b[1].len / 8 / nl;
    if (H < 1 || H * nl * 8 != VB.b[1].len || VB.b[3].len / 8 != 6 + nl) {
        PyErr_SetString(PyExc_ValueError, "cmd must be (H, nl), prm 6 + nl values");
        goto done;
    }
    if (get(&VB, ograd, H * nl, 1, "grad") < 0)
        goto done;
    const double *x0 = VB.b[0].buf, *cmd = VB.b[1].buf, *c0 = VB.b[2].buf, *prm = VB.b[3].buf;
    double *grad = VB.b[4].buf;
    const double lm = prm[0], le = prm[1], wt = prm[2], rt = prm[3];
    const int nsub = (int)prm[4], want = prm[5] != 0.0;
    const double *ctmin = prm + 6;
    if (nsub < 1) {
        PyErr_SetString(PyExc_ValueError, "n_sub >= 1");
        goto done;
    }
    /* model */
    PyObject *o;
    Py_ssize_t nm;
    {
        o = PyTuple_GET_ITEM(oM, 1);
        if (get(&MB, PyTuple_GET_ITEM(oM, 0), ns * ns, 0, "Phi") < 0 || get(&MB, o, -1, 0, "R1") < 0)
            goto done;
        nm = MB.b[1].len / 8 / nb;
        if (nm * nb * 8 != MB.b[1].len || nm > ns) {
            PyErr_SetString(PyExc_ValueError, "R1 must be (nb, nm)");
            goto done;
        }
        if (get(&MB, PyTuple_GET_ITEM(oM, 2), ns * nb, 0, "GtB") < 0 || get(&MB, PyTuple_GET_ITEM(oM, 3), nb * nb, 0, "G") < 0 ||
            get(&MB, PyTuple_GET_ITEM(oM, 4), 4 * nm, 0, "Ctf") < 0 || get(&MB, PyTuple_GET_ITEM(oM, 5), ns * 4, 0, "Gl") < 0 ||
            get(&MB, PyTuple_GET_ITEM(oM, 6), nb * 4, 0, "GlR") < 0 || get(&MB, PyTuple_GET_ITEM(oM, 7), 3 * ns, 0, "Cw") < 0 ||
            get(&MB, PyTuple_GET_ITEM(oM, 8), 3, 0, "wts") < 0 || get(&MB, PyTuple_GET_ITEM(oM, 9), nb * nm, 0, "Rot") < 0 ||
            get(&MB, PyTuple_GET_ITEM(oM, 10), ns * ns, 0, "PhiT") < 0 || get(&MB, PyTuple_GET_ITEM(oM, 11), nm * nb, 0, "R1T") < 0 ||
            get(&MB, PyTuple_GET_ITEM(oM, 12), nb * ns, 0, "GtBT") < 0)
            goto done;
    }
    const double *Phi = MB.b[0].buf, *R1 = MB.b[1].buf, *GtB = MB.b[2].buf, *G = MB.b[3].buf, *Ctf = MB.b[4].buf,
                 *Gl = MB.b[5].buf, *GlR = MB.b[6].buf, *Cw = MB.b[7].buf, *wts = MB.b[8].buf, *Rot = MB.b[9].buf,
                 *PhiT = MB.b[10].buf, *R1T = MB.b[11].buf, *GtBT = MB.b[12].buf;
    const Py_ssize_t T = H * nsub;
    if (get(&IB, PyTuple_GET_ITEM(oI, 0), T * ns, 0, "gw") < 0 || get(&IB, PyTuple_GET_ITEM(oI, 1), T * nb, 0, "rw") < 0 ||
        get(&IB, PyTuple_GET_ITEM(oI, 2), T * 4, 0, "Fw") < 0)
        goto done;
    const double *gw = IB.b[0].buf, *rw = IB.b[1].buf, *Fw = IB.b[2].buf;
    const double *Pt = NULL, *qt = NULL;
    if (oPt) {
        if (!oqt || get(&VB, oPt, ns * ns, 0, "Pt") < 0 || get(&VB, oqt, ns, 0, "qt") < 0) {
            if (!PyErr_Occurred())
                PyErr_SetString(PyExc_ValueError, "Pt needs qt");
            goto done;
        }
        Pt = VB.b[5].buf;
        qt = VB.b[6].buf;
    }

    X = malloc(sizeof(double) * (size_t)((T + 1) * ns));
    S = malloc(sizeof(double) * (size_t)(T * nb));
    Wi = malloc(sizeof(double) * (size_t)(H * nb * nb));
    gD = malloc(sizeof(double) * (size_t)(H * nb));
    cm = malloc(sizeof(double) * (size_t)(H * nl));
    lift = calloc((size_t)T, 4);
    if (!X || !S || !Wi || !gD || !cm || !lift) {
        PyErr_NoMemory();
        goto done;
    }
    /* lag and per-control-step matrices */
    {
        double a[NB_MAX], A[NB_MAX * NB_MAX];
        for (Py_ssize_t l = 0; l < nl; l++)
            a[l] = c0[l];
        for (Py_ssize_t k = 0; k < H; k++) {
            double d[NB_MAX];
            for (Py_ssize_t l = 0; l < nl; l++) {
                const double c = cmd[k * nl + l];
                const double cmean = c + (a[l] - c) * lm;
                a[l] = c + (a[l] - c) * le;
                double dd = cmean - ctmin[l];
                if (dd < 0.0)
                    dd = 0.0;
                cm[k * nl + l] = dd;
                d[2 * l] = d[2 * l + 1] = dd;
            }
            for (Py_ssize_t p = 0; p < nb; p++)
                for (Py_ssize_t q = 0; q < nb; q++)
                    A[p * nb + q] = (p == q ? 1.0 : 0.0) - G[p * nb + q] * d[q];
            if (invert((int)nb, A, Wi + k * nb * nb) < 0)
                goto singular;

        }
    }
    /* forward */
    double J = 0.0;
    long nlift = 0;
    memcpy(X, x0, sizeof(double) * (size_t)ns);
    for (Py_ssize_t i = 0; i < T; i++) {
        const Py_ssize_t k = i / nsub;
        const double *x = X + i * ns;
        double *y = X + (i + 1) * ns;
        double r[NB_MAX], s[NB_MAX], fl[4];
        int any = 0;
        for (int t = 0; t < 4; t++) {
            const double F = dot(Ctf + t * nm, x, nm) + Fw[i * 4 + t];
            fl[t] = F < 0.0 ? -F : 0.0;
            if (F < 0.0) {
                lift[i * 4 + t] = 1;
                any = 1;
            }
        }
        nlift += any;
        /* y = Phi x + gw by columns of Phi (rows of Phi^T): independent outputs, vectorisable;
           the mechanical rows have zeros in the filter columns, which are skipped */
        memcpy(y, gw + i * ns, sizeof(double) * (size_t)ns);
        axpy4(y, PhiT, x, 0, nm, 0, ns, ns);
        axpy4(y, PhiT, x, nm, ns, nm, ns, ns);
        for (Py_ssize_t b = 0; b < nb; b++)
            r[b] = rw[i * nb + b];
        for (Py_ssize_t j = 0; j < nm; j++) {
            const double xj = x[j];
            const double *col = R1T + j * nb;
            for (Py_ssize_t b = 0; b < nb; b++)
                r[b] += col[b] * xj;
        }
        if (any) {
            for (Py_ssize_t p = 0; p < ns; p++)
                y[p] += Gl[p * 4] * fl[0] + Gl[p * 4 + 1] * fl[1] + Gl[p * 4 + 2] * fl[2] + Gl[p * 4 + 3] * fl[3];
            for (Py_ssize_t b = 0; b < nb; b++)
                r[b] += GlR[b * 4] * fl[0] + GlR[b * 4 + 1] * fl[1] + GlR[b * 4 + 2] * fl[2] + GlR[b * 4 + 3] * fl[3];
        }
        const double *W = Wi + k * nb * nb;
        double tau[NB_MAX];
        for (Py_ssize_t b = 0; b < nb; b++) {
            s[b] = dot(W + b * nb, r, nb);
            tau[b] = cm[k * nl + b / 2] * s[b];
        }
        memcpy(S + i * nb, s, sizeof(double) * (size_t)nb);
        for (Py_ssize_t b = 0; b < nb; b++) {
            const double tb = tau[b];
            const double *col = GtBT + b * ns;
            for (Py_ssize_t p = 0; p < ns; p++)
                y[p] += col[p] * tb;
        }
        if ((i + 1) % nsub == 0) {
            for (int ax = 0; ax < 3; ax++) {
                const double aw = dot(Cw + ax * ns, y, ns);
                J += wts[ax] * aw * aw;
            }
            if (wt > 0.0)
                for (Py_ssize_t b = 0; b < nb; b++) {
                    const double e = fabs(dot(Rot + b * nm, y, nm)) - rt;
                    if (e > 0.0)
                        J += wt * e * e;
                }
        }
    }
    if (Pt) { /* Px = Pt x_T (terminal cost) */
        Px = malloc(sizeof(double) * (size_t)ns);
        if (!Px) {
            PyErr_NoMemory();
            goto done;
        }
        const double *xT = X + T * ns;
        double v = 0.0;
        for (Py_ssize_t p = 0; p < ns; p++) {
            Px[p] = dot(Pt + p * ns, xT, ns);
            v += xT[p] * (Px[p] + qt[p]);
        }
        J += v;
    }
    if (!isfinite(J)) {
        PyErr_SetString(PyExc_FloatingPointError, "horizon: non-finite state");
        goto done;
    }
    J /= (double)H;
    if (want) {
        double *lam = malloc(sizeof(double) * (size_t)(2 * ns));
        if (!lam) {
            PyErr_NoMemory();
            goto done;
        }
        double *ln = lam + ns;
        memset(lam, 0, sizeof(double) * (size_t)ns);
        if (Px) /* d(x' Pt x + qt' x)/dx / H, Pt symmetric */
            for (Py_ssize_t p = 0; p < ns; p++)
                lam[p] = (2.0 * Px[p] + qt[p]) / (double)H;
        memset(gD, 0, sizeof(double) * (size_t)(H * nb));
        const double sc = 2.0 / (double)H;
        for (Py_ssize_t i = T - 1; i >= 0; i--) {
            const Py_ssize_t k = i / nsub;
            if ((i + 1) % nsub == 0) {
                const double *y = X + (i + 1) * ns;
                for (int ax = 0; ax < 3; ax++) {
                    const double f = sc * wts[ax] * dot(Cw + ax * ns, y, ns);
                    if (f != 0.0)
                        for (Py_ssize_t p = 0; p < ns; p++)
                            lam[p] += f * Cw[ax * ns + p];
                }
                if (wt > 0.0)
                    for (Py_ssize_t b = 0; b < nb; b++) {
                        const double v = dot(Rot + b * nm, y, nm);
                        const double e = fabs(v) - rt;
                        if (e > 0.0) {
                            const double f = sc * wt * e * (v > 0.0 ? 1.0 : -1.0);
                            for (Py_ssize_t p = 0; p < nm; p++)
                                lam[p] += f * Rot[b * nm + p];
                        }
                    }
            }
            double mu[NB_MAX], nu[NB_MAX], dn[NB_MAX];
            for (Py_ssize_t b = 0; b < nb; b++)
                mu[b] = 0.0;
            for (Py_ssize_t p = 0; p < ns; p++) {
                const double lp = lam[p];
                const double *row = GtB + p * nb;
                for (Py_ssize_t b = 0; b < nb; b++)
                    mu[b] += row[b] * lp;
            }
            /* nu = (I - G^T D)^-1 mu = mu + G^T W^-T D mu  (push-through: (I - D G)^-1 = I + D W^-1 G) */
            const double *W = Wi + k * nb * nb;
            double t1[NB_MAX], t2[NB_MAX];
            for (Py_ssize_t b = 0; b < nb; b++) {
                t1[b] = cm[k * nl + b / 2] * mu[b];
                t2[b] = 0.0;
            }
            for (Py_ssize_t p = 0; p < nb; p++)
                for (Py_ssize_t b = 0; b < nb; b++)
                    t2[b] += W[p * nb + b] * t1[p];
            for (Py_ssize_t b = 0; b < nb; b++) {
                double v = mu[b];
                for (Py_ssize_t p = 0; p < nb; p++)
                    v += G[p * nb + b] * t2[p];
                nu[b] = v;
                gD[k * nb + b] += S[i * nb + b] * nu[b];
                dn[b] = cm[k * nl + b / 2] * nu[b];
            }
            /* ln = Phi^T lam: mechanical columns get every row, filter columns the filter rows only */
            for (Py_ssize_t q = 0; q < ns; q++)
                ln[q] = 0.0;
            axpy4(ln, Phi, lam, 0, nm, 0, nm, ns);
            axpy4(ln, Phi, lam, nm, ns, 0, ns, ns);
            for (Py_ssize_t b = 0; b < nb; b++) {
                const double db = dn[b];
                for (Py_ssize_t q = 0; q < nm; q++)
                    ln[q] += R1[b * nm + q] * db;
            }
            const char *lf = lift + i * 4;
            if (lf[0] | lf[1] | lf[2] | lf[3]) {
                for (int t = 0; t < 4; t++) {
                    if (!lf[t])
                        continue;
                    double qv = 0.0;
                    for (Py_ssize_t p = 0; p < ns; p++)
                        qv += Gl[p * 4 + t] * lam[p];
                    for (Py_ssize_t b = 0; b < nb; b++)
                        qv += GlR[b * 4 + t] * dn[b];
                    for (Py_ssize_t q = 0; q < nm; q++)
                        ln[q] -= Ctf[t * nm + q] * qv;
                }
            }
            memcpy(lam, ln, sizeof(double) * (size_t)ns);
        }
        free(lam);
        /* dJ/d(applied per link), then the lag's transpose */
        double p[NB_MAX];
        for (Py_ssize_t l = 0; l < nl; l++)
            p[l] = 0.0;
        for (Py_ssize_t k = H - 1; k >= 0; k--)
            for (Py_ssize_t l = 0; l < nl; l++) {
                const double g = gD[k * nb + 2 * l] + gD[k * nb + 2 * l + 1];
                grad[k * nl + l] = (1.0 - lm) * g + (1.0 - le) * p[l];
                p[l] = lm * g + le * p[l];
            }
    }
    ret = Py_BuildValue("dl", J, nlift);
    goto done;
singular:
    PyErr_SetString(PyExc_FloatingPointError, "horizon: singular damper matrix");
done:
    free(Px);
    free(X);
    free(S);
    free(Wi);
    free(gD);
    free(cm);
    free(lift);
    release(&MB);
    release(&IB);
    release(&VB);
    return ret;
}

static PyMethodDef methods[] = {
    {"cost_grad", cost_grad, METH_VARARGS, "cost_grad(M, inputs, x0, cmd, c0, prm, grad) -> (J, lift_steps)"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_horizon",
                                    "Forward and adjoint sweep of the ride model over a horizon (horizon.py).", -1,
                                    methods};

PyMODINIT_FUNC PyInit__horizon(void) { return PyModule_Create(&module); }
