/* A thin shim over the system libcholmod (SuiteSparse >= 5), loaded by tdem/solver.py with ctypes.
 *
 * It owns one cholmod_common and one factor of an SPD matrix A (P A P' = L D L'), and, when
 * tracked, the forward solution x of L x = P b. A rank-k update/downdate of A goes through
 * cholmod_updown_solve, which updates x (with a sparse change of b) in the same pass over the
 * columns of L that the update already touches; the solution of A u = b is then the back solve
 * u = P' (D L')^-1 x alone (cholmod_solve2 with CHOLMOD_DLt).
 *
 * Every function returns 0 on success, TDEM_BAD_ARG for an argument it refuses (checked
 * before CHOLMOD sees it), or CHOLMOD's status (negative: an error, positive: a warning such
 * as CHOLMOD_NOT_POSDEF). Built by tools/setup.sh. */
#include <stdlib.h>
#include <string.h>
#include <cholmod.h>

#define TDEM_BAD_ARG (-100)

typedef struct {
    cholmod_common cm;
    cholmod_factor *L;
    cholmod_dense *x;        /* tracked forward solution (permuted ordering), or NULL */
    cholmod_dense *db;       /* n x 1 change of b, zero between calls */
    cholmod_dense *tmp, *z, *y, *e;    /* cholmod_solve2 outputs and workspace */
    int *iperm;              /* iperm[Perm[k]] = k */
    int n;
} tdem_chol;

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
    h->iperm = NULL;
    h->n = 0;
}

tdem_chol *tdem_new(void)
{
    tdem_chol *h = calloc(1, sizeof(tdem_chol));
    if (h == NULL) return NULL;
    cholmod_start(&h->cm);
    h->cm.print = 0;         /* errors come back as status codes, never printed */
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
    cholmod_sparse *cs = cholmod_allocate_sparse((size_t) h->n, (size_t) ncol,
                                                 (size_t) nrows * ncol, 1, 1, 0,
                                                 CHOLMOD_REAL, &h->cm);
    if (order == NULL || cs == NULL) { free(order); return CHOLMOD_OUT_OF_MEMORY; }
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
 * 3 is_ll, 4 minor (the column where a factorization failed; n if it did not). */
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
        default: return -1;
    }
}
