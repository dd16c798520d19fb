/* A thin shim over the system libcholmod (SuiteSparse >= 5), loaded by tdem/solver.py with ctypes.
 *
 * It owns one cholmod_common and one factor of an SPD matrix A (P A P' = L D L'), and, when
 * tracked, the forward solution x of L x = P b. A rank-k update/downdate of A goes through
 * cholmod_updown_solve, which updates x (with a sparse change of b) in the same pass over the
 * columns of L that the update already touches; the solution of A u = b is then the back solve
 * u = P' (D L')^-1 x alone (cholmod_solve2 with CHOLMOD_DLt).
 *
 * A tracked factor takes its updates by default through tdem's own one-pass rank-k update of
 * the simplicial L D L' (``onepass`` below): each column of the update's path is read and
 * written once, and the same pass carries x. cholmod_updown_solve reads those columns twice
 * more for x (before and after its numeric pass), which costs it 1.6-5 times its bare update.
 * The method is CHOLMOD's own (Gill, Golub, Murray and Saunders' C1, as in Davis and Hager's
 * rank-1 update, the k columns interleaved column by column); it runs only where the update
 * needs no new entries in L (the rows of C lie in the pattern of the path's first column),
 * else CHOLMOD does it. tdem_method(h, 1) makes every update CHOLMOD's.
 *
 * Every function returns 0 on success, TDEM_BAD_ARG for an argument it refuses (checked
 * before CHOLMOD sees it), or CHOLMOD's status (negative: an error, positive: a warning such
 * as CHOLMOD_NOT_POSDEF). Built by tools/setup.sh. */
#include <stdlib.h>
#include <string.h>
#include <cholmod.h>

#define TDEM_BAD_ARG (-100)
#define NOT_APPLIED (-200)      /* the one pass does not apply: CHOLMOD does the update */

typedef struct {
    cholmod_common cm;
    cholmod_factor *L;
    cholmod_dense *x;        /* tracked forward solution (permuted ordering), or NULL */
    cholmod_dense *db;       /* n x 1 change of b, zero between calls */
    cholmod_dense *tmp, *z, *y, *e;    /* cholmod_solve2 outputs and workspace */
    int *iperm;              /* iperm[Perm[k]] = k */
    int n;
    int method;              /* 0: own one-pass update where it applies; 1: CHOLMOD always */
    double *w;               /* onepass workspace: n x RANK_MAX (row-major), zero between calls */
    int *mark, stamp;        /* onepass: the pattern check of the path's first column */
    int sorted;              /* onepass: rows sorted in every column of L (-1: not known) */
    long calls[2];           /* updates done by onepass, by CHOLMOD */
} tdem_chol;

#define RANK_MAX 8

static int status(tdem_chol *h) { return h->cm.status == CHOLMOD_OK ? 0 : h->cm.status; }

static void free_numeric(tdem_chol *h)
{
    cholmod_free_factor(&h->L, &h->cm);
    cholmod_free_dense(&h->x, &h->cm);
    cholmod_free_dense(&h->db, &h->cm);
    cholmod_free_dense(&h->tmp, &h->cm);
    cholmod_free_dense(&h->z, &h->cm);
    cholmod_free_dense(&h->y, &h->cm);
    cholmod_free_dense(&h->e, &h->cm);
    free(h->iperm);
    free(h->w);
    free(h->mark);
    h->iperm = NULL;
    h->w = NULL;
    h->mark = NULL;
    h->stamp = 0;
    h->sorted = -1;
    h->n = 0;
}

tdem_chol *tdem_new(void)
{
    tdem_chol *h = calloc(1, sizeof(tdem_chol));
    if (h == NULL) return NULL;
    cholmod_start(&h->cm);
    h->cm.print = 0;         /* errors come back as status codes, never printed */
    h->sorted = -1;
    return h;
}

void tdem_free(tdem_chol *h)
{
    if (h == NULL) return;
    free_numeric(h);
    cholmod_finish(&h->cm);
    free(h);
}

/* A dense n x 1 view of caller memory (never freed by CHOLMOD: only passed as an input). */
static cholmod_dense view(int n, const double *v)
{
    cholmod_dense d;
    memset(&d, 0, sizeof d);
    d.nrow = d.d = d.nzmax = (size_t) n;
    d.ncol = 1;
    d.x = (void *) v;
    d.xtype = CHOLMOD_REAL;
    d.dtype = CHOLMOD_DOUBLE;
    return d;
}

/* Analyse and factorize the n x n SPD matrix given in CSC (lower triangle used). */
int tdem_factorize(tdem_chol *h, int n, const int *ap, const int *ai, const double *ax)
{
    if (h == NULL || n <= 0 || ap == NULL || ai == NULL || ax == NULL) return TDEM_BAD_ARG;
    free_numeric(h);
    cholmod_sparse a;
    memset(&a, 0, sizeof a);
    a.nrow = a.ncol = (size_t) n;
    a.nzmax = (size_t) ap[n];
    a.p = (void *) ap;
    a.i = (void *) ai;
    a.x = (void *) ax;
    a.stype = -1;            /* the lower triangle, as scikit-sparse reads it */
    a.itype = CHOLMOD_INT;
    a.xtype = CHOLMOD_REAL;
    a.dtype = CHOLMOD_DOUBLE;
    a.sorted = a.packed = 1;
    h->L = cholmod_analyze(&a, &h->cm);
    if (h->L == NULL) return h->cm.status ? h->cm.status : TDEM_BAD_ARG;
    cholmod_factorize(&a, h->L, &h->cm);
    h->n = n;
    h->iperm = malloc((size_t) n * sizeof(int));
    if (h->iperm == NULL) return CHOLMOD_OUT_OF_MEMORY;
    const int *perm = h->L->Perm;
    for (int k = 0; k < n; k++) h->iperm[perm[k]] = k;
    return status(h);
}

/* Start tracking b: convert L to a simplicial LDL' factor (the form cholmod_updown keeps) and
 * set x = L^-1 P b. */
int tdem_track(tdem_chol *h, const double *b)
{
    if (h == NULL || h->L == NULL || b == NULL) return TDEM_BAD_ARG;
    cholmod_change_factor(CHOLMOD_REAL, 0, 0, 0, 0, h->L, &h->cm);
    h->sorted = -1;
    if (h->cm.status < CHOLMOD_OK) return h->cm.status;
    cholmod_dense bv = view(h->n, b);
    if (!cholmod_solve2(CHOLMOD_P, h->L, &bv, NULL, &h->tmp, NULL, &h->y, &h->e, &h->cm))
        return h->cm.status ? h->cm.status : TDEM_BAD_ARG;
    if (!cholmod_solve2(CHOLMOD_L, h->L, h->tmp, NULL, &h->x, NULL, &h->y, &h->e, &h->cm))
        return h->cm.status ? h->cm.status : TDEM_BAD_ARG;
    if (h->db == NULL) h->db = cholmod_zeros((size_t) h->n, 1, CHOLMOD_REAL, &h->cm);
    return h->db == NULL ? CHOLMOD_OUT_OF_MEMORY : status(h);
}

static int *sorted_rows(tdem_chol *h, int nrows, const int *rows)
{
    /* order[k]: the k-th row in permuted order (insertion sort: a beam has at most 12 rows) */
    int *order = malloc((size_t) nrows * sizeof(int));
    if (order == NULL) return NULL;
    for (int k = 0; k < nrows; k++) {
        int j = k, pk = h->iperm[rows[k]];
        while (j > 0 && h->iperm[rows[order[j - 1]]] > pk) { order[j] = order[j - 1]; j--; }
        order[j] = k;
    }
    return order;
}

static int check_rows(tdem_chol *h, int nrows, const int *rows)
{
    for (int k = 0; k < nrows; k++) {
        if (rows[k] < 0 || rows[k] >= h->n) return 0;
        for (int j = 0; j < k; j++) if (rows[j] == rows[k]) return 0;
    }
    return 1;
}

/* The one-pass rank-k update of a tracked simplicial L D L' (sigma = +1 update, -1 downdate),
 * with C (nrows x ncol, column-major c, its rows in the order ``order``) on the permuted rows
 * prow[order[k]] (prow: iperm of the original rows), db the change of b on those rows or NULL.
 * Returns NOT_APPLIED when it does not apply (the caller lets CHOLMOD do it), 0 when done, or
 * CHOLMOD_NOT_POSDEF when a downdate would leave the matrix not positive definite (then L is
 * partly modified: the caller refactors or stops).
 *
 * Per path column j (the elimination-tree path from the smallest row, parent = smallest row
 * below the diagonal), for each of the k columns r in turn (alpha_r = 1 at the start):
 *     a' = alpha_r + sigma w_j^2 / d_j,  d_j' = d_j a' / alpha_r,  g = sigma w_j / (d_j' alpha_r)
 *     for i below j:  w_i -= w_j l_ij,  l_ij += g w_i
 * and the forward solution, with S the path: x'_j = x_j + db_j + sum_{k in S, k < j}
 * (l_jk x_k - l'_jk x'_k), the sum scattered into acc as each column is done.
 *
 * Row i of the workspace holds w_i (k <= RANK_MAX - 1 entries) and acc_i in its last slot: one
 * cache line of 64 bytes. (Tried and not kept, no faster here: CHOLMOD's blocks of up to 4
 * path columns with nested patterns done in one sweep of their rows, and the step written as
 * l = c l + g w with one multiply-add on the chain through l.) */
#define ACC (RANK_MAX - 1)

/* The diagonal of path column j: d_j, the g_r of the k steps, w_j saved and cleared, and x_j
 * (xo old, returned xn new). */
static inline __attribute__((always_inline)) int pivot(
    int j, int ncol, double sigma, const int *Lp, double *Lx, double *x, double *w,
    double *alpha, double *g, double *wj, double *xo, double *xn)
{
    int bad = 0;
    double d = Lx[Lp[j]], *wr = w + (size_t) j * RANK_MAX;
#pragma GCC unroll 8
    for (int r = 0; r < ncol; r++) {
        double pj = wr[r], an = alpha[r] + sigma * pj * pj / d;
        if (!(an > 0.0)) bad = 1;
        double dn = d * an / alpha[r];
        g[r] = sigma * pj / (dn * alpha[r]);
        alpha[r] = an;
        d = dn;
        wj[r] = pj;
        wr[r] = 0.0;
    }
    if (!(d > 0.0)) bad = 1;
    Lx[Lp[j]] = d;
    *xo = x[j];
    *xn = *xo + wr[ACC];
    wr[ACC] = 0.0;
    x[j] = *xn;
    return bad;
}

/* Entry q of path column j (row i): the k steps on l_ij and w_i, and its share of acc_i. */
#define STEP(q, wj, g, xo, xn) do { \
        double l = Lx[q], lo = l; \
        _Pragma("GCC unroll 8") \
        for (int r = 0; r < ncol; r++) { wi[r] -= (wj)[r] * l; l += (g)[r] * wi[r]; } \
        Lx[q] = l; \
        wi[ACC] += lo * (xo) - l * (xn); \
    } while (0)

/* One path for ncol columns (inlined with a constant ncol, so that the loops over r unroll).
 * sorted: every column's rows are in increasing order, so the parent is the first row below
 * the diagonal (else the smallest, found on the way). */
static inline __attribute__((always_inline)) int onepass_path(
    int j, int n, int ncol, double sigma, int sorted, const int *Lp, const int *Li,
    const int *Lnz, double *Lx, double *x, double *w)
{
    double alpha[RANK_MAX] = {0}, g[RANK_MAX] = {0}, wj[RANK_MAX] = {0};
    for (int r = 0; r < ncol; r++) alpha[r] = 1.0;
    int bad = 0;
    while (j >= 0) {
        int p = Lp[j], len = Lnz[j];
        double xo, xn;
        bad |= pivot(j, ncol, sigma, Lp, Lx, x, w, alpha, g, wj, &xo, &xn);
        int next = n;
        for (int q = p + 1; q < p + len; q++) {
            int i = Li[q];
            double *wi = w + (size_t) i * RANK_MAX;
            STEP(q, wj, g, xo, xn);
            if (i < next) next = i;
        }
        if (sorted) next = len > 1 ? Li[p + 1] : n;
        j = next < n ? next : -1;
    }
    return bad;
}

/* Whether every column of the simplicial L has its rows in increasing order. */
static int columns_sorted(const cholmod_factor *L)
{
    const int *Lp = L->p, *Li = L->i, *Lnz = L->nz;
    for (size_t j = 0; j < L->n; j++)
        for (int q = Lp[j] + 1; q < Lp[j] + Lnz[j]; q++)
            if (Li[q] <= Li[q - 1]) return 0;
    return 1;
}

static int onepass(tdem_chol *h, double sigma, int nrows, const int *prow, const int *order,
                   int ncol, const double *c, const double *db)
{
    cholmod_factor *L = h->L;
    if (h->method != 0 || L->is_super || L->is_ll || L->xtype != CHOLMOD_REAL ||
        L->itype != CHOLMOD_INT || L->dtype != CHOLMOD_DOUBLE || ncol > RANK_MAX - 1)
        return NOT_APPLIED;
    int n = h->n;
    if (h->w == NULL) {
        size_t bytes = (size_t) n * RANK_MAX * sizeof(double);
        h->w = aligned_alloc(64, (bytes + 63) / 64 * 64);
        h->mark = calloc((size_t) n, sizeof(int));
        h->stamp = 0;
        if (h->w == NULL || h->mark == NULL) return NOT_APPLIED;
        memset(h->w, 0, bytes);
    }
    if (h->sorted < 0) h->sorted = columns_sorted(L);
    const int *Lp = L->p, *Li = L->i, *Lnz = L->nz;
    double *Lx = L->x, *x = h->x->x, *w = h->w;
    int j = prow[order[0]];
    /* every row of C lies in the pattern of column j: then the update needs no new entry */
    if (++h->stamp == 0x7fffffff) { memset(h->mark, 0, (size_t) n * sizeof(int)); h->stamp = 1; }
    for (int q = Lp[j]; q < Lp[j] + Lnz[j]; q++) h->mark[Li[q]] = h->stamp;
    for (int k = 0; k < nrows; k++) if (h->mark[prow[k]] != h->stamp) return NOT_APPLIED;
    for (int k = 0; k < nrows; k++) {
        double *wk = w + (size_t) prow[order[k]] * RANK_MAX;
        for (int r = 0; r < ncol; r++) wk[r] = c[(size_t) r * nrows + order[k]];
        if (db != NULL) wk[ACC] += db[order[k]];
    }
    int bad, sorted = h->sorted;
    switch (ncol) {     /* the ranks of beams (3 in 2D, 6 in 3D), secant steps and pins */
        case 1: bad = onepass_path(j, n, 1, sigma, sorted, Lp, Li, Lnz, Lx, x, w); break;
        case 3: bad = onepass_path(j, n, 3, sigma, sorted, Lp, Li, Lnz, Lx, x, w); break;
        case 6: bad = onepass_path(j, n, 6, sigma, sorted, Lp, Li, Lnz, Lx, x, w); break;
        default: bad = onepass_path(j, n, ncol, sigma, sorted, Lp, Li, Lnz, Lx, x, w); break;
    }
    return bad ? CHOLMOD_NOT_POSDEF : 0;
}

/* How updates are done: 0 (default) tdem's one pass where it applies, 1 CHOLMOD always. */
int tdem_method(tdem_chol *h, int method)
{
    if (h == NULL || (method != 0 && method != 1)) return TDEM_BAD_ARG;
    h->method = method;
    return 0;
}

/* A +/- C C' with C (nrows x ncol, column-major c) on the distinct rows ``rows`` (original
 * ordering); when b is tracked, b += db on those rows (db may be NULL: no change of b) and x is
 * updated in the same pass. */
int tdem_updown(tdem_chol *h, int update, int nrows, const int *rows, int ncol, const double *c,
                const double *db)
{
    if (h == NULL || h->L == NULL || nrows <= 0 || ncol <= 0 || rows == NULL || c == NULL)
        return TDEM_BAD_ARG;
    if (!check_rows(h, nrows, rows)) return TDEM_BAD_ARG;
    int *order = sorted_rows(h, nrows, rows);
    if (order == NULL) return CHOLMOD_OUT_OF_MEMORY;
    if (h->x != NULL) {
        int prow[64];
        if (nrows <= 64) {
            for (int k = 0; k < nrows; k++) prow[k] = h->iperm[rows[k]];
            int done = onepass(h, update ? 1.0 : -1.0, nrows, prow, order, ncol, c, db);
            if (done != NOT_APPLIED) {
                free(order);
                h->calls[0]++;
                return done;
            }
        }
    }
    h->calls[1]++;
    h->sorted = -1;          /* CHOLMOD may change the pattern of L */
    cholmod_sparse *cs = cholmod_allocate_sparse((size_t) h->n, (size_t) ncol,
                                                 (size_t) nrows * ncol, 1, 1, 0,
                                                 CHOLMOD_REAL, &h->cm);
    if (cs == NULL) { free(order); return CHOLMOD_OUT_OF_MEMORY; }
    int *cp = cs->p, *ci = cs->i;
    double *cx = cs->x;
    for (int j = 0; j <= ncol; j++) cp[j] = j * nrows;
    for (int j = 0; j < ncol; j++)
        for (int k = 0; k < nrows; k++) {
            ci[j * nrows + k] = h->iperm[rows[order[k]]];
            cx[j * nrows + k] = c[(size_t) j * nrows + order[k]];
        }
    if (h->x != NULL) {
        double *d = h->db->x;
        if (db != NULL) for (int k = 0; k < nrows; k++) d[h->iperm[rows[k]]] += db[k];
        cholmod_updown_solve(update, cs, h->L, h->x, h->db, &h->cm);
        for (int k = 0; k < nrows; k++) d[h->iperm[rows[k]]] = 0.0;
    } else {
        cholmod_updown(update, cs, h->L, &h->cm);
    }
    cholmod_free_sparse(&cs, &h->cm);
    free(order);
    return status(h);
}

/* out = A^-1 b (the full solve: forward, diagonal, back). */
int tdem_solve(tdem_chol *h, const double *b, double *out)
{
    if (h == NULL || h->L == NULL || b == NULL || out == NULL) return TDEM_BAD_ARG;
    cholmod_dense bv = view(h->n, b);
    if (!cholmod_solve2(CHOLMOD_A, h->L, &bv, NULL, &h->z, NULL, &h->y, &h->e, &h->cm))
        return h->cm.status ? h->cm.status : TDEM_BAD_ARG;
    memcpy(out, h->z->x, (size_t) h->n * sizeof(double));
    return status(h);
}

/* out = A^-1 b for the tracked b: the back solve P' (D L')^-1 x alone. */
int tdem_back(tdem_chol *h, double *out)
{
    if (h == NULL || h->L == NULL || h->x == NULL || out == NULL) return TDEM_BAD_ARG;
    if (!cholmod_solve2(CHOLMOD_DLt, h->L, h->x, NULL, &h->z, NULL, &h->y, &h->e, &h->cm))
        return h->cm.status ? h->cm.status : TDEM_BAD_ARG;
    const int *perm = h->L->Perm;
    const double *z = h->z->x;
    for (int k = 0; k < h->n; k++) out[perm[k]] = z[k];
    return status(h);
}

/* The forward solution x (permuted ordering), copied to out. */
int tdem_forward(tdem_chol *h, double *out)
{
    if (h == NULL || h->x == NULL || out == NULL) return TDEM_BAD_ARG;
    memcpy(out, h->x->x, (size_t) h->n * sizeof(double));
    return 0;
}

/* Facts about the factor: 0 n, 1 nnz(L) (simplicial) or its supernodal size, 2 is_super,
 * 3 is_ll, 4 minor (the column where a factorization failed; n if it did not), 5 the updates
 * done by the one pass, 6 those done by CHOLMOD. */
long tdem_info(tdem_chol *h, int what)
{
    if (h == NULL || h->L == NULL) return -1;
    cholmod_factor *L = h->L;
    switch (what) {
        case 0: return (long) L->n;
        case 1: return L->is_super ? (long) L->xsize : (long) (L->nzmax);
        case 2: return L->is_super;
        case 3: return L->is_ll;
        case 4: return (long) L->minor;
        case 5: return h->calls[0];
        case 6: return h->calls[1];
        default: return -1;
    }
}
