/* A thin shim over the system libcholmod (SuiteSparse >= 5), loaded by tdem/solver.py with ctypes.
 *
 * It owns one cholmod_common and one factor of an SPD matrix A (P A P' = L D L'), and, when
 * tracked, the forward solution x of L x = P b. A rank-k update/downdate of A goes through
 * cholmod_updown_solve, which updates x (with a sparse change of b) in the same pass over the
 * columns of L that the update already touches; the solution of A u = b is then the back solve
 * u = P' (D L')^-1 x alone: CHOLMOD's own arithmetic (bitwise its cholmod_solve2 with
 * CHOLMOD_DLt), on two threads over disjoint subtrees of the elimination tree where L is large
 * (``back_solve`` below).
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
 * The one pass's row loop runs in SIMD where the CPU has it (AVX-512: 8 rows of a path column
 * at once, AVX2: 4; chosen at run time, tdem_simd), each lane doing the scalar loop's very
 * multiplies and adds in its order (no fused multiply-add: built with -ffp-contract=off), so the
 * factor is bitwise the scalar loop's; its workspace is slot-major, so a run of consecutive
 * rows loads each slot as one vector. tdem_updown_many takes several updates in turn (the
 * beams of a batch), one by one or in one pass over the union of their paths
 * (tdem_batch_groups), bitwise the same either way.
 *
 * Every function returns 0 on success, TDEM_BAD_ARG for an argument it refuses (checked
 * before CHOLMOD sees it), or CHOLMOD's status (negative: an error, positive: a warning such
 * as CHOLMOD_NOT_POSDEF). Built by tools/setup.sh. */
#define _GNU_SOURCE
#include <dirent.h>
#include <fcntl.h>
#include <stdio.h>
#include <math.h>
#include <pthread.h>
#include <sched.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <cholmod.h>
#if defined(__x86_64__) || defined(__i386__)
#define cpu_relax() __builtin_ia32_pause()
#else
#define cpu_relax() ((void) 0)
#endif
/* the SIMD row loops: x86 only (-DTDEM_NO_SIMD: the scalar loop alone, as elsewhere) */
#if (defined(__x86_64__) || defined(__i386__)) && !defined(TDEM_NO_SIMD)
#include <immintrin.h>
#define TDEM_X86 1
#else
#define TDEM_X86 0
#endif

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
    double *w;               /* onepass workspace: RANK_MAX slots of n (slot-major), zero
                              * between calls */
    int *mark, stamp;        /* onepass: the pattern check of the path's first column */
    int sorted;              /* onepass: rows sorted in every column of L (-1: not known) */
    long calls[2];           /* updates done by onepass, by CHOLMOD */
    struct backplan *plan;   /* the two-thread back solve's split of the etree, or NULL */
    int planned;             /* plan made (or found not worth making) for the current pattern */
    int serial_back;         /* 1: the back solve on one thread whatever the plan */
    int any_load;            /* 1: the second thread even when no core is free for it */
    int simd;                /* onepass row loops: 0 scalar, 1 AVX2, 2 AVX-512 (as the CPU has) */
    double *wm;              /* batched onepass workspace: GROUPS_MAX single-update workspaces
                              * (RANK_MAX slots of n each), zero between calls */
    void *wm_base;           /* its allocation (wm aligned to 64 bytes in it) */
    int groups;              /* groups per batched pass, 1 to GROUPS_MAX (1, the default: one
                              * by one; see tdem_batch_groups) */
} tdem_chol;

#define RANK_MAX 8
#define GROUPS_MAX 8             /* updates (groups of columns of C) in one batched pass */

static int status(tdem_chol *h) { return h->cm.status == CHOLMOD_OK ? 0 : h->cm.status; }

/* ---- the back solve (D L') z = x of the simplicial L D L', on one or two threads.
 *
 * Column by column from the last: z_j = x_j / d_j - sum over the rows i > j of column j of
 * l_ij z_i, in CHOLMOD's own arithmetic (its ldl_dltsolve_1: a run of up to three columns that
 * form a chain of the same pattern is done in one sweep over their rows, in the same grouping),
 * so the result is bitwise CHOLMOD's. Each z_j needs only the z of its ancestors in the
 * elimination tree, so disjoint subtrees are independent. The plan gives thread B a set of
 * whole subtrees hanging off the heavy path (the path from the root that always goes to the
 * child with the most entries below it), about half of the entries, each rooted at the head of
 * one of CHOLMOD's runs; thread A (the caller) does every other run. Both go from the last
 * column to the first; B starts a subtree only when A has finished the subtree's parent (A
 * never waits: no ancestor of its columns is B's). Every run is the same arithmetic on
 * whichever thread, so the result does not depend on the split or on the timing. */
#ifndef BACK_PARALLEL_MIN
#define BACK_PARALLEL_MIN 2000000L  /* entries of L from which the back solve takes two threads */
#endif

/* Waits between the two threads. The caller's thread (A) never waits for the second (B) except
 * for one unit of work that B has claimed and is doing: whatever B has not claimed when A gets to
 * it, A does itself (work is claimed by compare-and-swap on a counter). B waits for A's progress
 * with a spin, then yields its core, and gives up once A has made no progress for WAIT_GIVE_UP_NS
 * (A then does B's share): so on oversubscribed cores, where either thread may wait a time slice for the
 * scheduler, an update or a back solve costs at most what one thread costs, plus one unit. */
#define WAIT_GIVE_UP_NS 5000000L     /* 5 ms */

static long now_ns(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (long) t.tv_sec * 1000000000L + t.tv_nsec;
}

/* Spin-then-yield until cond; with give_up, return 0 once WAIT_GIVE_UP_NS pass without cond
 * and without any change of ``watch`` (the other thread's progress). */
#define WAIT_FOR(cond, watch, give_up, ok) do { \
        long t0_ = 0; \
        int seen_ = (watch); \
        (ok) = 1; \
        for (int spin_ = 0; !(cond); spin_++) { \
            if (spin_ < 2000) { cpu_relax(); continue; } \
            sched_yield(); \
            if (!(give_up)) continue; \
            int now_ = (watch); \
            if (now_ != seen_) { seen_ = now_; t0_ = 0; continue; } \
            if (t0_ == 0) t0_ = now_ns(); \
            else if (now_ns() - t0_ > WAIT_GIVE_UP_NS) { (ok) = 0; break; } \
        } \
    } while (0)

static inline int load_acq(const int *v) { return __atomic_load_n(v, __ATOMIC_ACQUIRE); }
static inline void store_rel(int *v, int x) { __atomic_store_n(v, x, __ATOMIC_RELEASE); }
static inline int claim_one(int *next, int k)      /* B: unit k, if A has not taken it */
{
    return __atomic_compare_exchange_n(next, &k, k + 1, 0, __ATOMIC_ACQ_REL, __ATOMIC_ACQUIRE);
}
static int claim_rest(int *next, int end)         /* A: every unit from the returned one on */
{
    int k = load_acq(next);
    while (k < end &&
           !__atomic_compare_exchange_n(next, &k, end, 0, __ATOMIC_ACQ_REL, __ATOMIC_ACQUIRE)) {}
    return k;
}

/* One column of a shared path: its place in L, B's first row position s (rows >= the split
 * row R), and the pivot's scalars that the rows need. */
struct pcol {
    int j, p, len, s;
    double g[8], wj[8], xo, xn;
};

struct backplan {
    int *runs_a, *runs_b;    /* each thread's runs: their last (head) column, from the last */
    int *wait_b;             /* for each of B's runs: A's column it waits for, or -1 */
    int na, nb;
    char *size;              /* size[j]: 1-3 if column j heads a run of that many columns */
    pid_t pid;               /* the process whose thread this is (none after a fork) */
    int started;
    pthread_t thread;
    pthread_mutex_t mu;
    pthread_cond_t cv;
    int job, quit;           /* job: 1 a back solve, 2 a path; set by A only while B is idle (0),
                              * cleared by B when it leaves the job */
    /* the job's units: B's runs (back solve) or B's rows of the path's columns (path); next: the
     * first unit not yet claimed, done: the units finished by B, in order */
    int next, done, units;
    const cholmod_factor *L;
    double *z;
    int progress;            /* back solve: A has finished every one of its columns >= progress */
    /* the one-pass update's path (job 2): A publishes column k's scalars in q[k], then sets
     * pub = k + 1; B does the rows >= R of the columns below the split */
    struct pcol *q;
    int qcap, pub, ncol, simd;
    double *Lx, *w;
    size_t ld;               /* the workspace's slot length (n) */
    const int *Li;
    long split;              /* paths split between the threads (whoever did B's share) */
    long shared;             /* path columns whose rows B did */
    long busy;               /* jobs not given to B because it was still leaving the last one */
    long loaded;             /* jobs not given to B because no core was free for it */
};

/* The run CHOLMOD's ldl_dltsolve_1 takes at column j (1, 2 or 3 columns: j, j-1, j-2). */
static inline int run_size(const int *Lp, const int *Li, const int *Lnz, int j)
{
    int lnz = Lnz[j];
    if (j < 4 || lnz != Lnz[j - 1] - 1 || Li[Lp[j - 1] + 1] != j) return 1;
    if (lnz != Lnz[j - 2] - 2 || Li[Lp[j - 2] + 2] != j) return 2;
    return 3;
}

/* One run headed by column j, in place on X (x on entry, z once done): ldl_dltsolve_1's. */
static inline void back_run(const int *Lp, const int *Li, const int *Lnz, const double *Lx,
                            double *X, int j, int size)
{
    int p = Lp[j], pend = p + Lnz[j];
    if (size == 1) {
        double y = X[j];
        double d = Lx[p];
        y /= d;
        for (p++; p < pend; p++) y -= Lx[p] * X[Li[p]];
        X[j] = y;
    } else if (size == 2) {
        double y[2], t, d[2];
        int q = Lp[j - 1];
        d[0] = Lx[p];
        d[1] = Lx[q];
        t = Lx[q + 1];
        y[0] = X[j] / d[0];
        y[1] = X[j - 1] / d[1];
        for (p++, q += 2; p < pend; p++, q++) {
            int i = Li[p];
            y[0] -= Lx[p] * X[i];
            y[1] -= Lx[q] * X[i];
        }
        y[1] -= t * y[0];
        X[j] = y[0];
        X[j - 1] = y[1];
    } else {
        double y[3], t[3], d[3];
        int q = Lp[j - 1], r = Lp[j - 2];
        d[0] = Lx[p];
        d[1] = Lx[q];
        d[2] = Lx[r];
        t[0] = Lx[q + 1];
        t[1] = Lx[r + 1];
        t[2] = Lx[r + 2];
        y[0] = X[j] / d[0];
        y[1] = X[j - 1] / d[1];
        y[2] = X[j - 2] / d[2];
        for (p++, q += 2, r += 3; p < pend; p++, q++, r++) {
            int i = Li[p];
            y[0] -= Lx[p] * X[i];
            y[1] -= Lx[q] * X[i];
            y[2] -= Lx[r] * X[i];
        }
        y[1] -= t[0] * y[0];
        y[2] -= t[2] * y[0] + t[1] * y[1];
        X[j - 2] = y[2];
        X[j - 1] = y[1];
        X[j] = y[0];
    }
}

/* B's side of a back solve: its runs in order, each claimed once A has done the column it
 * waits for; it leaves when A has taken the rest or A made no progress for WAIT_GIVE_UP_NS. */
static void back_b(struct backplan *pl)
{
    const cholmod_factor *L = pl->L;
    const int *Lp = L->p, *Li = L->i, *Lnz = L->nz;
    const double *Lx = L->x;
    for (int k = load_acq(&pl->next); k < pl->units; k = load_acq(&pl->next)) {
        int w = pl->wait_b[k], ok;
        if (w >= 0) {
            WAIT_FOR(load_acq(&pl->progress) <= w || load_acq(&pl->next) != k, load_acq(&pl->progress), 1, ok);
            if (!ok) return;
        }
        if (!claim_one(&pl->next, k)) return;
        int j = pl->runs_b[k];
        back_run(Lp, Li, Lnz, Lx, pl->z, j, pl->size[j]);
        store_rel(&pl->done, k + 1);
    }
}

static void path_b(struct backplan *pl);
static int simd_supported(void);

static void *back_worker(void *arg)
{
    struct backplan *pl = arg;
    pthread_mutex_lock(&pl->mu);
    for (;;) {
        while (!pl->job && !pl->quit) pthread_cond_wait(&pl->cv, &pl->mu);
        if (pl->quit) break;
        int job = pl->job;
        pthread_mutex_unlock(&pl->mu);
        if (job == 2) path_b(pl); else back_b(pl);
        pthread_mutex_lock(&pl->mu);
        pl->job = 0;
    }
    pthread_mutex_unlock(&pl->mu);
    return NULL;
}

/* The first number of the 4th field of /proc/loadavg: the machine's runnable threads now. */
static int runnable_now(void)
{
    char buf[256];
    int fd = open("/proc/loadavg", O_RDONLY | O_CLOEXEC);
    if (fd < 0) return -1;
    ssize_t got = read(fd, buf, sizeof buf - 1);
    close(fd);
    if (got <= 0) return -1;
    buf[got] = 0;
    char *s = buf;                           /* "0.52 0.58 0.59 2/311 12345" */
    for (int f = 0; f < 3 && s; f++) { s = strchr(s, ' '); if (s) s++; }
    return s ? atoi(s) : -1;
}

/* This process's threads that are runnable now (state R in /proc/self/task/<tid>/stat). */
static int own_runnable(void)
{
    DIR *dir = opendir("/proc/self/task");
    if (dir == NULL) return 1;
    int count = 0;
    for (struct dirent *e; (e = readdir(dir)) != NULL; ) {
        if (e->d_name[0] == '.') continue;
        char path[300], buf[512];
        snprintf(path, sizeof path, "/proc/self/task/%s/stat", e->d_name);
        int fd = open(path, O_RDONLY | O_CLOEXEC);
        if (fd < 0) continue;
        ssize_t got = read(fd, buf, sizeof buf - 1);
        close(fd);
        if (got <= 0) continue;
        buf[got] = 0;
        char *close_paren = strrchr(buf, ')');  /* "tid (comm) S ...": comm may hold spaces */
        if (close_paren && close_paren[1] == ' ' && close_paren[2] == 'R') count++;
    }
    closedir(dir);
    return count;
}

/* Whether a core is free for a second thread now: fewer runnable threads of other processes
 * (the kernel's count in /proc/loadavg less this process's own, which are about to wait, such
 * as Taichi's pool after a kernel) than cores this process may use. The count is a snapshot:
 * a thread that is waking or falling asleep may be counted, so one other thread is tolerated
 * (on 2 cores, a second busy process turns the second thread off). Where no core is free, the
 * second thread would only wait for the scheduler; where the counts cannot be read, a core is
 * taken as free (the bounded waits still hold). */
static int core_free(void)
{
    static int cores = 0;
    if (cores == 0) {
        cpu_set_t set;
        cores = sched_getaffinity(0, sizeof set, &set) == 0 ? CPU_COUNT(&set) : 1;
    }
    if (cores < 2) return 0;
    int all = runnable_now();
    if (all < 0 || all < cores) return 1;    /* this thread among them: one core left */
    return all - own_runnable() < cores;
}

/* For the tests and benchmarks: core_free() now, and the two counts it reads. */
int tdem_core_free(int *all, int *own)
{
    if (all) *all = runnable_now();
    if (own) *own = own_runnable();
    return core_free();
}

/* Give B a job of ``units`` units (the job's other fields set by the caller beforehand only
 * matter once B takes it). Returns 0, and gives nothing, where no core is free for B (unless
 * any_load) or while B is still leaving its last job (not yet scheduled since): the caller then
 * does all the work itself. */
static int dispatch(struct backplan *pl, int job, int units, int any_load)
{
    if (!any_load && !core_free()) {
        pl->loaded++;
        return 0;
    }
    pthread_mutex_lock(&pl->mu);
    int idle = pl->job == 0;
    if (idle) {
        pl->next = pl->done = pl->pub = 0;
        pl->units = units;
        pl->job = job;
        pthread_cond_signal(&pl->cv);
    } else {
        pl->busy++;
    }
    pthread_mutex_unlock(&pl->mu);
    return idle;
}

/* A, its own share done: the units before ``end`` that B has not claimed, once B has finished
 * those it claimed; returns the first unit that is A's (``end`` if B did them all). */
static int take_rest(struct backplan *pl, int end)
{
    int k = claim_rest(&pl->next, end), ok;
    WAIT_FOR(load_acq(&pl->done) >= k, 0, 0, ok);
    (void) ok;
    pl->done = end;          /* A's from k on: B waits on nothing before end any more */
    return k;
}

static void plan_free(tdem_chol *h)
{
    struct backplan *pl = h->plan;
    h->planned = 0;
    if (pl == NULL) return;
    if (pl->started && pl->pid == getpid()) {
        pthread_mutex_lock(&pl->mu);
        pl->quit = 1;
        pthread_cond_signal(&pl->cv);
        pthread_mutex_unlock(&pl->mu);
        pthread_join(pl->thread, NULL);
    }
    if (pl->started) {
        pthread_mutex_destroy(&pl->mu);
        pthread_cond_destroy(&pl->cv);
    }
    free(pl->runs_a);
    free(pl->runs_b);
    free(pl->wait_b);
    free(pl->size);
    free(pl->q);
    free(pl);
    h->plan = NULL;
}

/* Mark B's subtrees for a share of ``target`` entries: going down the heavy path, every lighter
 * child subtree (rooted at the head of a run) that still fits. */
static void split(int n, const int *head, const int *next, const long *work, const char *size,
                  int *stack, char *is_b, long target)
{
    memset(is_b, 0, (size_t) n);
    long wb = 0;
    for (int v = n; wb < target; ) {
        int big = -1;
        for (int c = head[v]; c >= 0; c = next[c]) if (big < 0 || work[c] > work[big]) big = c;
        if (big < 0) break;
        for (int c = head[v]; c >= 0; c = next[c])
            if (c != big && size[c] && wb + work[c] <= target) {
                wb += work[c];
                int top = 0;
                stack[top++] = c;
                while (top) {
                    int u = stack[--top];
                    is_b[u] = 1;
                    for (int d = head[u]; d >= 0; d = next[d]) stack[top++] = d;
                }
            }
        v = big;
    }
}

/* The split's finish time in entries: A does its runs from the last; B does its own, each
 * subtree once A has done the subtree's parent. */
static long simulate(int n, const int *Lnz, const int *parent, const char *size,
                     const char *is_b, long *done)
{
    long ta = 0, tb = 0;
    for (int j = n - 1; j >= 0; j--) {
        if (!size[j] || is_b[j]) continue;
        for (int c = j; c > j - size[j]; c--) ta += Lnz[c];
        for (int c = j; c > j - size[j]; c--) done[c] = ta;
    }
    for (int j = n - 1; j >= 0; j--) {
        if (!size[j] || !is_b[j]) continue;
        if (parent[j] < n && !is_b[parent[j]] && done[parent[j]] > tb) tb = done[parent[j]];
        for (int c = j; c > j - size[j]; c--) tb += Lnz[c];
    }
    return ta > tb ? ta : tb;
}

/* The split (NULL when L is too small or no split helps; the solve is then serial). */
static struct backplan *plan_make(const cholmod_factor *L)
{
    int n = (int) L->n;
    const int *Lp = L->p, *Li = L->i, *Lnz = L->nz;
    long total = 0;
    int *parent = malloc((size_t) n * sizeof(int)), *stack = malloc((size_t) n * sizeof(int));
    int *head = malloc((size_t) (n + 1) * sizeof(int)), *next = malloc((size_t) n * sizeof(int));
    long *work = malloc((size_t) (n + 1) * sizeof(long)), *done = malloc((size_t) n * sizeof(long));
    char *is_b = calloc((size_t) n, 1);
    struct backplan *pl = calloc(1, sizeof *pl);
    if (!parent || !stack || !head || !next || !work || !done || !is_b || !pl) goto fail;
    for (int j = 0; j < n; j++) {          /* the etree: the smallest row below the diagonal */
        int par = n;                         /* n: the virtual root of the forest */
        for (int p = Lp[j] + 1; p < Lp[j] + Lnz[j]; p++) if (Li[p] < par) par = Li[p];
        if (par <= j) goto fail;             /* not a factor's pattern: stay serial */
        parent[j] = par;
        work[j] = Lnz[j];
        total += Lnz[j];
    }
    if (total < BACK_PARALLEL_MIN) goto fail;
    pl->size = calloc((size_t) n, 1);
    if (!pl->size) goto fail;
    for (int j = n - 1; j >= 0; ) {        /* CHOLMOD's runs, from the last column */
        int g = run_size(Lp, Li, Lnz, j);
        pl->size[j] = (char) g;
        j -= g;
    }
    work[n] = 0;
    for (int j = 0; j <= n; j++) head[j] = -1;
    for (int j = n - 1; j >= 0; j--) { next[j] = head[parent[j]]; head[parent[j]] = j; }
    for (int j = 0; j < n; j++) work[parent[j]] += work[j];   /* parent > j: bottom-up */
    /* B's share: the split whose simulated finish (time = entries; B waits for A as the solve
     * will) is the earliest, over targets from 1/8 to 1/2 of the entries */
    long best_t = total, best_target = 0;
    for (int k = 0; k <= 8; k++) {
        long target = total / 8 + (long) k * (total / 2 - total / 8) / 8;
        split(n, head, next, work, pl->size, stack, is_b, target);
        long t = simulate(n, Lnz, parent, pl->size, is_b, done);
        if (t < best_t) { best_t = t; best_target = target; }
    }
    if (best_t > total - total / 10) goto fail;   /* under 10 % saved: not worth a thread */
    split(n, head, next, work, pl->size, stack, is_b, best_target);
    int na = 0, nb = 0;
    for (int j = 0; j < n; j++) if (pl->size[j]) { if (is_b[j]) nb++; else na++; }
    pl->runs_a = malloc((size_t) na * sizeof(int));
    pl->runs_b = malloc((size_t) nb * sizeof(int));
    pl->wait_b = malloc((size_t) nb * sizeof(int));
    if (!pl->runs_a || !pl->runs_b || !pl->wait_b) goto fail;
    int ka = 0, kb = 0;
    for (int j = n - 1; j >= 0; j--) {
        if (!pl->size[j]) continue;
        if (is_b[j]) {
            pl->runs_b[kb] = j;
            pl->wait_b[kb++] = (parent[j] < n && !is_b[parent[j]]) ? parent[j] : -1;
        } else {
            pl->runs_a[ka++] = j;
        }
    }
    pl->na = na;
    pl->nb = nb;
    free(parent); free(stack); free(head); free(next); free(work); free(done); free(is_b);
    return pl;
fail:
    free(parent); free(stack); free(head); free(next); free(work); free(done); free(is_b);
    if (pl) { free(pl->runs_a); free(pl->runs_b); free(pl->wait_b); free(pl->size); free(pl); }
    return NULL;
}

/* z = (D L')^-1 x, on two threads where the plan allows. */
static void back_solve(tdem_chol *h, const double *x, double *z)
{
    const cholmod_factor *L = h->L;
    const int *Lp = L->p, *Li = L->i, *Lnz = L->nz;
    const double *Lx = L->x;
    int n = (int) L->n;
    memcpy(z, x, (size_t) n * sizeof(double));
    struct backplan *pl = h->serial_back ? NULL : h->plan;
    if (pl != NULL && pl->started && pl->pid != getpid()) pl = NULL;   /* a forked child */
    if (pl != NULL && !pl->started) {
        pthread_mutex_init(&pl->mu, NULL);
        pthread_cond_init(&pl->cv, NULL);
        pl->started = 1;
        pl->pid = getpid();
        if (pthread_create(&pl->thread, NULL, back_worker, pl) != 0) {
            pl->pid = -1;                    /* no thread: serial from now on */
            pl = NULL;
        }
    }
    if (pl == NULL) {
        for (int j = n - 1; j >= 0; ) {
            int g = run_size(Lp, Li, Lnz, j);
            back_run(Lp, Li, Lnz, Lx, z, j, g);
            j -= g;
        }
        return;
    }
    pl->L = L;
    pl->z = z;
    pl->progress = n;
    int given = dispatch(pl, 1, pl->nb, h->any_load);
    for (int k = 0; k < pl->na; k++) {
        int j = pl->runs_a[k], g = pl->size[j];
        back_run(Lp, Li, Lnz, Lx, z, j, g);
        if (given) store_rel(&pl->progress, j - g + 1);
    }
    for (int k = given ? take_rest(pl, pl->nb) : 0; k < pl->nb; k++) {
        int j = pl->runs_b[k];
        back_run(Lp, Li, Lnz, Lx, z, j, pl->size[j]);
    }
}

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
    free(h->wm_base);
    h->wm = NULL;
    h->wm_base = NULL;
    free(h->mark);
    plan_free(h);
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
    h->simd = simd_supported();
    h->groups = 1;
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

/* ---- CHOLMOD's OpenMP regions under OMP_NUM_THREADS=1.
 *
 * CHOLMOD's supernodal factorization runs some loops (clearing and assembling supernodes) in
 * OpenMP regions of a fixed CHOLMOD_OMP_NUM_THREADS (4) threads, whatever OMP_NUM_THREADS says.
 * Where OpenMP's own setting is one thread (omp_get_max_threads() == 1), these calls run with
 * no active parallel region allowed (max-active-levels 0, restored after): the same loops on
 * the calling thread. Each of those loops writes distinct entries, so the factor is bitwise
 * the same on any number of threads. The OpenMP routines are weak references: a CHOLMOD built
 * without OpenMP brings no libgomp, and then nothing is done. */
extern int omp_get_max_threads(void) __attribute__((weak));
extern int omp_get_max_active_levels(void) __attribute__((weak));
extern void omp_set_max_active_levels(int) __attribute__((weak));

static int serial_begin(void)
{
    if (!omp_get_max_threads || !omp_get_max_active_levels || !omp_set_max_active_levels ||
        omp_get_max_threads() != 1)
        return -1;
    int levels = omp_get_max_active_levels();
    omp_set_max_active_levels(0);
    return levels;
}

static void serial_end(int levels)
{
    if (levels >= 0) omp_set_max_active_levels(levels);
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
    int levels = serial_begin();
    h->L = cholmod_analyze(&a, &h->cm);
    if (h->L != NULL) cholmod_factorize(&a, h->L, &h->cm);
    serial_end(levels);
    if (h->L == NULL) return h->cm.status ? h->cm.status : TDEM_BAD_ARG;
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
    /* packed: CHOLMOD's unpacked conversion leaves room after each column for fill-in that the
     * one pass never needs (a fifth of L's memory on a 3D lattice); CHOLMOD's own updates that
     * do need new entries reallocate the column */
    int levels = serial_begin();
    cholmod_change_factor(CHOLMOD_REAL, 0, 0, 1, 0, h->L, &h->cm);
    serial_end(levels);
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
 * The workspace is slot-major: slot r (r < k: w_i's entries; ACC: acc_i) of row i at
 * w[r n + i], so that a run of consecutive rows of a path column (most of a 3D path's entries:
 * its dense separator columns) has each slot in one vector. (Row-major, each row's 8 slots in
 * one cache line, was about 1.2x slower: the SIMD loops then spent most of their time
 * transposing 8 x 8 blocks in registers. Tried and not kept, no faster here: CHOLMOD's blocks
 * of up to 4 path columns with nested patterns done in one sweep of their rows, and the step
 * written as l = c l + g w with one multiply-add on the chain through l.) */
#define ACC (RANK_MAX - 1)

/* The diagonal of path column j: d_j, the g_r of the k steps, w_j saved and cleared, and x_j
 * (xo old, returned xn new). w: the group's workspace (slot r of row i at w[r ld + i]). */
static inline __attribute__((always_inline)) int pivot_at(
    int j, int ncol, double sigma, const int *Lp, double *Lx, double *x, double *w, size_t ld,
    double *alpha, double *g, double *wj, double *xo, double *xn)
{
    int bad = 0;
    double d = Lx[Lp[j]];
#pragma GCC unroll 8
    for (int r = 0; r < ncol; r++) {
        double pj = w[r * ld + j], an = alpha[r] + sigma * pj * pj / d;
        if (!(an > 0.0)) bad = 1;
        double dn = d * an / alpha[r];
        g[r] = sigma * pj / (dn * alpha[r]);
        alpha[r] = an;
        d = dn;
        wj[r] = pj;
        w[r * ld + j] = 0.0;
    }
    if (!(d > 0.0)) bad = 1;
    Lx[Lp[j]] = d;
    *xo = x[j];
    *xn = *xo + w[ACC * ld + j];
    w[ACC * ld + j] = 0.0;
    x[j] = *xn;
    return bad;
}

/* Entry q of path column j (row i): the k steps on l_ij and w_i, and its share of acc_i. */
#define STEP(q, i, wj, g, xo, xn) do { \
        double l = Lx[q], lo = l; \
        _Pragma("GCC unroll 8") \
        for (int r = 0; r < ncol; r++) { \
            double *wr = w + (size_t) r * ld + (i); \
            *wr -= (wj)[r] * l; \
            l += (g)[r] * *wr; \
        } \
        Lx[q] = l; \
        w[ACC * ld + (i)] += lo * (xo) - l * (xn); \
    } while (0)

/* Rows [q0, q1) of a path column: the k steps (STEP) for each; rows are distinct, so two
 * threads can share a column by rows with the same arithmetic per row. */
static inline __attribute__((always_inline)) void scalar_rows(
    int q0, int q1, int ncol, const int *Li, double *Lx, double *w, size_t ld, const double *wj,
    const double *g, double xo, double xn)
{
    for (int q = q0; q < q1; q++) STEP(q, Li[q], wj, g, xo, xn);
}

/* ---- the same row loop in SIMD: 4 rows of a column at once (AVX2) or 8 (AVX-512), lane t
 * doing row t with the scalar loop's very operations in the very same order (a multiply, then
 * an add or a subtract: no fused multiply-add, and the file is built with -ffp-contract=off),
 * so the factor is bitwise the scalar one. The workspace is slot-major (slot r of every row,
 * then slot r + 1), and the rows of a path column mostly come in runs of consecutive rows
 * (about 94 % of a 3D path's entries lie in runs of 8): such a block's slot r is one vector
 * load and store. Other blocks are gathered and scattered (AVX-512) or done by the scalar step
 * (AVX2, which has no scatter). Chosen at run time (``tdem_simd``): any x86-64 runs the shim,
 * and a CPU without AVX2 (or another architecture) takes the scalar loop. */

/* One group's columns on a path column (the batched pass has one per beam): its workspace (at
 * w + off), its rank k, the pivot's scalars. */
struct act {
    size_t off;
    int k;
    double wj[RANK_MAX], g[RANK_MAX], xo, xn;
};

#if TDEM_X86
#define AVX2_FN __attribute__((target("avx2")))

/* One group (rank k, constant where inlined) on rows [q0, q1): 4 consecutive rows at a time,
 * the rest by the scalar step. */
static inline __attribute__((always_inline, target("avx2"))) void avx2_rows_k(
    int q0, int q1, int k, const int *Li, double *Lx, double *w, size_t ld, const double *wj,
    const double *g, double xo, double xn)
{
    int q = q0, ncol = k;
    while (q + 4 <= q1) {
        int i0 = Li[q];
        if (Li[q + 3] - i0 != 3) {              /* not 4 consecutive rows: one by the scalar step */
            STEP(q, i0, wj, g, xo, xn);
            q++;
            continue;
        }
        __m256d L = _mm256_loadu_pd(Lx + q), lo = L;
#pragma GCC unroll 8
        for (int r = 0; r < k; r++) {
            double *wr = w + (size_t) r * ld + i0;
            __m256d W = _mm256_sub_pd(_mm256_loadu_pd(wr), _mm256_mul_pd(_mm256_set1_pd(wj[r]), L));
            L = _mm256_add_pd(L, _mm256_mul_pd(_mm256_set1_pd(g[r]), W));
            _mm256_storeu_pd(wr, W);
        }
        double *wa = w + ACC * ld + i0;
        _mm256_storeu_pd(wa, _mm256_add_pd(_mm256_loadu_pd(wa),
                         _mm256_sub_pd(_mm256_mul_pd(lo, _mm256_set1_pd(xo)),
                                       _mm256_mul_pd(L, _mm256_set1_pd(xn)))));
        _mm256_storeu_pd(Lx + q, L);
        q += 4;
    }
    for (; q < q1; q++) STEP(q, Li[q], wj, g, xo, xn);
}

AVX2_FN static void avx2_rows(int q0, int q1, int k, const int *Li, double *Lx, double *w,
                              size_t ld, const double *wj, const double *g, double xo,
                              double xn)
{
    switch (k) {        /* constant k: the loops over r unroll */
        case 1: avx2_rows_k(q0, q1, 1, Li, Lx, w, ld, wj, g, xo, xn); break;
        case 3: avx2_rows_k(q0, q1, 3, Li, Lx, w, ld, wj, g, xo, xn); break;
        case 6: avx2_rows_k(q0, q1, 6, Li, Lx, w, ld, wj, g, xo, xn); break;
        default: avx2_rows_k(q0, q1, k, Li, Lx, w, ld, wj, g, xo, xn);
    }
}

/* ---- the same in AVX-512: 8 rows at once; the rows past the last group of 8 by the AVX2
 * loop and the scalar step. */
#define AVX512_FN __attribute__((target("avx2,avx512f,avx512dq")))

static inline __attribute__((always_inline, target("avx2,avx512f,avx512dq"))) void avx512_rows_k(
    int q0, int q1, int k, const int *Li, double *Lx, double *w, size_t ld, const double *wj,
    const double *g, double xo, double xn)
{
    int q = q0;
    for (; q + 8 <= q1; q += 8) {
        int i0 = Li[q];
        __m512d L = _mm512_loadu_pd(Lx + q), lo = L;
        if (Li[q + 7] - i0 == 7) {              /* 8 consecutive rows (rows rise in a column) */
#pragma GCC unroll 8
            for (int r = 0; r < k; r++) {
                double *wr = w + (size_t) r * ld + i0;
                __m512d W = _mm512_sub_pd(_mm512_loadu_pd(wr),
                                          _mm512_mul_pd(_mm512_set1_pd(wj[r]), L));
                L = _mm512_add_pd(L, _mm512_mul_pd(_mm512_set1_pd(g[r]), W));
                _mm512_storeu_pd(wr, W);
            }
            double *wa = w + ACC * ld + i0;
            _mm512_storeu_pd(wa, _mm512_add_pd(_mm512_loadu_pd(wa),
                             _mm512_sub_pd(_mm512_mul_pd(lo, _mm512_set1_pd(xo)),
                                           _mm512_mul_pd(L, _mm512_set1_pd(xn)))));
        } else {                                /* 8 distinct rows: gathered, scattered */
            __m256i ix = _mm256_loadu_si256((const __m256i *) (Li + q));
#pragma GCC unroll 8
            for (int r = 0; r < k; r++) {
                double *wr = w + (size_t) r * ld;
                __m512d W = _mm512_sub_pd(_mm512_i32gather_pd(ix, wr, 8),
                                          _mm512_mul_pd(_mm512_set1_pd(wj[r]), L));
                L = _mm512_add_pd(L, _mm512_mul_pd(_mm512_set1_pd(g[r]), W));
                _mm512_i32scatter_pd(wr, ix, W, 8);
            }
            double *wa = w + ACC * ld;
            _mm512_i32scatter_pd(wa, ix, _mm512_add_pd(_mm512_i32gather_pd(ix, wa, 8),
                                 _mm512_sub_pd(_mm512_mul_pd(lo, _mm512_set1_pd(xo)),
                                               _mm512_mul_pd(L, _mm512_set1_pd(xn)))), 8);
        }
        _mm512_storeu_pd(Lx + q, L);
    }
    avx2_rows_k(q, q1, k, Li, Lx, w, ld, wj, g, xo, xn);
}

AVX512_FN static void avx512_rows(int q0, int q1, int k, const int *Li, double *Lx, double *w,
                                  size_t ld, const double *wj, const double *g, double xo,
                                  double xn)
{
    switch (k) {        /* constant k: the loops over r unroll */
        case 1: avx512_rows_k(q0, q1, 1, Li, Lx, w, ld, wj, g, xo, xn); break;
        case 3: avx512_rows_k(q0, q1, 3, Li, Lx, w, ld, wj, g, xo, xn); break;
        case 6: avx512_rows_k(q0, q1, 6, Li, Lx, w, ld, wj, g, xo, xn); break;
        default: avx512_rows_k(q0, q1, k, Li, Lx, w, ld, wj, g, xo, xn);
    }
}

/* The row loops this CPU runs: 2 AVX-512 (F and DQ), 1 AVX2, 0 scalar only. */
static int simd_supported(void)
{
    __builtin_cpu_init();
    if (__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq")) return 2;
    return __builtin_cpu_supports("avx2") ? 1 : 0;
}
#else
static int simd_supported(void) { return 0; }
#endif

/* Rows [q0, q1) of a path column, by the SIMD loop where simd (bitwise the scalar one). */
static inline __attribute__((always_inline)) void path_rows(
    int q0, int q1, int ncol, const int *Li, double *Lx, double *w, size_t ld, const double *wj,
    const double *g, double xo, double xn, int simd)
{
#if TDEM_X86
    if (simd == 2) { avx512_rows(q0, q1, ncol, Li, Lx, w, ld, wj, g, xo, xn); return; }
    if (simd == 1) { avx2_rows(q0, q1, ncol, Li, Lx, w, ld, wj, g, xo, xn); return; }
#else
    (void) simd;
#endif
    scalar_rows(q0, q1, ncol, Li, Lx, w, ld, wj, g, xo, xn);
}

/* A path is shared between the threads from this many entries of L on its columns. */
#ifndef PATH_PARALLEL_MIN
#define PATH_PARALLEL_MIN 1000000L
#endif

static inline __attribute__((always_inline)) void rows_of(
    const struct pcol *c, int q0, int ncol, const int *Li, double *Lx, double *w, size_t ld,
    int simd)
{
    switch (ncol) {     /* constant ncol: the loops over r unroll */
        case 1: path_rows(q0, c->p + c->len, 1, Li, Lx, w, ld, c->wj, c->g, c->xo, c->xn, simd); break;
        case 3: path_rows(q0, c->p + c->len, 3, Li, Lx, w, ld, c->wj, c->g, c->xo, c->xn, simd); break;
        case 6: path_rows(q0, c->p + c->len, 6, Li, Lx, w, ld, c->wj, c->g, c->xo, c->xn, simd); break;
        default: path_rows(q0, c->p + c->len, ncol, Li, Lx, w, ld, c->wj, c->g, c->xo, c->xn, simd);
    }
}

/* B's side of a path: the rows >= R of each column below the split, in column order, each
 * column claimed once A has published its pivot. */
static void path_b(struct backplan *pl)
{
    for (int k = load_acq(&pl->next); k < pl->units; k = load_acq(&pl->next)) {
        int ok;
        WAIT_FOR(load_acq(&pl->pub) > k || load_acq(&pl->next) != k, load_acq(&pl->pub), 1, ok);
        if (!ok || !claim_one(&pl->next, k)) return;
        rows_of(&pl->q[k], pl->q[k].s, pl->ncol, pl->Li, pl->Lx, pl->w, pl->ld, pl->simd);
        __atomic_fetch_add(&pl->shared, 1, __ATOMIC_RELAXED);
        store_rel(&pl->done, k + 1);
    }
}

/* The first position in [lo, hi) (rows in increasing order) whose row is >= r. */
static int lower_row(const int *Li, int lo, int hi, int r)
{
    while (lo < hi) {
        int mid = lo + (hi - lo) / 2;
        if (Li[mid] < r) lo = mid + 1; else hi = mid;
    }
    return lo;
}

/* Where to split the columns q[0..m) of a path (their entries: work): B takes the rows >= R =
 * q[K].j of the columns below K while A does the rest of them; the columns from K on (every row
 * of a path column is a later column of the path: its ancestors in the etree) are split again
 * the same way, or done by A alone. The K with the earliest estimated finish, max(A's rows, B's
 * rows) + half the rest (split again), the row counts estimated on at most 256 of the columns
 * below K; 0 when that saves under 15 %. */
static int path_split(const struct pcol *q, int m, const int *Li, long work)
{
    long best_t = work - work * 15 / 100, prefix = 0;
    int best_k = 0, k = 0;
    for (int f = 16; f < 64; f++) {          /* candidates: the prefix at f / 64 of the work */
        while (k < m - 1 && prefix < work / 64 * f) prefix += q[k++].len;
        if (k <= 0 || k >= m) continue;
        int r = q[k].j, stride = k / 256 + 1;
        long ta = 0, tb = 0;
        for (int c = 0; c < k; c += stride) {
            int s = lower_row(Li, q[c].p + 1, q[c].p + q[c].len, r);
            ta += s - q[c].p;                /* the diagonal (pivot) and the rows below R */
            tb += q[c].p + q[c].len - s;
        }
        long rest = work - prefix;
        long t = (ta > tb ? ta : tb) * stride + (rest >= PATH_PARALLEL_MIN / 2 ? rest / 2 : rest);
        if (t < best_t) { best_t = t; best_k = k; }
    }
    return best_k;
}

/* The path from column j for ncol columns, on this thread, carrying the steps' alpha (inlined
 * with a constant ncol, so that the loops over r unroll). sorted: every column's rows are in
 * increasing order, so the parent is the first row below the diagonal (else the smallest,
 * found on the way). */
static inline __attribute__((always_inline)) int serial_path(
    int j, int n, int ncol, double sigma, int sorted, const int *Lp, const int *Li,
    const int *Lnz, double *Lx, double *x, double *w, double *alpha, int simd)
{
    double g[RANK_MAX] = {0}, wj[RANK_MAX] = {0};
    int bad = 0;
    size_t ld = (size_t) n;
    while (j >= 0) {
        int p = Lp[j], len = Lnz[j];
        double xo, xn;
        bad |= pivot_at(j, ncol, sigma, Lp, Lx, x, w, ld, alpha, g, wj, &xo, &xn);
        if (sorted) {
            path_rows(p + 1, p + len, ncol, Li, Lx, w, ld, wj, g, xo, xn, simd);
            j = len > 1 ? Li[p + 1] : -1;
            continue;
        }
        int next = n;
        for (int q = p + 1; q < p + len; q++) {
            int i = Li[q];
            STEP(q, i, wj, g, xo, xn);
            if (i < next) next = i;
        }
        if (sorted) next = len > 1 ? Li[p + 1] : n;
        j = next < n ? next : -1;
    }
    return bad;
}

/* The head of a shared path, on A with B where B is idle: levels of columns [k0, K), each split
 * at R = q[K].j (path_split): A pivots each column, publishes it, does its rows < R, then, the
 * level's columns published, the shares B has not claimed. B claims column k's rows >= R once
 * A has published it (so a level's shares wait for the level before it). Each row of each column
 * gets the same arithmetic in the same column order as on one thread, so the result is bitwise
 * the serial one whoever does which rows. Returns the first column of the tail (A alone). */
static inline __attribute__((always_inline)) int shared_head(
    struct backplan *pl, int m, long work, int ncol, double sigma, const int *Lp,
    const int *Li, double *Lx, double *x, double *w, size_t ld, double *alpha, int *bad,
    int simd)
{
    struct pcol *q = pl->q;
    int ends[32], levels = 0;
    for (int k0 = 0; levels < 32 && work >= PATH_PARALLEL_MIN; levels++) {
        int K = path_split(q + k0, m - k0, Li, work);
        if (K == 0) break;
        K += k0;
        for (int k = k0; k < K; k++) {
            q[k].s = lower_row(Li, q[k].p + 1, q[k].p + q[k].len, q[K].j);
            work -= q[k].len;
        }
        ends[levels] = k0 = K;
    }
    if (levels == 0) return 0;
    pl->split++;
    pl->ncol = ncol;
    pl->Li = Li;
    pl->Lx = Lx;
    pl->w = w;
    pl->ld = ld;
    pl->simd = simd;
    int given = dispatch(pl, 2, ends[levels - 1], 1);    /* a core was free */
    for (int l = 0, k0 = 0; l < levels; k0 = ends[l++]) {
        for (int k = k0; k < ends[l]; k++) {
            struct pcol *c = &q[k];
            *bad |= pivot_at(c->j, ncol, sigma, Lp, Lx, x, w, ld, alpha, c->g, c->wj, &c->xo,
                             &c->xn);
            if (given) store_rel(&pl->pub, k + 1);
            path_rows(c->p + 1, given ? c->s : c->p + c->len, ncol, Li, Lx, w, ld, c->wj, c->g,
                      c->xo, c->xn, simd);
        }
        if (given)
            for (int k = take_rest(pl, ends[l]); k < ends[l]; k++)
                rows_of(&q[k], q[k].s, ncol, Li, Lx, w, ld, simd);
    }
    return ends[levels - 1];
}

/* The path's columns in q (grown as needed); returns their count, or -1 out of memory. */
static int walk_path(struct backplan *pl, int j, const int *Lp, const int *Li, const int *Lnz,
                     long *work)
{
    int m = 0;
    *work = 0;
    for (;;) {
        if (m == pl->qcap) {
            int cap = pl->qcap ? 2 * pl->qcap : 1024;
            struct pcol *q = realloc(pl->q, (size_t) cap * sizeof *q);
            if (q == NULL) return -1;
            pl->q = q;
            pl->qcap = cap;
        }
        int len = Lnz[j];
        pl->q[m].j = j;
        pl->q[m].p = Lp[j];
        pl->q[m++].len = len;
        *work += len;
        if (len <= 1) return m;
        j = Li[Lp[j] + 1];                   /* sorted: the parent */
    }
}

/* One path for ncol columns from column j. pl: the second thread (sorted factors only), or
 * NULL: the path on this thread alone. */
static inline __attribute__((always_inline)) int onepass_path(
    int j, int n, int ncol, double sigma, int sorted, const int *Lp, const int *Li,
    const int *Lnz, double *Lx, double *x, double *w, struct backplan *pl, int any_load,
    int simd)
{
    double alpha[RANK_MAX] = {0};
    for (int r = 0; r < ncol; r++) alpha[r] = 1.0;
    int bad = 0;
    long work;
    /* no path of a factor this small holds PATH_PARALLEL_MIN entries: not even walked */
    if (pl != NULL && (long) Lp[n - 1] + Lnz[n - 1] < 4 * PATH_PARALLEL_MIN) pl = NULL;
    int free = pl != NULL && (any_load || core_free());
    if (pl != NULL && !free) pl->loaded++;
    int m = free ? walk_path(pl, j, Lp, Li, Lnz, &work) : -1;
    if (m > 1 && work >= PATH_PARALLEL_MIN) {
        int K = shared_head(pl, m, work, ncol, sigma, Lp, Li, Lx, x, w, (size_t) n, alpha, &bad,
                            simd);
        if (K > 0) j = pl->q[K].j;           /* the tail, on this thread */
    }
    return bad | serial_path(j, n, ncol, sigma, sorted, Lp, Li, Lnz, Lx, x, w, alpha, simd);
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
        double *wk = w + prow[order[k]];        /* its slot r at wk[r n] */
        for (int r = 0; r < ncol; r++) wk[(size_t) r * n] = c[(size_t) r * nrows + order[k]];
        if (db != NULL) wk[(size_t) ACC * n] += db[order[k]];
    }
    int bad, sorted = h->sorted;
    struct backplan *pl = h->plan;           /* the back solve's thread, where it runs */
    if (pl == NULL || h->serial_back || !sorted || !pl->started || pl->pid != getpid()) pl = NULL;
    switch (ncol) {     /* the ranks of beams (3 in 2D, 6 in 3D), secant steps and pins */
        case 1: bad = onepass_path(j, n, 1, sigma, sorted, Lp, Li, Lnz, Lx, x, w, pl, h->any_load, h->simd); break;
        case 3: bad = onepass_path(j, n, 3, sigma, sorted, Lp, Li, Lnz, Lx, x, w, pl, h->any_load, h->simd); break;
        case 6: bad = onepass_path(j, n, 6, sigma, sorted, Lp, Li, Lnz, Lx, x, w, pl, h->any_load, h->simd); break;
        default: bad = onepass_path(j, n, ncol, sigma, sorted, Lp, Li, Lnz, Lx, x, w, pl, h->any_load, h->simd); break;
    }
    return bad ? CHOLMOD_NOT_POSDEF : 0;
}

/* The batched one pass: ``groups`` updates (each C_g, nrows[g] x ncol[g], on its rows; the
 * arrays of all groups one after another) in passes of up to GROUPS_MAX groups, each pass one
 * walk over the union of the groups' paths. Each group has a workspace of its own (a single
 * update's, slot-major). At each union column, the groups whose own path holds it (from their
 * first column, parent by parent) take their pivots in turn, then each of them takes its steps
 * on the whole column in turn (the column stays in cache from one group to the next): each
 * entry of L takes the groups' steps in their order, l going from one group to the next, so
 * per entry of L, per pivot and per entry of x these are the very operations of the single
 * updates done one after another, and the factor and x are bitwise theirs (a group's steps
 * never touch another group's w or acc). Returns NOT_APPLIED where the one pass does not apply to all
 * groups (the caller then does them one by one), else as onepass. */
static int onepass_many(tdem_chol *h, double sigma, int groups, const int *nrows,
                        const int *rows, const int *ncol, const double *c, const double *db)
{
    cholmod_factor *L = h->L;
    if (h->method != 0 || L->is_super || L->is_ll || L->xtype != CHOLMOD_REAL ||
        L->itype != CHOLMOD_INT || L->dtype != CHOLMOD_DOUBLE)
        return NOT_APPLIED;
    int n = h->n;
    if (h->sorted < 0) h->sorted = columns_sorted(L);
    if (!h->sorted) return NOT_APPLIED;
    for (int g = 0; g < groups; g++)
        if (nrows[g] > 64 || ncol[g] > RANK_MAX - 1) return NOT_APPLIED;
    if (h->mark == NULL) {
        h->mark = calloc((size_t) n, sizeof(int));
        h->stamp = 0;
        if (h->mark == NULL) return NOT_APPLIED;
    }
    if (h->wm == NULL) {
        size_t bytes = (size_t) n * RANK_MAX * GROUPS_MAX * sizeof(double) + 64;
        h->wm_base = calloc(bytes, 1);       /* pages only touched where the paths go */
        if (h->wm_base == NULL) return NOT_APPLIED;
        h->wm = (double *) (((size_t) h->wm_base + 63) / 64 * 64);
    }
    const int *Lp = L->p, *Li = L->i, *Lnz = L->nz;
    double *Lx = L->x, *x = h->x->x, *w = h->wm;
    /* every group's rows in the pattern of its first column (onepass's check, all before any
     * change: the one pass adds no entry, so the pattern stays the same throughout) */
    for (int g = 0, ro = 0; g < groups; ro += nrows[g++]) {
        int j = n;
        for (int k = 0; k < nrows[g]; k++) if (h->iperm[rows[ro + k]] < j) j = h->iperm[rows[ro + k]];
        if (++h->stamp == 0x7fffffff) { memset(h->mark, 0, (size_t) n * sizeof(int)); h->stamp = 1; }
        for (int q = Lp[j]; q < Lp[j] + Lnz[j]; q++) h->mark[Li[q]] = h->stamp;
        for (int k = 0; k < nrows[g]; k++) if (h->mark[h->iperm[rows[ro + k]]] != h->stamp) return NOT_APPLIED;
    }
    int bad = 0;
    size_t ld = (size_t) n, slab = (size_t) RANK_MAX * ld;   /* a group's workspace */
    for (int g0 = 0, ro0 = 0, co0 = 0; g0 < groups; ) {
        int G = groups - g0 < h->groups ? groups - g0 : h->groups;
        int cur[GROUPS_MAX];
        double alpha[GROUPS_MAX][RANK_MAX];
        struct act a[GROUPS_MAX];
        for (int t = 0, ro = ro0, co = co0; t < G; t++) {
            int g = g0 + t, m = nrows[g], k = ncol[g];
            cur[t] = n;
            for (int i = 0; i < m; i++) {
                int pr = h->iperm[rows[ro + i]];
                double *wk = w + t * slab + pr;
                for (int r = 0; r < k; r++) wk[(size_t) r * ld] = c[co + (size_t) r * m + i];
                if (db != NULL) wk[(size_t) ACC * ld] += db[ro + i];
                if (pr < cur[t]) cur[t] = pr;
            }
            for (int r = 0; r < RANK_MAX; r++) alpha[t][r] = 1.0;
            ro += m;
            co += m * k;
        }
        for (;;) {
            int j = n, na = 0;
            for (int t = 0; t < G; t++) if (cur[t] < j) j = cur[t];
            if (j >= n) break;
            int p = Lp[j], len = Lnz[j];
            for (int t = 0; t < G; t++) {
                if (cur[t] != j) continue;
                struct act *e = a + na++;
                e->off = t * slab;
                e->k = ncol[g0 + t];
                bad |= pivot_at(j, e->k, sigma, Lp, Lx, x, w + e->off, ld, alpha[t], e->g, e->wj,
                                &e->xo, &e->xn);
            }
            /* each group whose path holds the column: its steps on the whole column in turn
             * (an entry takes the groups' steps in their order, as one update after another
             * would; the column stays in cache from one group to the next) */
            for (int t = 0; t < na; t++) {
                const struct act *e = a + t;
#if TDEM_X86
                if (h->simd == 2)
                    avx512_rows(p + 1, p + len, e->k, Li, Lx, w + e->off, ld, e->wj, e->g, e->xo,
                                e->xn);
                else if (h->simd == 1)
                    avx2_rows(p + 1, p + len, e->k, Li, Lx, w + e->off, ld, e->wj, e->g, e->xo,
                              e->xn);
                else
#endif
                    scalar_rows(p + 1, p + len, e->k, Li, Lx, w + e->off, ld, e->wj, e->g, e->xo,
                                e->xn);
            }
            int parent = len > 1 ? Li[p + 1] : n;
            for (int t = 0; t < G; t++) if (cur[t] == j) cur[t] = parent;
        }
        for (int t = 0; t < G; t++) {
            ro0 += nrows[g0 + t];
            co0 += nrows[g0 + t] * ncol[g0 + t];
        }
        g0 += G;
    }
    return bad ? CHOLMOD_NOT_POSDEF : 0;
}

/* The solver's threads: 1, always serial; 2 (default), the second thread where the plan splits
 * the work and a core is free for it (any_load 1: whether or not a core is free). */
int tdem_back_threads(tdem_chol *h, int threads, int any_load)
{
    if (h == NULL || (threads != 1 && threads != 2) || (any_load != 0 && any_load != 1))
        return TDEM_BAD_ARG;
    h->serial_back = threads == 1;
    h->any_load = any_load;
    return 0;
}

/* The one pass's row loops: 0 scalar, 1 AVX2, 2 AVX-512, each where the CPU has it (the
 * default: the widest it has); all give bitwise the same factor. Returns the level now used
 * (the asked one, or the widest below it that the CPU has). */
int tdem_simd(tdem_chol *h, int level)
{
    if (h == NULL || level < 0 || level > 2) return TDEM_BAD_ARG;
    int best = simd_supported();
    h->simd = level < best ? level : best;
    return h->simd;
}

/* At most this many groups (1 to GROUPS_MAX) in one pass of tdem_updown_many; 1 (the
 * default): every group on its own, bitwise the same. The batched pass brings each shared
 * column of L into the cache once for all its groups; on one solver thread it is the faster on
 * the 3D lattices measured here (docs/performance.md), but it never splits a path between two
 * threads as a single update does where a core is free, so it is not the default. */
int tdem_batch_groups(tdem_chol *h, int groups)
{
    if (h == NULL || groups < 1 || groups > GROUPS_MAX) return TDEM_BAD_ARG;
    h->groups = groups;
    return 0;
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
    h->sorted = -1;          /* CHOLMOD may change the pattern of L, and with it the etree */
    plan_free(h);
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

/* ``groups`` updates (update 1) or downdates (0) in turn, A +/- C_g C_g' for g = 0, 1, ...:
 * group g has nrows[g] distinct rows and ncol[g] columns; rows (original ordering), c (each
 * C_g column-major) and db (the change of b on the group's rows, or NULL for no change of b in
 * any group) hold the groups one after another. Bitwise the same as tdem_updown for each group
 * in turn; where the one pass applies to every group (a tracked factor whose updates need no
 * new entries), done by the batched one pass (onepass_many), else one by one. Returns as
 * tdem_updown (the first failure, or the first warning). */
int tdem_updown_many(tdem_chol *h, int update, int groups, const int *nrows, const int *rows,
                     const int *ncol, const double *c, const double *db)
{
    if (h == NULL || h->L == NULL || groups <= 0 || nrows == NULL || rows == NULL ||
        ncol == NULL || c == NULL)
        return TDEM_BAD_ARG;
    for (int g = 0, ro = 0; g < groups; ro += nrows[g++]) {
        if (nrows[g] <= 0 || ncol[g] <= 0) return TDEM_BAD_ARG;
        if (!check_rows(h, nrows[g], rows + ro)) return TDEM_BAD_ARG;
    }
    if (groups > 1 && h->groups > 1 && h->x != NULL) {
        int done = onepass_many(h, update ? 1.0 : -1.0, groups, nrows, rows, ncol, c, db);
        if (done != NOT_APPLIED) {
            h->calls[0] += groups;
            return done;
        }
    }
    int warn = 0;
    for (int g = 0, ro = 0, co = 0; g < groups; ro += nrows[g], co += nrows[g] * ncol[g], g++) {
        int code = tdem_updown(h, update, nrows[g], rows + ro, ncol[g], c + co,
                               db != NULL ? db + ro : NULL);
        if (code < 0 || code == CHOLMOD_NOT_POSDEF) return code;
        if (code != 0 && warn == 0) warn = code;
    }
    return warn;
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

/* h->z = (D L')^-1 x by cholmod_solve2 (CHOLMOD_DLt). */
static int cholmod_back(tdem_chol *h)
{
    if (!cholmod_solve2(CHOLMOD_DLt, h->L, h->x, NULL, &h->z, NULL, &h->y, &h->e, &h->cm))
        return h->cm.status ? h->cm.status : TDEM_BAD_ARG;
    return 0;
}

/* out = P' h->z (the original ordering). */
static void permute_out(tdem_chol *h, double *out)
{
    const int *perm = h->L->Perm;
    const double *z = h->z->x;
    for (int k = 0; k < h->n; k++) out[perm[k]] = z[k];
}

/* h->z = (D L')^-1 x for the tracked b: the back solve alone (tdem_back, tdem_back_into).
 * Returns 0 when z is there (*warn: CHOLMOD's warning, if any), else the failure's code. */
static int back_z(tdem_chol *h, int *warn)
{
    const cholmod_factor *L = h->L;
    int code;
    *warn = 0;
    if (L->is_super || L->is_ll || L->xtype != CHOLMOD_REAL) {      /* not tdem's own form */
        if ((code = cholmod_back(h)) != 0) return code;
        *warn = status(h);                   /* CHOLMOD's warning, if any */
    } else {
        if (h->z == NULL || h->z->nrow != (size_t) h->n || h->z->ncol != 1) {
            cholmod_free_dense(&h->z, &h->cm);
            h->z = cholmod_allocate_dense((size_t) h->n, 1, (size_t) h->n, CHOLMOD_REAL, &h->cm);
            if (h->z == NULL) return CHOLMOD_OUT_OF_MEMORY;
        }
        if (!h->planned) {
            h->plan = plan_make(L);
            h->planned = 1;
        }
        back_solve(h, h->x->x, h->z->x);
    }
    return 0;
}

/* out = A^-1 b for the tracked b: the back solve P' (D L')^-1 x alone. */
int tdem_back(tdem_chol *h, double *out)
{
    if (h == NULL || h->L == NULL || h->x == NULL || out == NULL) return TDEM_BAD_ARG;
    int warn, code = back_z(h, &warn);
    if (code != 0) return code;
    permute_out(h, out);
    return warn;
}

/* The same solution u = A^-1 b written into out (m entries) at out[dest[i]] = u_i, the rest of
 * out left as it is (a full displacement vector: the free dofs filled in around the imposed
 * ones); *nonfinite: how many of the n values written are NaN or infinite. Every dest[i] must
 * lie in [0, m) (checked before anything is written). */
int tdem_back_into(tdem_chol *h, double *out, long m, const int *dest, int *nonfinite)
{
    if (h == NULL || h->L == NULL || h->x == NULL || out == NULL || dest == NULL ||
        nonfinite == NULL)
        return TDEM_BAD_ARG;
    for (int i = 0; i < h->n; i++) if (dest[i] < 0 || dest[i] >= m) return TDEM_BAD_ARG;
    int warn, code = back_z(h, &warn);
    if (code != 0) return code;
    const int *perm = h->L->Perm;
    const double *z = h->z->x;
    int bad = 0;
    for (int k = 0; k < h->n; k++) {
        double v = z[k];
        out[dest[perm[k]]] = v;
        bad += !isfinite(v);
    }
    *nonfinite = bad;
    return warn;
}

/* The same back solve by cholmod_solve2 (CHOLMOD_DLt): the reference of tdem_back. */
int tdem_back_cholmod(tdem_chol *h, double *out)
{
    if (h == NULL || h->L == NULL || h->x == NULL || out == NULL) return TDEM_BAD_ARG;
    int code = cholmod_back(h);
    if (code) return code;
    permute_out(h, out);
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
 * done by the one pass, 6 those done by CHOLMOD, 7 the threads of the last back solve (0: none
 * since the pattern last changed), and since then: 8 the one-pass paths split between the two
 * threads, 9 the path columns whose share the second thread did, 10 the jobs not given to the
 * second thread because it had not yet left its last one, 11 those not given to it because no
 * core was free for it; 12 the one pass's row loops (0 scalar, 1 AVX2, 2 AVX-512). */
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
        case 7: return h->planned ? (h->plan != NULL && !h->serial_back ? 2 : 1) : 0;
        case 8: return h->plan != NULL ? h->plan->split : 0;
        case 9: return h->plan != NULL ? __atomic_load_n(&h->plan->shared, __ATOMIC_RELAXED) : 0;
        case 10: return h->plan != NULL ? h->plan->busy : 0;
        case 11: return h->plan != NULL ? h->plan->loaded : 0;
        case 12: return h->simd;
        default: return -1;
    }
}
