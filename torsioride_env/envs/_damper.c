/* The implicit damper solve of one control step, per vehicle (row), in C; and the sparse part of
   the fused product (filter_add, below).

   Optional compiled kernel of torsioride_env.envs.core (RideCore._advance_fused); when it is not
   built, core.py does the same arithmetic with numpy (LAPACK inverses for small batches, an LU
   vectorised over the batch for large ones).  Pure arithmetic: no physics is defined here.

   For every row i (a vehicle) and every internal step j = 0 .. g-1 of the control period:

       A_i   = I + Gneg diag(dC_i)                   (nb x nb; Gneg = -G, G the bar-rate response
                                                      to bar torque over one internal step, s/(N m s))
       r_ij  = r[i, nb j : nb (j+1)] + [tau_i0 .. tau_i(j-1)] Hc_j      (rad/s; r: the tau-free
                                                      part, from the fused product)
       s_ij  = A_i^-1 r_ij                            mean bar rates of internal step j (rad/s)
       tau_ij = dC_i * s_ij                           extra damper torques (N m)
       power_i = (1/g) sum_j sum_b cbars_ib s_ijb^2   mean dissipated power (W)

   A_i is factored once per row by an LU without pivoting; that is safe: A = I + B D with
   B = -G symmetric positive semi-definite and D = diag(dC) >= 0 has leading principal minors
   det(I + B_k D_k) >= 1 (see RideCore._implicit_inverse).  The operation order is that of
   the numpy LU (core._BatchLU), so both agree to rounding.

   Arguments (all float64 arrays with contiguous rows, any row stride; shapes checked):
       r      (R, g nb)     tau-free parts r_ij, i.e. Y[:, col0 : col0 + g nb] (read)
       H      (sum_j j nb, nb)  Hc_1 .. Hc_(g-1) stacked (read; ignored if g = 1)
       Gneg   (nb, nb)      (read)
       dC     (R, nb)       commanded damping above the shared matrices' Ct_min, >= 0 (read)
       cbars  (R, nb)       total damping per bar, for the power (read)
       taus   (R, g nb)     out: tau_ij
       power  (R,)          out: power_i (any stride)
       g      int           internal steps per control period
*/
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <string.h>

#define NB_MAX 16

typedef struct {
    Py_buffer b;
    const double *p;
    Py_ssize_t rows, cols, ld; /* ld: row stride in doubles */
} mat;

/* RB rows at a time, the row index innermost (independent rows: the compiler vectorises and
   overlaps them); nb a compile-time constant at the call sites (fully unrolled loops). */
#define RB 4
#define FB 8 /* rows at a time in filter_add */

static inline __attribute__((always_inline)) void block(const int nb, const int g, const double *const *yr,
                                                        const double *const *d, const double *const *c,
                                                        double *const *t, double *pw, const double *H,
                                                        const double *Gneg, const double inv_g)
{
    double A[NB_MAX * NB_MAX][RB], ipiv[NB_MAX][RB], s[NB_MAX][RB], ss[NB_MAX][RB];
    for (int p = 0; p < nb; p++)
        for (int q = 0; q < nb; q++)
            for (int r = 0; r < RB; r++)
                A[p * nb + q][r] = Gneg[p * nb + q] * d[r][q] + (p == q ? 1.0 : 0.0);
    for (int k = 0; k < nb - 1; k++) /* LU, no pivoting: unit L below, U on and above */
        for (int p = k + 1; p < nb; p++) {
            double l[RB];
            for (int r = 0; r < RB; r++)
                l[r] = A[p * nb + k][r] / A[k * nb + k][r];
            for (int q = k + 1; q < nb; q++)
                for (int r = 0; r < RB; r++)
                    A[p * nb + q][r] -= l[r] * A[k * nb + q][r];
            for (int r = 0; r < RB; r++)
                A[p * nb + k][r] = l[r];
        }
    for (int k = 0; k < nb; k++)
        for (int r = 0; r < RB; r++)
            ipiv[k][r] = 1.0 / A[k * nb + k][r];
    const double *Hj = H;
    for (int j = 0; j < g; j++) {
        for (int q = 0; q < nb; q++)
            for (int r = 0; r < RB; r++)
                s[q][r] = yr[r][nb * j + q];
        if (j) { /* corrections of the earlier internal steps' torques */
            const int m = j * nb;
            for (int q = 0; q < nb; q++) {
                double acc[RB] = {0.0};
                for (int p = 0; p < m; p++)
                    for (int r = 0; r < RB; r++)
                        acc[r] += t[r][p] * Hj[p * nb + q];
                for (int r = 0; r < RB; r++)
                    s[q][r] += acc[r];
            }
            Hj += (Py_ssize_t)m * nb;
        }
        for (int k = 0; k < nb - 1; k++) /* forward: L y = r */
            for (int p = k + 1; p < nb; p++)
                for (int r = 0; r < RB; r++)
                    s[p][r] -= A[p * nb + k][r] * s[k][r];
        for (int k = nb - 1; k >= 0; k--) { /* backward: U s = y */
            for (int r = 0; r < RB; r++)
                s[k][r] *= ipiv[k][r];
            for (int p = 0; p < k; p++)
                for (int r = 0; r < RB; r++)
                    s[p][r] -= A[p * nb + k][r] * s[k][r];
        }
        for (int q = 0; q < nb; q++)
            for (int r = 0; r < RB; r++) {
                t[r][j * nb + q] = d[r][q] * s[q][r];
                const double s2 = s[q][r] * s[q][r];
                ss[q][r] = j ? ss[q][r] + s2 : s2;
            }
    }
    for (int r = 0; r < RB; r++) {
        double acc = 0.0;
        for (int q = 0; q < nb; q++)
            acc += ss[q][r] * c[r][q];
        pw[r] = acc * inv_g;
    }
}


static void rows_kernel(const mat *Y, const double *H, const double *Gneg, const mat *dC, const mat *cb,
                        const mat *tau, double *power, Py_ssize_t pstride, int nb, int g)
{
    const double inv_g = 1.0 / (double)g;
    const Py_ssize_t R = Y->rows;
    for (Py_ssize_t i0 = 0; i0 < R; i0 += RB) {
        const double *yr[RB], *d[RB], *c[RB];
        double *t[RB], pw[RB];
        int n = 0;
        for (int r = 0; r < RB; r++) {
            Py_ssize_t i = i0 + r < R ? i0 + r : R - 1; /* the last block repeats its last row */
            n += i0 + r < R;
            yr[r] = Y->p + i * Y->ld;
            d[r] = dC->p + i * dC->ld;
            c[r] = cb->p + i * cb->ld;
            t[r] = (double *)tau->p + i * tau->ld; /* a repeated row writes the same values */
        }
        if (nb == 8 && g == 2)
            block(8, 2, yr, d, c, t, pw, H, Gneg, inv_g);
        else if (nb == 4 && g == 2)
            block(4, 2, yr, d, c, t, pw, H, Gneg, inv_g);
        else
            block(nb, g, yr, d, c, t, pw, H, Gneg, inv_g);
        for (int r = 0; r < n; r++)
            power[(i0 + r) * pstride] = pw[r];
    }
}

/* a float64 array of 1 or 2 dimensions whose rows are contiguous (any row stride) */
static int get_mat(PyObject *o, mat *m, int writable, const char *name)
{
    int flags = PyBUF_STRIDES | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(o, &m->b, flags) < 0)
        return 0;
    Py_buffer *b = &m->b;
    const char *f = b->format ? b->format : "B";
    if (*f == '<' || *f == '=' || *f == '@')
        f++;
    if (strcmp(f, "d") != 0 || b->itemsize != (Py_ssize_t)sizeof(double) || b->ndim < 1 || b->ndim > 2
        || b->strides[b->ndim - 1] != (Py_ssize_t)sizeof(double)
        || (b->ndim == 2 && b->strides[0] % (Py_ssize_t)sizeof(double) != 0)) {
        PyErr_Format(PyExc_TypeError, "_damper.solve: %s must be a float64 array of 1 or 2 dimensions with "
                     "contiguous rows", name);
        PyBuffer_Release(b);
        b->obj = NULL;
        return 0;
    }
    m->p = (const double *)b->buf;
    m->rows = b->ndim == 2 ? b->shape[0] : 1;
    m->cols = b->shape[b->ndim - 1];
    m->ld = b->ndim == 2 ? b->strides[0] / (Py_ssize_t)sizeof(double) : m->cols;
    return 1;
}

static void release(mat *m)
{
    if (m->b.obj != NULL)
        PyBuffer_Release(&m->b);
    m->b.obj = NULL;
}

static PyObject *solve(PyObject *self, PyObject *args)
{
    PyObject *oY, *oH, *oG, *od, *oc, *ot, *op;
    int g;
    if (!PyArg_ParseTuple(args, "OOOOOOOi", &oY, &oH, &oG, &od, &oc, &ot, &op, &g))
        return NULL;
    mat Y = {0}, H = {0}, G = {0}, d = {0}, c = {0}, t = {0}, pw = {0};
    PyObject *res = NULL;
    if (!get_mat(oY, &Y, 0, "r") || !get_mat(oH, &H, 0, "H") || !get_mat(oG, &G, 0, "Gneg")
        || !get_mat(od, &d, 0, "dC") || !get_mat(oc, &c, 0, "cbars") || !get_mat(ot, &t, 1, "taus")
        || !get_mat(op, &pw, 1, "power"))
        goto done;
    const int nb = (int)G.cols;
    const Py_ssize_t R = Y.rows;
    Py_ssize_t nh = 0;
    for (int j = 1; j < g; j++)
        nh += (Py_ssize_t)j * nb;
    int ok = nb >= 1 && nb <= NB_MAX && g >= 1 && G.rows == nb && G.ld == nb && Y.cols == (Py_ssize_t)g * nb
             && d.rows == R && d.cols == nb && c.rows == R && c.cols == nb && t.rows == R
             && t.cols == (Py_ssize_t)g * nb && (g == 1 || (H.cols == nb && H.rows == nh && H.ld == nb))
             && pw.b.ndim == 1 && pw.cols == R;
    if (!ok) {
        PyErr_Format(PyExc_ValueError, "_damper.solve: inconsistent shapes (rows %zd, nb %d, g %d)", R, nb, g);
        goto done;
    }
    const Py_ssize_t pstride = pw.b.strides[0] / (Py_ssize_t)sizeof(double);
    Py_BEGIN_ALLOW_THREADS
    rows_kernel(&Y, H.p, G.p, &d, &c, &t, (double *)pw.p, pstride, nb, g);
    Py_END_ALLOW_THREADS
    Py_INCREF(Py_None);
    res = Py_None;
done:
    release(&Y); release(&H); release(&G); release(&d); release(&c); release(&t); release(&pw);
    return res;
}


/* filter_add(Zf, Y, cols, ptr, rows, vals): Y[i, cols[c]] += sum_{k in ptr[c]..ptr[c+1]} Zf[i, rows[k]] vals[k]
   for every row i: the sparse part of the fused product (the ISO filter states feed only the
   filter states and the filter outputs, block-diagonally).  Zf (R, nf) and Y (R, ncol) float64 with
   contiguous rows; cols, ptr, rows int64; vals float64. */
static int get_idx(PyObject *o, Py_buffer *b, const char *name)
{
    if (PyObject_GetBuffer(o, b, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0)
        return 0;
    const char *f = b->format ? b->format : "B";
    if (*f == '<' || *f == '=' || *f == '@')
        f++;
    if (b->itemsize != 8 || !(strcmp(f, "q") == 0 || strcmp(f, "l") == 0) || b->ndim != 1) {
        PyErr_Format(PyExc_TypeError, "_damper.filter_add: %s must be a 1-d int64 array", name);
        PyBuffer_Release(b);
        b->obj = NULL;
        return 0;
    }
    return 1;
}

static PyObject *filter_add(PyObject *self, PyObject *args)
{
    PyObject *oZ, *oY, *oc, *op, *orow, *ov;
    if (!PyArg_ParseTuple(args, "OOOOOO", &oZ, &oY, &oc, &op, &orow, &ov))
        return NULL;
    mat Z = {0}, Y = {0}, V = {0};
    Py_buffer cb = {0}, pb = {0}, rb = {0};
    PyObject *res = NULL;
    if (!get_mat(oZ, &Z, 0, "Zf") || !get_mat(oY, &Y, 1, "Y") || !get_mat(ov, &V, 0, "vals")
        || !get_idx(oc, &cb, "cols") || !get_idx(op, &pb, "ptr") || !get_idx(orow, &rb, "rows"))
        goto done;
    const long long *cols = (const long long *)cb.buf, *ptr = (const long long *)pb.buf,
                    *rows = (const long long *)rb.buf;
    const Py_ssize_t nc = cb.shape[0], nnz = rb.shape[0];
    int ok = Y.rows == Z.rows && pb.shape[0] == nc + 1 && V.b.ndim == 1 && V.cols == nnz && ptr[0] == 0
             && ptr[nc] == nnz;
    for (Py_ssize_t c = 0; ok && c < nc; c++)
        ok = cols[c] >= 0 && cols[c] < Y.cols && ptr[c + 1] >= ptr[c];
    for (Py_ssize_t k = 0; ok && k < nnz; k++)
        ok = rows[k] >= 0 && rows[k] < Z.cols;
    if (!ok) {
        PyErr_SetString(PyExc_ValueError, "_damper.filter_add: inconsistent shapes or indices");
        goto done;
    }
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i0 = 0; i0 < Y.rows; i0 += FB) { /* FB rows at a time (independent sums) */
        const double *z[FB];
        double *y[FB];
        int n = 0;
        for (int r = 0; r < FB; r++) {
            const Py_ssize_t i = i0 + r < Y.rows ? i0 + r : Y.rows - 1;
            n += i0 + r < Y.rows;
            z[r] = Z.p + i * Z.ld;
            y[r] = (double *)Y.p + i * Y.ld;
        }
        for (Py_ssize_t c = 0; c < nc; c++) {
            double acc[FB] = {0.0};
            for (long long k = ptr[c]; k < ptr[c + 1]; k++) {
                const double v = V.p[k];
                const long long j = rows[k];
                for (int r = 0; r < FB; r++)
                    acc[r] += z[r][j] * v;
            }
            for (int r = 0; r < n; r++) /* (a repeated last row is not added twice) */
                y[r][cols[c]] += acc[r];
        }
    }
    Py_END_ALLOW_THREADS
    Py_INCREF(Py_None);
    res = Py_None;
done:
    release(&Z); release(&Y); release(&V);
    if (cb.obj) PyBuffer_Release(&cb);
    if (pb.obj) PyBuffer_Release(&pb);
    if (rb.obj) PyBuffer_Release(&rb);
    return res;
}

static PyMethodDef methods[] = {
    {"solve", solve, METH_VARARGS,
     "solve(r, H, Gneg, dC, cbars, taus, power, g): the implicit damper solve of one control "
     "step for every row (see the C source's header); writes taus and power in place."},
    {"filter_add", filter_add, METH_VARARGS,
     "filter_add(Zf, Y, cols, ptr, rows, vals): Y[:, cols[c]] += Zf[:, rows[ptr[c]:ptr[c+1]]] @ "
     "vals[ptr[c]:ptr[c+1]] for every c, in place (the sparse part of the fused product)."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_damper",
                                    "Compiled per-vehicle damper solve of torsioride_env.envs.core.", -1,
                                    methods};

PyMODINIT_FUNC PyInit__damper(void) { return PyModule_Create(&module); }
