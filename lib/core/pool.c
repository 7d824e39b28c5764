/* A renderer's worker threads: started once, parked on a condition variable
 * between calls, woken for each parallel section.  The calling thread runs
 * share 0 itself, so a pool of n shares has n - 1 workers. */
#include <pthread.h>
#include <stdatomic.h>
#include <time.h>
#include <unistd.h>

#include "internal.h"

struct spsw__pool {
    spsw_allocator_t alloc;
    pthread_mutex_t mu;
    pthread_cond_t go, done;
    unsigned long gen;     /* bumped for every section */
    atomic_ulong agen;     /* gen, for workers spinning outside the mutex */
    atomic_int apending;   /* pending, for the caller spinning outside it */
    int quit;
    int nworkers;          /* started */
    int nt;                /* shares of the current section */
    int pending;           /* workers still running the current section */
    void (*fn)(void *, int, int);
    void *arg;
    pthread_t tid[SPSW__MAX_THREADS];
    int index[SPSW__MAX_THREADS];
};

typedef struct {
    spsw__pool_t *p;
    int t;
} worker_arg_t;

/* How long a thread polls before it sleeps on the condition variable: a
 * frame's parallel sections (clear, render, warp) follow each other within
 * microseconds, and waking a sleeping thread costs more than a short
 * section (measured here: two threads 1.75x one on a cube256 frame with
 * sleeping only, 1.92-1.96x with the poll).  Bounded in time, so an idle
 * renderer's workers sleep after at most this long. */
#define SPSW__SPIN_NS 100000

static inline void cpu_relax(void)
{
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#endif
}

static long long mono_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (long long)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

/* Poll until *v != old (gen) or, with old < 0, *n == 0 (pending), for at
 * most SPSW__SPIN_NS. */
static void spin_gen(atomic_ulong *v, unsigned long old)
{
    const long long end = mono_ns() + SPSW__SPIN_NS;
    do {
        for (int i = 0; i < 64; i++) {
            if (atomic_load_explicit(v, memory_order_acquire) != old) return;
            cpu_relax();
        }
    } while (mono_ns() < end);
}

static void spin_pending(atomic_int *n)
{
    const long long end = mono_ns() + SPSW__SPIN_NS;
    do {
        for (int i = 0; i < 64; i++) {
            if (atomic_load_explicit(n, memory_order_acquire) <= 0) return;
            cpu_relax();
        }
    } while (mono_ns() < end);
}

static void *worker_main(void *a)
{
    spsw__pool_t *p = ((worker_arg_t *)a)->p;
    const int t = ((worker_arg_t *)a)->t;
    unsigned long seen = 0;
    pthread_mutex_lock(&p->mu);
    for (;;) {
        if (!p->quit && p->gen == seen) {
            /* poll a while before sleeping (the mutex is the truth: checked again below) */
            pthread_mutex_unlock(&p->mu);
            spin_gen(&p->agen, seen);
            pthread_mutex_lock(&p->mu);
        }
        while (!p->quit && p->gen == seen) pthread_cond_wait(&p->go, &p->mu);
        if (p->quit) break;
        seen = p->gen;
        if (t < p->nt) {
            void (*fn)(void *, int, int) = p->fn;
            void *arg = p->arg;
            const int nt = p->nt;
            pthread_mutex_unlock(&p->mu);
            fn(arg, t, nt);
            pthread_mutex_lock(&p->mu);
            if (--p->pending == 0) pthread_cond_signal(&p->done);
            atomic_store_explicit(&p->apending, p->pending, memory_order_release);
        }
    }
    pthread_mutex_unlock(&p->mu);
    return NULL;
}

static worker_arg_t *pool_args(spsw__pool_t *p)
{
    /* one argument block per worker lives behind the pool struct */
    return (worker_arg_t *)(p + 1);
}

int spsw__pool_create(spsw__pool_t **out, int nthreads, const spsw_allocator_t *alloc)
{
    *out = NULL;
    if (nthreads < 2) return SPSW_OK;
    if (nthreads > SPSW__MAX_THREADS) nthreads = SPSW__MAX_THREADS;
    spsw__pool_t *p = spsw__calloc(alloc, 1, sizeof *p + sizeof(worker_arg_t) * SPSW__MAX_THREADS);
    if (!p) return SPSW_ENOMEM;
    spsw__alloc_copy(&p->alloc, alloc);
    atomic_init(&p->agen, 0);
    atomic_init(&p->apending, 0);
    if (pthread_mutex_init(&p->mu, NULL) != 0) goto fail_mu;
    if (pthread_cond_init(&p->go, NULL) != 0) goto fail_go;
    if (pthread_cond_init(&p->done, NULL) != 0) goto fail_done;
    worker_arg_t *wa = pool_args(p);
    for (int t = 1; t < nthreads; t++) {
        wa[t] = (worker_arg_t){p, t};
        if (pthread_create(&p->tid[t], NULL, worker_main, &wa[t]) != 0) break;
        p->nworkers = t;
    }
    *out = p;
    return SPSW_OK;
fail_done:
    pthread_cond_destroy(&p->go);
fail_go:
    pthread_mutex_destroy(&p->mu);
fail_mu:
    spsw__free(alloc, p);
    return SPSW_ENOMEM;
}

void spsw__pool_destroy(spsw__pool_t *p)
{
    if (!p) return;
    pthread_mutex_lock(&p->mu);
    p->quit = 1;
    pthread_cond_broadcast(&p->go);
    pthread_mutex_unlock(&p->mu);
    for (int t = 1; t <= p->nworkers; t++) pthread_join(p->tid[t], NULL);
    pthread_cond_destroy(&p->done);
    pthread_cond_destroy(&p->go);
    pthread_mutex_destroy(&p->mu);
    spsw_allocator_t a = p->alloc;
    spsw__free(&a, p);
}

int spsw__pool_size(const spsw__pool_t *p)
{
    return p ? p->nworkers + 1 : 1;
}

void spsw__pool_run(spsw__pool_t *p, int nt, void (*fn)(void *arg, int t, int nt), void *arg)
{
    if (!p || nt <= 1) {
        for (int t = 0; t < (nt < 1 ? 1 : nt); t++) fn(arg, t, nt < 1 ? 1 : nt);
        return;
    }
    const int workers = nt - 1 < p->nworkers ? nt - 1 : p->nworkers;
    pthread_mutex_lock(&p->mu);
    p->fn = fn;
    p->arg = arg;
    p->nt = workers + 1;
    p->pending = workers;
    atomic_store_explicit(&p->apending, workers, memory_order_relaxed);
    p->gen++;
    atomic_store_explicit(&p->agen, p->gen, memory_order_release);
    pthread_cond_broadcast(&p->go);
    pthread_mutex_unlock(&p->mu);
    fn(arg, 0, workers + 1);
    spin_pending(&p->apending);
    pthread_mutex_lock(&p->mu);
    while (p->pending > 0) pthread_cond_wait(&p->done, &p->mu);
    pthread_mutex_unlock(&p->mu);
}

int spsw__cpu_count(void)
{
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    if (n < 1) n = 1;
    if (n > SPSW__MAX_THREADS) n = SPSW__MAX_THREADS;
    return (int)n;
}

/* Serial numbers for cache keys: unique over the process's lifetime, so a
 * (serial) can never be reused by another volume or transfer function, even
 * one created at the address of a destroyed one. */
static atomic_ullong spsw__serial_counter = 1;

unsigned long long spsw__next_serial(void)
{
    return atomic_fetch_add(&spsw__serial_counter, 1);
}
