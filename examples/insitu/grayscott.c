/* grayscott — a 3D Gray–Scott reaction–diffusion simulation over P MPI
 * ranks, each rank an spsw in-situ render node (docs/INSITU.md).
 *
 *   du/dt = Du lap(u) - u v^2 + F (1 - u)
 *   dv/dt = Dv lap(v) + u v^2 - (F + k) v
 *
 * Explicit Euler, 7-point Laplacian, periodic domain.  The grid is split
 * over a 3D process grid (MPI_Dims_create; uneven blocks when the sizes do
 * not divide); every rank holds u and v with an H-voxel halo on every side
 * (H = --halo, at least 1),
 * exchanged axis by axis over the full extent of the other axes (halos
 * included), so faces, edges and corners are all filled.  After every step
 * the new v (float32, halo included) is handed to spsw_insitu_step in
 * place: the two buffers alternate, so the pointer changes every step.
 *
 *   mpirun -np 4 grayscott --connect tcp://127.0.0.1:5555 --steps 2000
 *
 * Options: see the table gs_opts below (or spsw-grayscott --help).  On
 * exit rank 0 prints one line of statistics:
 *   grayscott: steps S ranks P grid X,Y,Z mean_ms M max_ms X frames R missed Q dropped D
 *              insitu_max_ms C halo W halo_recv_bytes B (all ranks) halo_frame_bytes_max B1
 *              (the most one rank received per rendered frame) halo_stage_bytes_max S halo_late L
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <mpi.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "cli_common.h"
#include "cli_net.h"
#include "spsw_net.h"

/* The halo the simulation keeps (its array: n + 2H per axis) is H = the
 * --halo it hands to spsw, at least 1 (its 7-point stencil needs one layer).
 * --halo 2 hands spsw the whole array (enough for the renderer: 1 below, 2
 * above), 1 the whole array too (spsw exchanges the second layer above),
 * 0 a view of the owned box only, without the halo (spsw exchanges all
 * of its ghost layers): the three ways simulations hand their fields over. */
#define H (s->h)

typedef struct sim {
    int h;                   /* halo layers of the arrays (>= 1) */
    int rank, nranks;
    MPI_Comm cart;
    int pdims[3], coords[3];
    int nb_lo[3], nb_hi[3];  /* neighbour ranks per axis */
    int N[3];                /* global grid */
    int lo[3], n[3];         /* owned box: global start and size */
    int a[3];                /* array dims with halo: n + 2H */
    float *u[2], *v[2];
    int cur;
    MPI_Datatype send_lo[3], send_hi[3], recv_lo[3], recv_hi[3];
    double Du, Dv, F, k;
} sim_t;

static size_t idx(const sim_t *s, int x, int y, int z) /* array indices, halo included */
{
    return ((size_t)z * (size_t)s->a[1] + (size_t)y) * (size_t)s->a[0] + (size_t)x;
}

/* Split n cells over p parts: part c gets n/p (+1 for the first n%p). */
static void split(int n, int p, int c, int *lo, int *len)
{
    int b = n / p, r = n % p;
    *len = b + (c < r ? 1 : 0);
    *lo = c * b + (c < r ? c : r);
}

/* Subarray of the local array: along axis ax the planes [from, from+H), the
 * full extent (halos included) along the other axes. */
static MPI_Datatype slab(const sim_t *s, int ax, int from)
{
    int sizes[3] = {s->a[2], s->a[1], s->a[0]}; /* C order: z, y, x */
    int sub[3] = {s->a[2], s->a[1], s->a[0]};
    int start[3] = {0, 0, 0};
    int c = 2 - ax;
    sub[c] = H;
    start[c] = from;
    MPI_Datatype t;
    MPI_Type_create_subarray(3, sizes, sub, start, MPI_ORDER_C, MPI_FLOAT, &t);
    MPI_Type_commit(&t);
    return t;
}

static void exchange(sim_t *s, float *f)
{
    for (int ax = 0; ax < 3; ax++) {
        /* my low interior planes go to the low neighbour's high halo, and back */
        MPI_Sendrecv(f, 1, s->send_lo[ax], s->nb_lo[ax], 10 + ax, f, 1, s->recv_hi[ax], s->nb_hi[ax], 10 + ax,
                     s->cart, MPI_STATUS_IGNORE);
        MPI_Sendrecv(f, 1, s->send_hi[ax], s->nb_hi[ax], 20 + ax, f, 1, s->recv_lo[ax], s->nb_lo[ax], 20 + ax,
                     s->cart, MPI_STATUS_IGNORE);
    }
}

/* Deterministic in the global coordinates (the same field for every P). */
static uint32_t hash3(uint32_t x, uint32_t y, uint32_t z, uint32_t seed)
{
    uint32_t h = seed * 0x9E3779B1u ^ x * 0x85EBCA77u ^ y * 0xC2B2AE3Du ^ z * 0x27D4EB2Fu;
    h ^= h >> 15;
    h *= 0x2C1B3C6Du;
    h ^= h >> 12;
    h *= 0x297A2D39u;
    h ^= h >> 15;
    return h;
}

static void init_field(sim_t *s, unsigned seed)
{
    /* u = 1, v = 0, plus a few cubes of v with noise around random centres */
    int nseeds = 6;
    int cx[16], cy[16], cz[16], r[16];
    for (int i = 0; i < nseeds; i++) {
        cx[i] = (int)(hash3((uint32_t)i, 1, 0, seed) % (uint32_t)s->N[0]);
        cy[i] = (int)(hash3((uint32_t)i, 2, 0, seed) % (uint32_t)s->N[1]);
        cz[i] = (int)(hash3((uint32_t)i, 3, 0, seed) % (uint32_t)s->N[2]);
        int m = s->N[0] < s->N[1] ? s->N[0] : s->N[1];
        m = m < s->N[2] ? m : s->N[2];
        r[i] = 2 + (int)(hash3((uint32_t)i, 4, 0, seed) % (uint32_t)(m / 10 + 1));
    }
    for (int z = 0; z < s->n[2]; z++)
        for (int y = 0; y < s->n[1]; y++)
            for (int x = 0; x < s->n[0]; x++) {
                int gx = s->lo[0] + x, gy = s->lo[1] + y, gz = s->lo[2] + z;
                float u = 1.0f, v = 0.0f;
                for (int i = 0; i < nseeds; i++) {
                    int dx = abs(gx - cx[i]), dy = abs(gy - cy[i]), dz = abs(gz - cz[i]);
                    if (dx > s->N[0] / 2) dx = s->N[0] - dx;
                    if (dy > s->N[1] / 2) dy = s->N[1] - dy;
                    if (dz > s->N[2] / 2) dz = s->N[2] - dz;
                    if (dx <= r[i] && dy <= r[i] && dz <= r[i]) {
                        float noise = (float)(hash3((uint32_t)gx, (uint32_t)gy, (uint32_t)gz, seed) % 1000) / 1000.0f;
                        u = 0.5f + 0.1f * noise;
                        v = 0.25f + 0.1f * noise;
                    }
                }
                size_t i = idx(s, x + H, y + H, z + H);
                s->u[0][i] = u;
                s->v[0][i] = v;
            }
    exchange(s, s->u[0]);
    exchange(s, s->v[0]);
}

static void step(sim_t *s)
{
    const float *u = s->u[s->cur], *v = s->v[s->cur];
    float *un = s->u[1 - s->cur], *vn = s->v[1 - s->cur];
    const size_t sx = 1, sy = (size_t)s->a[0], sz = (size_t)s->a[0] * (size_t)s->a[1];
    const float Du = (float)s->Du, Dv = (float)s->Dv, F = (float)s->F, K = (float)s->k;
    for (int z = H; z < s->n[2] + H; z++)
        for (int y = H; y < s->n[1] + H; y++) {
            size_t i = idx(s, H, y, z);
            for (int x = 0; x < s->n[0]; x++, i++) {
                float uc = u[i], vc = v[i];
                float lu = u[i - sx] + u[i + sx] + u[i - sy] + u[i + sy] + u[i - sz] + u[i + sz] - 6.0f * uc;
                float lv = v[i - sx] + v[i + sx] + v[i - sy] + v[i + sy] + v[i - sz] + v[i + sz] - 6.0f * vc;
                float uvv = uc * vc * vc;
                un[i] = uc + Du * lu - uvv + F * (1.0f - uc);
                vn[i] = vc + Dv * lv + uvv - (F + K) * vc;
            }
        }
    exchange(s, un);
    exchange(s, vn);
    s->cur = 1 - s->cur;
}

/* Where the block handed to spsw starts in the array: its first voxel
 * when it keeps `halo` layers of the array's H. */
static size_t block_offset(const sim_t *s, int halo)
{
    return idx(s, H - halo, H - halo, H - halo);
}

/* Every rank writes its owned part of v into DIR/v_STEP.raw (global f32). */
static int dump(const sim_t *s, const char *dir, uint64_t st)
{
    char path[1024];
    snprintf(path, sizeof path, "%s/v_%06llu.raw", dir, (unsigned long long)st);
    int fd = open(path, O_WRONLY | O_CREAT, 0644);
    if (fd < 0) {
        spsw_cli_error("rank %d: cannot open %s: %s", s->rank, path, strerror(errno));
        return -1;
    }
    const float *v = s->v[s->cur];
    for (int z = 0; z < s->n[2]; z++)
        for (int y = 0; y < s->n[1]; y++) {
            off_t g = (((off_t)(s->lo[2] + z) * s->N[1] + (s->lo[1] + y)) * s->N[0] + s->lo[0]) * 4;
            ssize_t want = (ssize_t)s->n[0] * 4;
            if (pwrite(fd, v + idx(s, H, y + H, z + H), (size_t)want, g) != want) {
                spsw_cli_error("rank %d: short write to %s", s->rank, path);
                close(fd);
                return -1;
            }
        }
    close(fd);
    return 0;
}


static int parse_ints(const char *a, int *out, int n)
{
    int k = sscanf(a, "%d,%d,%d", &out[0], &out[1], &out[2]);
    if (k == 1) out[1] = out[2] = out[0];
    else if (k != n) return -1;
    return 0;
}

static void log_line(void *user, spsw_log_level_t level, const char *line)
{
    int rank = *(int *)user;
    if (level <= SPSW_LOG_WARN) fprintf(stderr, "grayscott[rank %d]: %s\n", rank, line);
}

enum { G_CONNECT = 1, G_LISTEN, G_GRID, G_STEPS, G_EVERY, G_STALL_MS, G_F, G_K, G_SEED, G_DUMP_DIR, G_TIMES,
       G_EXIT_ON_STOP, G_CURVE_KEY, G_CURVE_SECRET, G_QUIET, G_CONNECT_FILE, G_HALO };

static const spsw_cli_opt_t gs_opts[] = {
    SPSW_CLI_HEADING("Simulation:"),
    {"connect", "EP", G_CONNECT, "in-situ server endpoint (none: simulate only); a server without\n"
     "keys of its own runs with --insecure, else use --connect-file"},
    {"connect-file", "FILE", G_CONNECT_FILE,
     "attach as spsw-insitu-server --connect-file FILE says: its endpoint and this run's\n"
     "CURVE keys (the file must be readable by the ranks: a shared or the same file system)"},
    {"listen", "EP", G_LISTEN, "where peers reach this rank (default tcp://127.0.0.1:*)"},
    {"grid", "N|X,Y,Z", G_GRID, "global grid, each side >= 4 (default 64)"},
    {"steps", "S", G_STEPS, "time steps (default 1000)"},
    {"every", "K", G_EVERY, "report/frame period in steps (default 10)"},
    {"halo", "0|1|2", G_HALO, "halo layers of the block handed to spsw (default 2; thinner:\n"
     "spsw exchanges the ghost layers the renderer needs between the ranks)"},
    {"stall-ms", "B", G_STALL_MS, "longest a step may wait on the viewer (default 50)"},
    {"F", "F", G_F, "feed rate (default 0.035)"},
    {"k", "K", G_K, "kill rate (default 0.065)"},
    {"seed", "S", G_SEED, "initial seeds (default 1)"},
    {"dump-dir", "DIR", G_DUMP_DIR, "write v of every rendered step as DIR/v_STEP.raw (f32, x-fastest)"},
    {"times", "FILE", G_TIMES, "rank 0: per-step wall times"},
    {"exit-on-stop", NULL, G_EXIT_ON_STOP, "all ranks leave when the server sends STOP"},
    {"curve-server-key", "K", G_CURVE_KEY, "CURVE public key, as spsw-server"},
    {"curve-secret-file", "F", G_CURVE_SECRET, "file with its secret key"},
    {"quiet", NULL, G_QUIET, "no per-rank messages"},
    SPSW_CLI_END};

typedef struct gargs {
    sim_t *s;
    const char *connect, *listen, *dump_dir, *times_path, *curve_key, *curve_file, *connect_file;
    int steps, every, stall_ms, quiet, exit_on_stop, seed, halo;
} gargs_t;

static int handle_gs_opt(void *user, int id, const char *v)
{
    gargs_t *a = user;
    switch (id) {
    case G_CONNECT: a->connect = v; return 0;
    case G_CONNECT_FILE: a->connect_file = v; return 0;
    case G_LISTEN: a->listen = v; return 0;
    case G_DUMP_DIR: a->dump_dir = v; return 0;
    case G_TIMES: a->times_path = v; return 0;
    case G_CURVE_KEY: a->curve_key = v; return 0;
    case G_CURVE_SECRET: a->curve_file = v; return 0;
    case G_QUIET: a->quiet = 1; return 0;
    case G_EXIT_ON_STOP: a->exit_on_stop = 1; return 0;
    case G_GRID: return parse_ints(v, a->s->N, 3) || a->s->N[0] < 4 || a->s->N[1] < 4 || a->s->N[2] < 4 ? -1 : 0;
    case G_STEPS: return spsw_cli_parse_int(v, 1, 2147483647, &a->steps);
    case G_EVERY: return spsw_cli_parse_int(v, 1, 2147483647, &a->every);
    case G_HALO: return spsw_cli_parse_int(v, 0, 2, &a->halo);
    case G_STALL_MS: return spsw_cli_parse_int(v, 0, 3600000, &a->stall_ms);
    case G_SEED: return spsw_cli_parse_int(v, 0, 2147483647, &a->seed);
    case G_F: return spsw_cli_parse_double(v, &a->s->F);
    case G_K: return spsw_cli_parse_double(v, &a->s->k);
    }
    return -1;
}

int main(int argc, char **argv)
{
    sim_t s;
    memset(&s, 0, sizeof s);
    s.N[0] = s.N[1] = s.N[2] = 64;
    s.Du = 0.16;
    s.Dv = 0.08;
    s.F = 0.035;
    s.k = 0.065;
    gargs_t ga = {&s, NULL, NULL, NULL, NULL, NULL, NULL, NULL, 1000, 10, 50, 0, 0, 1, 2};
    const spsw_cli_group_t groups[] = {{gs_opts, handle_gs_opt, &ga}};
    const spsw_cli_prog_t prog = {
        "spsw-grayscott", "[--connect EP] [options]    (under mpirun -np P)",
        "3D Gray-Scott reaction-diffusion over P MPI ranks, each rank an spsw in-situ node\n"
        "(docs/INSITU.md).  On exit rank 0 prints one line of statistics.",
        "Exit status: 0 done, 2 bad arguments, 1 failure.", groups, 1};
    /* --help and --version work without mpirun */
    if (spsw_cli_wants_info(argc, argv)) {
        int pr = spsw_cli_parse(&prog, argc, argv);
        return pr == SPSW_CLI_DONE ? 0 : pr;
    }
    MPI_Init(&argc, &argv);
    MPI_Comm_rank(MPI_COMM_WORLD, &s.rank);
    MPI_Comm_size(MPI_COMM_WORLD, &s.nranks);
    spsw_cli_set_quiet(s.rank != 0); /* one message, not one per rank */
    int pr = spsw_cli_parse(&prog, argc, argv);
    spsw_cli_set_quiet(0);
    if (pr) {
        MPI_Finalize();
        return pr == SPSW_CLI_DONE ? 0 : pr;
    }
    const char *connect = ga.connect, *listen = ga.listen, *dump_dir = ga.dump_dir, *times_path = ga.times_path;
    const char *curve_key = ga.curve_key, *curve_file = ga.curve_file;
    char secret[41] = "";
    int steps = ga.steps, every = ga.every, stall_ms = ga.stall_ms, quiet = ga.quiet, exit_on_stop = ga.exit_on_stop;
    unsigned seed = (unsigned)ga.seed;
    const int halo = ga.halo;
    s.h = halo > 1 ? halo : 1;
    if ((curve_key == NULL) != (curve_file == NULL) || (curve_file && spsw_cli_read_key(curve_file, secret) != 0)) {
        if (s.rank == 0)
            spsw_cli_error("CURVE needs --curve-server-key and a readable --curve-secret-file");
        MPI_Finalize();
        return 2;
    }
    char cf_ep[1024], cf_pub[41];
    if (ga.connect_file) {
        if (connect || curve_key ||
            spsw_cli_read_connect_file(ga.connect_file, cf_ep, sizeof cf_ep, cf_pub, secret) != 0) {
            if (s.rank == 0)
                spsw_cli_error(connect || curve_key ? "--connect-file gives the endpoint and keys: drop --connect "
                                                      "and --curve-*"
                                                    : "cannot read the connection file %s (written by "
                                                      "spsw-insitu-server --connect-file)", ga.connect_file);
            MPI_Finalize();
            return 2;
        }
        connect = cf_ep;
        if (cf_pub[0]) curve_key = cf_pub;
    }
    int periods[3] = {1, 1, 1};
    MPI_Dims_create(s.nranks, 3, s.pdims);
    /* MPI orders dims as the slowest axis first; use pdims[0] along z */
    int tmp = s.pdims[0];
    s.pdims[0] = s.pdims[2];
    s.pdims[2] = tmp;
    int cdims[3] = {s.pdims[2], s.pdims[1], s.pdims[0]};
    MPI_Cart_create(MPI_COMM_WORLD, 3, cdims, periods, 0, &s.cart);
    int cc[3];
    MPI_Cart_coords(s.cart, s.rank, 3, cc);
    for (int ax = 0; ax < 3; ax++) {
        s.coords[ax] = cc[2 - ax];
        MPI_Cart_shift(s.cart, 2 - ax, 1, &s.nb_lo[ax], &s.nb_hi[ax]);
        split(s.N[ax], s.pdims[ax], s.coords[ax], &s.lo[ax], &s.n[ax]);
        if (s.n[ax] < s.h) {
            if (s.rank == 0) spsw_cli_error("grid too small for %d ranks", s.nranks);
            MPI_Finalize();
            return 2;
        }
        s.a[ax] = s.n[ax] + 2 * s.h;
    }
    for (int ax = 0; ax < 3; ax++) {
        int c = s.n[ax];
        s.send_lo[ax] = slab(&s, ax, s.h);
        s.send_hi[ax] = slab(&s, ax, c);
        s.recv_lo[ax] = slab(&s, ax, 0);
        s.recv_hi[ax] = slab(&s, ax, c + s.h);
    }
    size_t cells = (size_t)s.a[0] * s.a[1] * s.a[2];
    for (int b = 0; b < 2; b++) {
        s.u[b] = calloc(cells, sizeof(float));
        s.v[b] = calloc(cells, sizeof(float));
        if (!s.u[b] || !s.v[b]) {
            spsw_cli_error("rank %d: out of memory", s.rank);
            MPI_Abort(MPI_COMM_WORLD, 1);
        }
    }
    init_field(&s, seed);
    if (dump_dir && s.rank == 0) mkdir(dump_dir, 0755);

    spsw_insitu_t *in = NULL;
    if (connect) {
        spsw_insitu_opts_t o;
        spsw_insitu_opts_default(&o);
        o.node.connect = connect;
        if (listen) o.node.listen = listen;
        o.node.log = log_line;
        o.node.log_user = &s.rank;
        o.node.log_level = SPSW_LOG_WARN;
        o.every = every;
        o.stall_ms = stall_ms;
        if (curve_key) {
            o.node.curve.server_public = curve_key;
            o.node.curve.server_secret = secret;
        }
        o.node.user_rank = s.rank; /* messages name this rank by its MPI rank */
        spsw_insitu_block_t b;
        memset(&b, 0, sizeof b);
        b.data = s.v[s.cur] + block_offset(&s, halo);
        b.dtype = SPSW_F32;
        for (int ax = 0; ax < 3; ax++) {
            b.owned_lo[ax] = s.lo[ax];
            b.owned_hi[ax] = s.lo[ax] + s.n[ax];
            b.halo_lo[ax] = b.halo_hi[ax] = halo;
            b.domain[ax] = s.N[ax];
            b.spacing[ax] = 1.0;
        }
        b.strides[0] = (ptrdiff_t)sizeof(float); /* the array's own: a view when halo < H */
        b.strides[1] = b.strides[0] * s.a[0];
        b.strides[2] = b.strides[1] * s.a[1];
        char err[512];
        int rc = spsw_insitu_create(&in, &o, &b, err, sizeof err);
        if (rc) {
            fprintf(stderr, "grayscott: rank %d: cannot attach to %s: %s\n", s.rank, connect,
                    err[0] ? err : spsw_strerror(rc));
            in = NULL;
        }
    }
    if (s.rank == 0 && !quiet)
        fprintf(stderr, "grayscott: %d ranks (%dx%dx%d), grid %dx%dx%d, %d steps, F %.4f k %.4f%s%s\n", s.nranks,
                s.pdims[0], s.pdims[1], s.pdims[2], s.N[0], s.N[1], s.N[2], steps, s.F, s.k,
                in ? ", rendering through " : "", in ? connect : "");
    FILE *tf = NULL;
    int stopped_here = 0;
    spsw_insitu_stats_t last;
    memset(&last, 0, sizeof last);
    if (times_path && s.rank == 0) tf = fopen(times_path, "w");
    double sum = 0, mx = 0, t_begin = spsw_cli_now_ms();
    int done = 0;
    for (int st = 1; st <= steps; st++) {
        double t0 = spsw_cli_now_ms();
        step(&s);
        if (in) {
            int rc = spsw_insitu_step(in, (uint64_t)st, s.v[s.cur] + block_offset(&s, halo));
            if (rc == SPSW_INSITU_RENDERED && dump_dir) dump(&s, dump_dir, (uint64_t)st);
            if (rc == SPSW_INSITU_STOPPED) stopped_here = 1;
            if (rc < 0) {
                fprintf(stderr, "grayscott: rank %d (pid %ld): rendering stops at step %d: %s\n", s.rank,
                        (long)getpid(), st,
                        spsw_node_errmsg(spsw_insitu_node(in))[0] ? spsw_node_errmsg(spsw_insitu_node(in))
                                                                   : spsw_strerror(rc));
                spsw_insitu_get_stats(in, &last);
                spsw_insitu_destroy(in);
                in = NULL;
                stopped_here = 1;
            }
        }
        double dt = spsw_cli_now_ms() - t0;
        sum += dt;
        done = st;
        if (dt > mx) mx = dt;
        if (tf) fprintf(tf, "%d %.3f %.3f\n", st, t0 - t_begin, dt);
        if (exit_on_stop) { /* all ranks leave at the same step */
            int any = 0;
            MPI_Allreduce(&stopped_here, &any, 1, MPI_INT, MPI_MAX, s.cart);
            if (any) break;
        }
    }
    steps = done;
    if (tf) fclose(tf);
    spsw_insitu_stats_t ist = last;
    if (in) spsw_insitu_get_stats(in, &ist);
    double gmax = 0, gsum = 0;
    unsigned long long fr = ist.frames_rendered, miss = ist.frames_missed, drop = ist.reports_dropped, gfr = 0,
                       gmiss = 0, gdrop = 0;
    double call = ist.max_call_ms, gcall = 0;
    MPI_Reduce(&call, &gcall, 1, MPI_DOUBLE, MPI_MAX, 0, MPI_COMM_WORLD);
    MPI_Reduce(&mx, &gmax, 1, MPI_DOUBLE, MPI_MAX, 0, MPI_COMM_WORLD);
    MPI_Reduce(&sum, &gsum, 1, MPI_DOUBLE, MPI_MAX, 0, MPI_COMM_WORLD);
    MPI_Reduce(&fr, &gfr, 1, MPI_UNSIGNED_LONG_LONG, MPI_MIN, 0, MPI_COMM_WORLD);
    MPI_Reduce(&miss, &gmiss, 1, MPI_UNSIGNED_LONG_LONG, MPI_MAX, 0, MPI_COMM_WORLD);
    MPI_Reduce(&drop, &gdrop, 1, MPI_UNSIGNED_LONG_LONG, MPI_SUM, 0, MPI_COMM_WORLD);
    /* the halo exchange (--halo 0|1): slab bytes received, staging, late frames */
    unsigned long long hrecv = ist.halo_bytes_received, hmax = 0, hsum = 0, hst = ist.halo_stage_bytes, ghst = 0,
                       hlate = ist.halo_late, ghlate = 0;
    unsigned long long hper = fr ? hrecv / fr : 0; /* this rank's bytes per rendered frame */
    MPI_Reduce(&hrecv, &hsum, 1, MPI_UNSIGNED_LONG_LONG, MPI_SUM, 0, MPI_COMM_WORLD);
    MPI_Reduce(&hper, &hmax, 1, MPI_UNSIGNED_LONG_LONG, MPI_MAX, 0, MPI_COMM_WORLD);
    MPI_Reduce(&hst, &ghst, 1, MPI_UNSIGNED_LONG_LONG, MPI_MAX, 0, MPI_COMM_WORLD);
    MPI_Reduce(&hlate, &ghlate, 1, MPI_UNSIGNED_LONG_LONG, MPI_SUM, 0, MPI_COMM_WORLD);
    /* let the last frame's merges finish before leaving */
    if (in) {
        double end = spsw_cli_now_ms() + 200;
        while (spsw_cli_now_ms() < end && spsw_insitu_poll(in, 20) >= 0) {
        }
    }
    spsw_insitu_destroy(in);
    if (s.rank == 0)
        printf("grayscott: steps %d ranks %d grid %d,%d,%d mean_ms %.3f max_ms %.3f frames %llu missed %llu "
               "dropped %llu insitu_max_ms %.3f halo %d halo_recv_bytes %llu halo_frame_bytes_max %llu "
               "halo_stage_bytes_max %llu halo_late %llu\n",
               steps, s.nranks, s.N[0], s.N[1], s.N[2], gsum / steps, gmax, gfr, gmiss, gdrop, gcall, halo, hsum, hmax,
               ghst, ghlate);
    for (int ax = 0; ax < 3; ax++) {
        MPI_Type_free(&s.send_lo[ax]);
        MPI_Type_free(&s.send_hi[ax]);
        MPI_Type_free(&s.recv_lo[ax]);
        MPI_Type_free(&s.recv_hi[ax]);
    }
    for (int b = 0; b < 2; b++) {
        free(s.u[b]);
        free(s.v[b]);
    }
    MPI_Comm_free(&s.cart);
    MPI_Finalize();
    return 0;
}
