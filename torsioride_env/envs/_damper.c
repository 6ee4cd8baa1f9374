/* Compiled kernels of the batched ride step (torsioride_env.envs.core, RideCore._advance_fused).

   Optional: when this extension is not built, core.py does the same arithmetic with numpy (LAPACK
   inverses or an LU vectorised over the batch, tire lift-off redone step by step); both agree
   to rounding (tests).  Pure arithmetic on matrices built by core.py: no physics is defined here.

   solve(Y, r0, f0, Ht, Hl, Ft, Fl, CL, Gneg, dC, cbars, taus, fls, power, lift, g) -> rows lifted
   For every row i (a vehicle) and internal step j = 0 .. g-1 of the control period, in order:

       F_ij   = Y[i, f0 + 4j : +4] + [tau_i0 .. tau_i(j-1)] Ft_j + [fl_i0 .. fl_i(j-1)] Fl_j
                                   total vertical tire forces at the start of step j (N)
       fl_ij  = max(0, -F_ij)      the lift-off correction (eq. 19: a tire cannot pull), N
       r_ij   = Y[i, r0 + nb j : +nb] + [tau_i0 .. tau_i(j-1)] Ht_j + [fl_i0 .. fl_ij] Hl_j  (rad/s)
       A_i    = I + Gneg diag(dC_i) (nb x nb; Gneg = -G, G the bar-rate response to bar torque)
       s_ij   = A_i^-1 r_ij        mean bar rates of internal step j (rad/s)
       tau_ij = dC_i * s_ij        extra damper torques (N m)
       power_i = (1/g) sum_j sum_b cbars_ib s_ijb^2     mean dissipated power (W)
       lift_i = 1 if any fl_ij > 0 else 0;  and then, for the rows with lift-off only,
       Y[i, :] += [fl_i0 .. fl_i(g-1)] CL    (the lift-off forces' share of the state and outputs)

   A_i is factored once per row by an LU without pivoting; that is safe: A = I + B D with
   B = -G symmetric positive semi-definite and D = diag(dC) >= 0 has leading principal minors
   det(I + B_k D_k) >= 1 (see RideCore._implicit_inverse).

   Arguments: float64 arrays whose rows are contiguous (any row stride), shapes checked:
       Y (R, ncol) read (and updated for rows with lift-off); CL (4 g, ncol); Ht (sum_j j nb, nb), Hl (sum_j (j+1) 4, nb), Ft (sum_j j nb, 4),
       Fl (sum_j 4 j, 4) the stacked correction matrices (j = 1 .. g-1 for Ht, Ft, Fl; 0 .. g-1
       for Hl); Gneg (nb, nb); dC, cbars (R, nb) read; taus (R, g nb), fls (R, 4 g), power (R,),
       lift (R,) written.

   End stops (optional trailing arguments s0, HS, LS, stopK, on, hits; envs/stops.py): before the
   solve of internal step j,
       S_ij   = Y[i, s0 + nb j : +nb] + [tau_i0 .. tau_i(j-1)] HS_j + [fl_i0 .. fl_i(j-1)] LS_j
                                   the stop coordinates (rad: predicted mid-step bar rotation)
       ts_ij  = k (S_ij - clip(S_ij, -c, c))   stop torques (stopK = [c (nb), k (nb)]), N m
       r_ij  += G ts_ij;  s_ij = A_i^-1 r_ij;  tau_ij = dC_i * s_ij + ts_ij
   and per row and bar after the step: hits_ib += 1 if the bar's stop engaged (ts != 0 in some
   internal step) in this control step and on_ib is 0;  on_ib = 1.0 where engaged, else 0.0.
   HS (sum_j j nb, nb), LS (sum_j 4 j, nb) stacked like Ht and Fl; on, hits (R, nb) updated.

   gemm_acc, post, act, sense: see below.
*/
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <string.h>
#include <math.h>
#include <limits.h>

#define NB_MAX 16
#define G_MAX 64
/* RB rows at a time, the row index innermost (independent rows: the compiler vectorises and
   overlaps them); nb and g compile-time constants at the main call sites (unrolled loops). */
#define RB 4

typedef struct {
    const double *Y, *Ht, *Hl, *Ft, *Fl, *Gneg, *CL;
    Py_ssize_t r0, f0, ncol;
    double inv_g;
    /* end stops (NULL HS: none; see "End stops" below): S_j columns from s0, their corrections,
       clearance (nb) then stiffness (nb) */
    const double *HS, *LS, *stopK;
    Py_ssize_t s0;
    int stop;
} consts;

static inline __attribute__((always_inline)) int block(const int nb, const int g, const consts *K,
                                                       const double *const *y, const double *const *d,
                                                       const double *const *c, double *const *t,
                                                       double *const *fl, double *pw, double *lf,
                                                       double eng[NB_MAX][RB])
{
    double A[NB_MAX * NB_MAX][RB], ipiv[NB_MAX][RB], s[NB_MAX][RB], ss[NB_MAX][RB], F[4][RB];
    double ts[NB_MAX][RB]; /* end-stop torques of the internal step */
    const double *HS = K->HS, *LS = K->LS;
    int lifted[RB] = {0};
    const double *Gneg = K->Gneg;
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
    const double *Ht = K->Ht, *Hl = K->Hl, *Ft = K->Ft, *Fl = K->Fl;
    for (int j = 0; j < g; j++) {
        const int mt = j * nb, ml = 4 * j;
        /* tire forces at the start of step j and the lift-off correction */
        for (int q = 0; q < 4; q++) {
            double acc[RB];
            for (int r = 0; r < RB; r++)
                acc[r] = y[r][K->f0 + 4 * j + q];
            for (int p = 0; p < mt; p++)
                for (int r = 0; r < RB; r++)
                    acc[r] += t[r][p] * Ft[p * 4 + q];
            for (int p = 0; p < ml; p++)
                for (int r = 0; r < RB; r++)
                    acc[r] += fl[r][p] * Fl[p * 4 + q];
            for (int r = 0; r < RB; r++)
                F[q][r] = acc[r];
        }
        Ft += (Py_ssize_t)mt * 4;
        Fl += (Py_ssize_t)ml * 4;
        for (int q = 0; q < 4; q++)
            for (int r = 0; r < RB; r++) {
                const double v = F[q][r] < 0.0 ? -F[q][r] : 0.0;
                fl[r][ml + q] = v;
                lifted[r] |= v > 0.0;
            }
        /* right-hand sides of the implicit damper equations */
        for (int q = 0; q < nb; q++) {
            double acc[RB];
            for (int r = 0; r < RB; r++)
                acc[r] = y[r][K->r0 + nb * j + q];
            for (int p = 0; p < mt; p++)
                for (int r = 0; r < RB; r++)
                    acc[r] += t[r][p] * Ht[p * nb + q];
            for (int p = 0; p < ml + 4; p++)
                for (int r = 0; r < RB; r++)
                    acc[r] += fl[r][p] * Hl[p * nb + q];
            for (int r = 0; r < RB; r++)
                s[q][r] = acc[r];
        }
        Ht += (Py_ssize_t)mt * nb;
        Hl += (Py_ssize_t)(ml + 4) * nb;
        if (K->stop) { /* --- end stops: S_j = Y[s0 + nb j] + taus_<j HS_j + fl_<j LS_j (rad) */
            const double *clr = K->stopK, *kst = K->stopK + nb;
            int any = 0;
            for (int q = 0; q < nb; q++) {
                double acc[RB];
                for (int r = 0; r < RB; r++)
                    acc[r] = y[r][K->s0 + nb * j + q];
                for (int p = 0; p < mt; p++)
                    for (int r = 0; r < RB; r++)
                        acc[r] += t[r][p] * HS[p * nb + q];
                for (int p = 0; p < ml; p++)
                    for (int r = 0; r < RB; r++)
                        acc[r] += fl[r][p] * LS[p * nb + q];
                for (int r = 0; r < RB; r++) { /* tau_stop = k (S - clip(S, -c, c)), branch-free */
                    const double v = acc[r], c = clr[q];
                    const double lo = v < -c ? -c : v;
                    const double e = v - (lo > c ? c : lo);
                    ts[q][r] = e * kst[q];
                    const double on = e != 0.0 ? 1.0 : 0.0;
                    eng[q][r] = eng[q][r] > on ? eng[q][r] : on;
                    any |= e != 0.0;
                }
            }
            HS += (Py_ssize_t)mt * nb;
            LS += (Py_ssize_t)ml * nb;
            /* the damper solve sees them: r += G tau_stop = -Gneg tau_stop (skipped, one test per
               row block, while no stop is engaged: adding zeros would change nothing) */
            if (any)
                for (int q = 0; q < nb; q++)
                    for (int p = 0; p < nb; p++)
                        for (int r = 0; r < RB; r++)
                            s[q][r] -= Gneg[q * nb + p] * ts[p][r];
        } /* --- */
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
                t[r][mt + q] = d[r][q] * s[q][r] + (K->stop ? ts[q][r] : 0.0);
                const double s2 = s[q][r] * s[q][r];
                ss[q][r] = j ? ss[q][r] + s2 : s2;
            }
    }
    for (int r = 0; r < RB; r++) {
        double acc = 0.0;
        for (int q = 0; q < nb; q++)
            acc += ss[q][r] * c[r][q];
        pw[r] = acc * K->inv_g;
        lf[r] = lifted[r] ? 1.0 : 0.0;
    }
    return 0;
}

typedef struct {
    Py_buffer b;
    const double *p;
    Py_ssize_t rows, cols, ld; /* ld: row stride in doubles */
} mat;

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
        || (b->shape[b->ndim - 1] > 1 && b->strides[b->ndim - 1] != (Py_ssize_t)sizeof(double))
        || (b->ndim == 2 && b->strides[0] % (Py_ssize_t)sizeof(double) != 0)) {
        PyErr_Format(PyExc_TypeError, "_damper: %s must be a float64 array of 1 or 2 dimensions with "
                     "contiguous rows", name);
        PyBuffer_Release(b);
        b->obj = NULL;
        return 0;
    }
    m->p = (const double *)b->buf;
    m->rows = b->ndim == 2 ? b->shape[0] : 1;
    m->cols = b->shape[b->ndim - 1];
    /* (the row stride of a single row is arbitrary in numpy: take the row length) */
    m->ld = b->ndim == 2 && m->rows > 1 ? b->strides[0] / (Py_ssize_t)sizeof(double) : m->cols;
    return 1;
}

static void release(mat *m)
{
    if (m->b.obj != NULL)
        PyBuffer_Release(&m->b);
    m->b.obj = NULL;
}

static Py_ssize_t rows_kernel(const consts *K, const mat *Y, const mat *dC, const mat *cb, const mat *tau,
                              const mat *fls, double *power, Py_ssize_t ps, double *lift, Py_ssize_t ls,
                              int nb, int g, const mat *on, const mat *hits)
{
    const Py_ssize_t R = Y->rows;
    Py_ssize_t n_lift = 0;
    for (Py_ssize_t i0 = 0; i0 < R; i0 += RB) {
        const double *y[RB], *d[RB], *c[RB];
        double *t[RB], *fl[RB], pw[RB], lf[RB], eng[NB_MAX][RB];
        for (int q = 0; q < nb; q++)
            for (int r = 0; r < RB; r++)
                eng[q][r] = 0.0;
        int n = 0;
        for (int r = 0; r < RB; r++) {
            const Py_ssize_t i = i0 + r < R ? i0 + r : R - 1; /* the last block repeats its last row, */
            n += i0 + r < R;                                  /* which writes the same values */
            y[r] = Y->p + i * Y->ld;
            d[r] = dC->p + i * dC->ld;
            c[r] = cb->p + i * cb->ld;
            t[r] = (double *)tau->p + i * tau->ld;
            fl[r] = (double *)fls->p + i * fls->ld;
        }
        if (nb == 8 && g == 2)
            block(8, 2, K, y, d, c, t, fl, pw, lf, eng);
        else if (nb == 4 && g == 2)
            block(4, 2, K, y, d, c, t, fl, pw, lf, eng);
        else
            block(nb, g, K, y, d, c, t, fl, pw, lf, eng);
        for (int r = 0; r < n; r++) {
            if (K->stop) { /* end-stop hits: a bar engaged in this control step, not in the last one */
                double *o = (double *)on->p + (i0 + r) * on->ld, *h = (double *)hits->p + (i0 + r) * hits->ld;
                for (int q = 0; q < nb; q++)
                    if (eng[q][r] != o[q]) { /* (written only when a contact starts or ends) */
                        h[q] += eng[q][r] != 0.0;
                        o[q] = eng[q][r];
                    }
            }
            power[(i0 + r) * ps] = pw[r];
            lift[(i0 + r) * ls] = lf[r];
            if (lf[r] > 0.0) { /* the lift-off forces' share of the state and the outputs */
                n_lift++;
                double *yw = (double *)y[r];
                for (int p = 0; p < 4 * g; p++) {
                    const double v = fl[r][p];
                    if (v != 0.0) {
                        const double *cl = K->CL + p * K->ncol;
                        for (Py_ssize_t q = 0; q < K->ncol; q++)
                            yw[q] += v * cl[q];
                    }
                }
            }
        }
    }
    return n_lift;
}

static PyObject *solve(PyObject *self, PyObject *args)
{
    PyObject *oY, *oHt, *oHl, *oFt, *oFl, *oCL, *oG, *od, *oc, *ot, *ofl, *op, *olf;
    PyObject *oHS = NULL, *oLS = NULL, *oSK = NULL, *oon = NULL, *ohit = NULL;
    Py_ssize_t r0, f0, s0 = -1;
    int g;
    if (!PyArg_ParseTuple(args, "OnnOOOOOOOOOOOOi|nOOOOO", &oY, &r0, &f0, &oHt, &oHl, &oFt, &oFl, &oCL, &oG, &od,
                          &oc, &ot, &ofl, &op, &olf, &g, &s0, &oHS, &oLS, &oSK, &oon, &ohit))
        return NULL;
    mat Y = {0}, Ht = {0}, Hl = {0}, Ft = {0}, Fl = {0}, CL = {0}, G = {0}, d = {0}, c = {0}, t = {0},
        fl = {0}, pw = {0}, lf = {0}, HS = {0}, LS = {0}, SK = {0}, on = {0}, hit = {0};
    const int stop = s0 >= 0;
    PyObject *res = NULL;
    if (!get_mat(oY, &Y, 1, "Y") || !get_mat(oCL, &CL, 0, "CL") || !get_mat(oHt, &Ht, 0, "Ht") || !get_mat(oHl, &Hl, 0, "Hl")
        || !get_mat(oFt, &Ft, 0, "Ft") || !get_mat(oFl, &Fl, 0, "Fl") || !get_mat(oG, &G, 0, "Gneg")
        || !get_mat(od, &d, 0, "dC") || !get_mat(oc, &c, 0, "cbars") || !get_mat(ot, &t, 1, "taus")
        || !get_mat(ofl, &fl, 1, "fls") || !get_mat(op, &pw, 1, "power") || !get_mat(olf, &lf, 1, "lift"))
        goto done;
    if (stop && (oHS == NULL || oLS == NULL || oSK == NULL || oon == NULL || ohit == NULL)) {
        PyErr_SetString(PyExc_TypeError, "_damper.solve: end stops need s0, HS, LS, stopK, on and hits");
        goto done;
    }
    if (stop && (!get_mat(oHS, &HS, 0, "HS") || !get_mat(oLS, &LS, 0, "LS") || !get_mat(oSK, &SK, 0, "stopK")
                 || !get_mat(oon, &on, 1, "on") || !get_mat(ohit, &hit, 1, "hits")))
        goto done;
    const int nb = (int)G.cols;
    const Py_ssize_t R = Y.rows;
    Py_ssize_t nt = 0, nl = 0;
    for (int j = 1; j < g; j++) {
        nt += (Py_ssize_t)j * nb;
        nl += 4 * (Py_ssize_t)j;
    }
    /* a matrix with no rows may come with any ld (numpy), so check ld only when it has rows */
#define LD_OK(m, n) ((m).rows == 0 || (m).ld == (n))
    int ok = nb >= 1 && nb <= NB_MAX && g >= 1 && g <= G_MAX && G.rows == nb && G.ld == nb && R >= 1
             && r0 >= 0 && f0 >= 0 && r0 + (Py_ssize_t)g * nb <= Y.cols && f0 + 4 * (Py_ssize_t)g <= Y.cols
             && d.rows == R && d.cols == nb && c.rows == R && c.cols == nb && t.rows == R
             && t.cols == (Py_ssize_t)g * nb && fl.rows == R && fl.cols == 4 * (Py_ssize_t)g
             && pw.b.ndim == 1 && pw.cols == R && lf.b.ndim == 1 && lf.cols == R
             && (g == 1 || (Ht.rows == nt && Ht.cols == nb && LD_OK(Ht, nb) && Ft.rows == nt && Ft.cols == 4
                            && LD_OK(Ft, 4) && Fl.rows == nl && Fl.cols == 4 && LD_OK(Fl, 4)))
             && Hl.rows == nl + 4 * (Py_ssize_t)g && Hl.cols == nb && LD_OK(Hl, nb)
             && CL.rows == 4 * (Py_ssize_t)g && CL.cols == Y.cols && CL.ld == Y.cols
             && (!stop || (s0 + (Py_ssize_t)g * nb <= Y.cols && (g == 1 || (HS.rows == nt && HS.cols == nb
                           && LD_OK(HS, nb) && LS.rows == nl && LS.cols == nb && LD_OK(LS, nb)))
                           && SK.b.ndim == 1 && SK.cols == 2 * nb && on.rows == R && on.cols == nb
                           && hit.rows == R && hit.cols == nb));
#undef LD_OK
    if (!ok) {
        PyErr_Format(PyExc_ValueError, "_damper.solve: inconsistent shapes (rows %zd, nb %d, g %d)", R, nb, g);
        goto done;
    }
    consts K = {Y.p, Ht.p, Hl.p, Ft.p, Fl.p, G.p, CL.p, r0, f0, Y.cols, 1.0 / (double)g, HS.p, LS.p, SK.p, s0, stop};
    const Py_ssize_t ps = pw.b.strides[0] / (Py_ssize_t)sizeof(double);
    const Py_ssize_t ls = lf.b.strides[0] / (Py_ssize_t)sizeof(double);
    Py_ssize_t n_lift;
    Py_BEGIN_ALLOW_THREADS
    n_lift = rows_kernel(&K, &Y, &d, &c, &t, &fl, (double *)pw.p, ps, (double *)lf.p, ls, nb, g, &on, &hit);
    Py_END_ALLOW_THREADS
    res = PyLong_FromSsize_t(n_lift);
done:
    release(&Y); release(&Ht); release(&Hl); release(&Ft); release(&Fl); release(&CL); release(&G); release(&d);
    release(&c); release(&t); release(&fl); release(&pw); release(&lf); release(&HS); release(&LS); release(&SK);
    release(&on); release(&hit);
    return res;
}

/* a 1-d C-contiguous int64 array */
static int get_idx(PyObject *o, Py_buffer *b, const char *name)
{
    if (PyObject_GetBuffer(o, b, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0)
        return 0;
    const char *f = b->format ? b->format : "B";
    if (*f == '<' || *f == '=' || *f == '@')
        f++;
    if (b->itemsize != 8 || !(strcmp(f, "q") == 0 || strcmp(f, "l") == 0) || b->ndim != 1) {
        PyErr_Format(PyExc_TypeError, "_damper: %s must be a 1-d int64 array", name);
        PyBuffer_Release(b);
        b->obj = NULL;
        return 0;
    }
    return 1;
}

/* gemm_acc(dgemm, T, C, Y): Y += T @ C through the BLAS dgemm of SciPy (a PyCapsule from
   scipy.linalg.cython_blas.__pyx_capi__["dgemm"]), for a Y whose rows have any stride (a view into
   a wider work array: scipy.linalg.blas.dgemm would copy such a C instead of accumulating into
   it).  T (R, k), C (k, ncol), Y (R, ncol) float64 with contiguous rows.  The same BLAS call as
   scipy.linalg.blas.dgemm(1, C.T, T.T, beta=1, c=Y.T) (column-major view of the row-major arrays). */
typedef void (*dgemm_f)(char *, char *, int *, int *, int *, double *, double *, int *, double *, int *,
                        double *, double *, int *);

static PyObject *gemm_acc(PyObject *self, PyObject *args)
{
    PyObject *cap, *oT, *oC, *oY;
    if (!PyArg_ParseTuple(args, "OOOO", &cap, &oT, &oC, &oY))
        return NULL;
    if (!PyCapsule_CheckExact(cap)) {
        PyErr_SetString(PyExc_TypeError, "_damper.gemm_acc: dgemm must be a PyCapsule");
        return NULL;
    }
    dgemm_f f = (dgemm_f)PyCapsule_GetPointer(cap, PyCapsule_GetName(cap));
    if (f == NULL)
        return NULL;
    mat T = {0}, C = {0}, Y = {0};
    PyObject *res = NULL;
    if (!get_mat(oT, &T, 0, "T") || !get_mat(oC, &C, 0, "C") || !get_mat(oY, &Y, 1, "Y"))
        goto done;
    if (T.b.ndim != 2 || C.b.ndim != 2 || Y.b.ndim != 2 || T.cols != C.rows || Y.rows != T.rows
        || Y.cols != C.cols || T.ld < T.cols || C.ld < C.cols || Y.ld < Y.cols || T.rows > INT_MAX
        || C.ld > INT_MAX || T.ld > INT_MAX || Y.ld > INT_MAX) {
        PyErr_SetString(PyExc_ValueError, "_damper.gemm_acc: inconsistent shapes");
        goto done;
    }
    if (T.rows > 0 && C.cols > 0 && T.cols > 0) { /* (ld >= cols >= 1 here, as BLAS requires) */
        char nn = 'N';
        int m = (int)C.cols, n = (int)T.rows, k = (int)T.cols, lda = (int)C.ld, ldb = (int)T.ld,
            ldc = (int)Y.ld;
        double one = 1.0;
        Py_BEGIN_ALLOW_THREADS
        f(&nn, &nn, &m, &n, &k, &one, (double *)C.p, &lda, (double *)T.p, &ldb, &one, (double *)Y.p, &ldc);
        Py_END_ALLOW_THREADS
    }
    Py_INCREF(Py_None);
    res = Py_None;
done:
    release(&T); release(&C); release(&Y);
    return res;
}

/* post(out, obs, met, c_app, power, ep, acc_w, acc_t, acc_p, K, nm, nl, i_iso, i_rot) -> rows not finite

   The per-vehicle bookkeeping after the step of a batch (RideCore.post; the same arithmetic, in the
   same order, as RideCore.single_result and the numpy path observe / reward_and_metrics / metrics):
       aw = out[i_iso : i_iso + 10]^2;  acc_w += aw;  trav2 = (sum_l out[i_rot + l]^2) inv_nl;
       acc_t += trav2;  acc_p += power;  n = max(ep, 1);
       met = [comfort = aw0 wc0 + aw1 wc1 + aw2 wc2, rms = sqrt(acc_w / n) (10),
              a_v = sqrt((1.4 rms0)^2 + (1.4 rms1)^2 + rms2^2), A8 = a_v a8f, sqrt(acc_t / n), acc_p / n]
       obs = [clip(float32(out[:nm] inv_scale), +-oclip), clip(float32((c_app - ct_min) unit_slope - 1), +-1)]
   K = POST_LAYOUT (below): [inv_scale (nm), ct_min (nl), unit_slope (nl), wc0, wc1, wc2, inv_nl, a8f, oclip].
   obs float32 (R, nm + nl); met float64 (R, 16); ep int64 (R,); the rest float64.
   Optional trailing arguments peak (R,), hits (R, nb), float64, for a met of 18 columns: the episode
   peak travel peak = max(peak, max_l |out[i_rot + l]|) (updated in place) in met[16] and the
   end-stop hits of the row, sum_b hits_b, in met[17]. */
static PyObject *post(PyObject *self, PyObject *args)
{
    PyObject *oo, *oobs, *omet, *oc, *op, *oep, *oaw, *oat, *oap, *oK, *opk = NULL, *oh = NULL;
    int nm, nl, i_iso, i_rot;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOOiiii|OO", &oo, &oobs, &omet, &oc, &op, &oep, &oaw, &oat, &oap, &oK, &nm,
                          &nl, &i_iso, &i_rot, &opk, &oh))
        return NULL;
    mat out = {0}, met = {0}, c = {0}, pw = {0}, aw = {0}, at = {0}, ap = {0}, K = {0}, pk = {0}, hb = {0};
    const int extra = opk != NULL;
    Py_buffer ob = {0}, eb = {0};
    PyObject *res = NULL;
    if (!get_mat(oo, &out, 0, "out") || !get_mat(omet, &met, 1, "met") || !get_mat(oc, &c, 0, "c_app")
        || !get_mat(op, &pw, 0, "power") || !get_mat(oaw, &aw, 1, "acc_w") || !get_mat(oat, &at, 1, "acc_t")
        || !get_mat(oap, &ap, 1, "acc_p") || !get_mat(oK, &K, 0, "K") || !get_idx(oep, &eb, "ep"))
        goto done;
    if (extra && (oh == NULL || !get_mat(opk, &pk, 1, "peak") || !get_mat(oh, &hb, 0, "hits"))) {
        if (!PyErr_Occurred())
            PyErr_SetString(PyExc_TypeError, "_damper.post: peak and hits go together");
        goto done;
    }
    if (PyObject_GetBuffer(oobs, &ob, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | PyBUF_WRITABLE) < 0)
        goto done;
    const Py_ssize_t R = out.rows;
    const char *f = ob.format ? ob.format : "B";
    if (*f == '<' || *f == '=' || *f == '@')
        f++;
    int ok = strcmp(f, "f") == 0 && ob.itemsize == 4 && ob.ndim == 2 && ob.shape[0] == R
             && ob.shape[1] == nm + nl && nm >= 0 && nl >= 1 && i_iso >= 0 && i_iso + 10 <= out.cols
             && i_rot >= 0 && i_rot + nl <= out.cols && nm <= out.cols && met.rows == R
             && met.cols == (extra ? 18 : 16)
             && (!extra || (pk.b.ndim == 1 && pk.cols == R && hb.rows == R && hb.cols >= 1))
             && c.rows == R && c.cols == nl && pw.b.ndim == 1 && pw.cols == R && aw.rows == R && aw.cols == 10
             && at.b.ndim == 1 && at.cols == R && ap.b.ndim == 1 && ap.cols == R && K.b.ndim == 1
             && K.cols == nm + 2 * nl + 6 && eb.shape[0] == R;
    if (!ok) {
        PyErr_SetString(PyExc_ValueError, "_damper.post: inconsistent shapes");
        goto done;
    }
    const double *inv_scale = K.p, *ct_min = K.p + nm, *us = K.p + nm + nl, *kk = K.p + nm + 2 * nl;
    const double wc0 = kk[0], wc1 = kk[1], wc2 = kk[2], inv_nl = kk[3], a8f = kk[4];
    const float oclip = (float)kk[5];
    const long long *ep = (const long long *)eb.buf;
    const Py_ssize_t pss = pw.b.strides[0] / 8, ats = at.b.strides[0] / 8, aps = ap.b.strides[0] / 8;
    Py_ssize_t bad = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < R; i++) {
        const double *o = out.p + i * out.ld;
        double *a = (double *)aw.p + i * aw.ld, *m = (double *)met.p + i * met.ld;
        float *ob_ = (float *)ob.buf + i * (nm + nl);
        int fin = 1;
        for (Py_ssize_t q = 0; q < out.cols; q++)
            fin &= o[q] - o[q] == 0.0; /* (false for inf and NaN; vectorises) */
        bad += !fin;
        double sq[10];
        for (int q = 0; q < 10; q++) {
            sq[q] = o[i_iso + q] * o[i_iso + q];
            a[q] += sq[q];
        }
        double t2 = o[i_rot] * o[i_rot];
        for (int l = 1; l < nl; l++)
            t2 += o[i_rot + l] * o[i_rot + l];
        t2 *= inv_nl;
        double *att = (double *)at.p + i * ats, *app = (double *)ap.p + i * aps;
        *att += t2;
        *app += pw.p[i * pss];
        const double n = ep[i] > 1 ? (double)ep[i] : 1.0;
        m[0] = sq[0] * wc0 + sq[1] * wc1 + sq[2] * wc2;
        for (int q = 0; q < 10; q++)
            m[1 + q] = sqrt(a[q] / n);
        const double x = 1.4 * m[1], y = 1.4 * m[2];
        m[11] = sqrt(x * x + y * y + m[3] * m[3]);
        m[12] = m[11] * a8f;
        m[13] = sqrt(*att / n);
        m[14] = *app / n;
        m[15] = t2;
        if (extra) {
            double *pp = (double *)pk.p + i * (pk.b.strides[0] / 8);
            double p = *pp;
            for (int l = 0; l < nl; l++) { /* (NaN propagates, as numpy's maximum) */
                const double v = fabs(o[i_rot + l]);
                p = (v > p || v != v) ? v : p;
            }
            *pp = p;
            m[16] = p;
            const double *h = hb.p + i * hb.ld;
            double hs = 0.0;
            for (Py_ssize_t b = 0; b < hb.cols; b++)
                hs += h[b];
            m[17] = hs;
        }
        for (int q = 0; q < nm; q++) {
            float v = (float)(o[q] * inv_scale[q]);
            ob_[q] = v > oclip ? oclip : (v < -oclip ? -oclip : v);
        }
        const double *cc = c.p + i * c.ld;
        for (int l = 0; l < nl; l++) {
            float v = (float)((cc[l] - ct_min[l]) * us[l] - 1.0);
            ob_[nm + l] = v > 1.0f ? 1.0f : (v < -1.0f ? -1.0f : v);
        }
    }
    Py_END_ALLOW_THREADS
    res = PyLong_FromSsize_t(bad);
done:
    release(&out); release(&met); release(&c); release(&pw); release(&aw); release(&at); release(&ap);
    release(&K); release(&pk); release(&hb);
    if (ob.obj) PyBuffer_Release(&ob);
    if (eb.obj) PyBuffer_Release(&eb);
    return res;
}


/* act(action, c_app, K, a, c_end, c_bars, dC, nl): the action map and the actuator lag of every row
   (RideCore.advance; the same arithmetic, in the same order, as its Python-float and numpy paths):
       a = clip(action, -1, 1);  c = max((a - a_passive) a_slope + ct_nom, ct_min)
       lag (lag_end > 0): d = c_app - c;  c_phys = d lag_mean + c;  c_end = d lag_end + c
       else: c_phys = c_end = c;   c_bars = c_phys on both bars of each link;  dC = c_bars - ct_min
   K = ACT_LAYOUT (below): [a_passive, a_slope, ct_nom, ct_min (nl each), lag_mean, lag_end]; action float32 (R, nl),
   c_app (R, nl) read; a, c_end (R, nl), c_bars, dC (R, 2 nl) written (float64). */
static PyObject *act(PyObject *self, PyObject *args)
{
    PyObject *oa, *oc, *oK, *oao, *oce, *ocb, *od;
    int nl;
    if (!PyArg_ParseTuple(args, "OOOOOOOi", &oa, &oc, &oK, &oao, &oce, &ocb, &od, &nl))
        return NULL;
    mat c = {0}, K = {0}, ao = {0}, ce = {0}, cb = {0}, d = {0};
    Py_buffer ab = {0};
    PyObject *res = NULL;
    if (!get_mat(oc, &c, 0, "c_app") || !get_mat(oK, &K, 0, "K") || !get_mat(oao, &ao, 1, "a")
        || !get_mat(oce, &ce, 1, "c_end") || !get_mat(ocb, &cb, 1, "c_bars") || !get_mat(od, &d, 1, "dC"))
        goto done;
    if (PyObject_GetBuffer(oa, &ab, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0)
        goto done;
    const char *f = ab.format ? ab.format : "B";
    if (*f == '<' || *f == '=' || *f == '@')
        f++;
    const Py_ssize_t R = c.rows;
    int ok = strcmp(f, "f") == 0 && ab.itemsize == 4 && ab.ndim == 2 && ab.shape[0] == R && ab.shape[1] == nl
             && nl >= 1 && c.cols == nl && K.b.ndim == 1 && K.cols == 4 * nl + 2 && ao.rows == R && ao.cols == nl
             && ce.rows == R && ce.cols == nl && cb.rows == R && cb.cols == 2 * nl && d.rows == R
             && d.cols == 2 * nl;
    if (!ok) {
        PyErr_SetString(PyExc_ValueError, "_damper.act: inconsistent shapes (action must be float32 (R, nl))");
        goto done;
    }
    const double *ap = K.p, *sl = K.p + nl, *cn = K.p + 2 * nl, *cm = K.p + 3 * nl;
    const double lm = K.p[4 * nl], le = K.p[4 * nl + 1];
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < R; i++) {
        const float *av = (const float *)ab.buf + i * nl;
        const double *c0 = c.p + i * c.ld;
        double *a_ = (double *)ao.p + i * ao.ld, *e_ = (double *)ce.p + i * ce.ld;
        double *b_ = (double *)cb.p + i * cb.ld, *d_ = (double *)d.p + i * d.ld;
        for (int l = 0; l < nl; l++) {
            double v = (double)av[l];
            v = v < -1.0 ? -1.0 : (v > 1.0 ? 1.0 : v);
            a_[l] = v;
            double cc = (v - ap[l]) * sl[l] + cn[l];
            if (cc < cm[l])
                cc = cm[l];
            double cp = cc, cend = cc;
            if (le != 0.0) {
                const double dl = c0[l] - cc;
                cp = dl * lm + cc;
                cend = dl * le + cc;
            }
            e_[l] = cend;
            b_[2 * l] = b_[2 * l + 1] = cp;
            d_[2 * l] = d_[2 * l + 1] = cp - cm[l];
        }
    }
    Py_END_ALLOW_THREADS
    Py_INCREF(Py_None);
    res = Py_None;
done:
    release(&c); release(&K); release(&ao); release(&ce); release(&cb); release(&d);
    if (ab.obj) PyBuffer_Release(&ab);
    return res;
}

/* a C-contiguous array of the given item format ("f" float32, "d" float64, "q" int64) and number of dimensions */
static int get_arr(PyObject *o, Py_buffer *b, int writable, const char *fmt, int ndim, const char *name)
{
    if (PyObject_GetBuffer(o, b, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0)) < 0)
        return 0;
    const char *f = b->format ? b->format : "B";
    if (*f == '<' || *f == '=' || *f == '@')
        f++;
    const int isq = strcmp(fmt, "q") == 0 && (strcmp(f, "q") == 0 || strcmp(f, "l") == 0) && b->itemsize == 8;
    const int isf = strcmp(fmt, "f") == 0 && strcmp(f, "f") == 0 && b->itemsize == 4;
    const int isd = strcmp(fmt, "d") == 0 && strcmp(f, "d") == 0 && b->itemsize == 8;
    if (!(isq || isf || isd) || b->ndim != ndim) {
        PyErr_Format(PyExc_TypeError, "_damper: %s must be a C-contiguous %s array of %d dimensions", name,
                     strcmp(fmt, "q") == 0 ? "int64" : (strcmp(fmt, "d") == 0 ? "float64" : "float32"), ndim);
        PyBuffer_Release(b);
        b->obj = NULL;
        return 0;
    }
    return 1;
}

/* sense(obs, nm, line, head, delay, bias, buf, pos, noise, clip): the sensors track's corruption of
   the clean scaled measurements obs[i, :nm] of every row i (envs/sensing.py, SensorLine; the same
   float32 operations, in the same order, as its numpy path):
       delay > 0:  v = line[i, head_i];  line[i, head_i] = obs[i, :nm];  head_i = (head_i + 1) % delay
       else:       v = obs[i, :nm]
       v = v + bias[i];   with noise (not None): v = v + float32(buf[pos_i, i]) * noise;  pos_i += 1
       obs[i, :nm] = clip(v, -clip, clip)
   obs float32 (R, n_obs) with rows of n_obs >= nm entries; line float32 (R, D, nm), D >= delay;
   head int64 (R,); bias float32 (R, nm); buf float64 (B, R, nm) (time-major); pos int64 (R,) with pos_i < B
   (refilled by the caller, ValueError otherwise, before anything is written); noise float32 (nm,). */
static PyObject *sense(PyObject *self, PyObject *args)
{
    PyObject *oo, *ol, *oh, *ob, *obf, *op, *on;
    int nm, delay;
    double clip;
    if (!PyArg_ParseTuple(args, "OiOOiOOOOd", &oo, &nm, &ol, &oh, &delay, &ob, &obf, &op, &on, &clip))
        return NULL;
    Py_buffer o = {0}, l = {0}, h = {0}, b = {0}, bf = {0}, p = {0}, n = {0};
    PyObject *res = NULL;
    const int noise = on != Py_None;
    if (!get_arr(oo, &o, 1, "f", 2, "obs") || !get_arr(ol, &l, 1, "f", 3, "line") || !get_arr(oh, &h, 1, "q", 1, "head")
        || !get_arr(ob, &b, 0, "f", 2, "bias") || !get_arr(obf, &bf, 0, "d", 3, "buf")
        || !get_arr(op, &p, 1, "q", 1, "pos") || (noise && !get_arr(on, &n, 0, "f", 1, "noise")))
        goto done;
    const Py_ssize_t R = o.shape[0], no = o.shape[1], D = l.shape[1], B = bf.shape[0], RB_ = bf.shape[1];
    int ok = nm >= 0 && nm <= no && delay >= 0 && D >= (delay > 0 ? delay : 0) && l.shape[0] >= R
             && l.shape[2] == nm && h.shape[0] >= R && b.shape[0] >= R && b.shape[1] == nm && RB_ >= R
             && bf.shape[2] == nm && p.shape[0] >= R && (!noise || n.shape[0] == nm);
    if (!ok) {
        PyErr_SetString(PyExc_ValueError, "_damper.sense: inconsistent shapes");
        goto done;
    }
    long long *hd = (long long *)h.buf, *ps = (long long *)p.buf;
    for (Py_ssize_t i = 0; i < R; i++)
        if ((delay && (hd[i] < 0 || hd[i] >= delay)) || (noise && (ps[i] < 0 || ps[i] >= B))) {
            PyErr_SetString(PyExc_ValueError, "_damper.sense: a delay head or a noise position out of range "
                            "(refill the noise blocks first)");
            goto done;
        }
    const float c = (float)clip;
    const float *bias = (const float *)b.buf, *nz = noise ? (const float *)n.buf : NULL;
    const double *buf = (const double *)bf.buf;
    float *obs = (float *)o.buf, *line = (float *)l.buf;
    for (Py_ssize_t i = 0; i < R; i++) {
        float *x = obs + i * no, *li = line + (i * D + (delay ? hd[i] : 0)) * nm;
        const float *bi = bias + i * nm;
        const double *ni = noise ? buf + (ps[i] * RB_ + i) * nm : NULL;
        for (int q = 0; q < nm; q++) {
            float v = x[q];
            if (delay) {
                const float w = li[q];
                li[q] = v;
                v = w;
            }
            v = v + bi[q];
            if (noise) {
                const float e = (float)ni[q] * nz[q];
                v = v + e;
            }
            x[q] = v < -c ? -c : (v > c ? c : v);
        }
        if (delay)
            hd[i] = (hd[i] + 1) % delay;
        if (noise)
            ps[i] += 1;
    }
    Py_INCREF(Py_None);
    res = Py_None;
done:
    if (o.obj) PyBuffer_Release(&o);
    if (l.obj) PyBuffer_Release(&l);
    if (h.obj) PyBuffer_Release(&h);
    if (b.obj) PyBuffer_Release(&b);
    if (bf.obj) PyBuffer_Release(&bf);
    if (p.obj) PyBuffer_Release(&p);
    if (n.obj) PyBuffer_Release(&n);
    return res;
}

static PyMethodDef methods[] = {
    {"solve", solve, METH_VARARGS,
     "solve(Y, r0, f0, Ht, Hl, Ft, Fl, CL, Gneg, dC, cbars, taus, fls, power, lift, g) -> number of rows with "
     "lift-off: the implicit damper solve and the tire lift-off of one control step for every row (see the "
     "C source's header); writes taus, fls, power and lift (and Y of rows with lift-off) in place."},
    {"post", post, METH_VARARGS,
     "post(out, obs, met, c_app, power, ep, acc_w, acc_t, acc_p, K, nm, nl, i_iso, i_rot) -> rows not finite: "
     "observation, reward and episode metrics of every row after a batch step (see the C source)."},
    {"gemm_acc", gemm_acc, METH_VARARGS,
     "gemm_acc(dgemm, T, C, Y): Y += T @ C in place by SciPy's BLAS dgemm (a capsule of "
     "scipy.linalg.cython_blas), for a Y with any row stride."},
    {"act", act, METH_VARARGS,
     "act(action, c_app, K, a, c_end, c_bars, dC, nl): action map and actuator lag of every row (see the C "
     "source)."},
    {"sense", sense, METH_VARARGS,
     "sense(obs, nm, line, head, delay, bias, buf, pos, noise, clip): delay, bias, noise and clip of the "
     "sensors track on the measured entries of every row, in place (see the C source)."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_damper",
                                    "Compiled kernels of the batched ride step (torsioride_env.envs.core).", -1,
                                    methods};

/* The constant vectors of act and post, by name: "name:length" in the order the code above reads
   them (length nl, nm or a number).  Exported as ACT_LAYOUT / POST_LAYOUT; RideCore packs the
   vectors from named values with these layouts (torsioride_env.envs.core.pack_consts), so the
   order is written here only. */
#define ACT_LAYOUT "a_passive:nl a_slope:nl ct_nom:nl ct_min:nl lag_mean:1 lag_end:1"
#define POST_LAYOUT "inv_scale:nm ct_min:nl unit_slope:nl w_comfort:3 inv_nl:1 a8_factor:1 obs_clip:1"

PyMODINIT_FUNC PyInit__damper(void)
{
    PyObject *m = PyModule_Create(&module);
    if (m == NULL)
        return NULL;
    if (PyModule_AddStringConstant(m, "ACT_LAYOUT", ACT_LAYOUT) < 0
        || PyModule_AddIntConstant(m, "END_STOPS", 1) < 0 /* solve takes the end-stop arguments */
        || PyModule_AddIntConstant(m, "POST_EXTRA", 1) < 0 /* post takes peak and hits */
        || PyModule_AddStringConstant(m, "POST_LAYOUT", POST_LAYOUT) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
