/* spsw-synth: write a synthetic volume file of any size without holding it
 * in memory.  The field is computed row by row (one x-run of voxels at a
 * time) and written in chunks of rows, so the writer's memory is a few
 * rows whatever the volume's size.  Raw, NRRD (raw encoding) and NRRD
 * gzip; u8, u16 and f32; fields blobs, sphere, noise and zero, all
 * deterministic (docs/FORMATS.md, "Synthetic files", gives the formulas).
 * With --sparse, plain output skips zero file blocks (a sparse file). */
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>
#ifdef SPSW_SYNTH_ZLIB
#include <zlib.h>
#endif

#include "cli_common.h"

#define NBLOBS 8
#define MAX_AXIS (1 << 20)      /* voxels per axis */
#define CHUNK_BYTES (1u << 20)  /* rows are written in chunks of about this size */
#define HOLE_BLOCK 4096u        /* --sparse: zero runs of this many aligned bytes are skipped */

enum { F_BLOBS, F_SPHERE, F_NOISE, F_ZERO };
enum { FMT_AUTO, FMT_RAW, FMT_NRRD, FMT_NRRD_GZIP };
enum { O_FIELD = 1, O_DIMS, O_DTYPE, O_FORMAT, O_OUT, O_SEED, O_SPARSE, O_LEVEL, O_QUIET };

typedef struct synth {
    int field, format, dims[3], seed, sparse, level, quiet;
    spsw_dtype_t dtype;
    const char *out;
    double blob[NBLOBS][4]; /* centre x, y, z and support radius, normalised coordinates */
} synth_t;

/* ---------------------------------------------------------------- fields */
static double uniform01(uint32_t *s)
{
    *s = *s * 1664525u + 1013904223u;
    return (double)(*s >> 8) / 16777216.0;
}

static void blobs_init(synth_t *S)
{
    uint32_t s = (uint32_t)S->seed;
    for (int b = 0; b < NBLOBS; b++) {
        for (int a = 0; a < 3; a++) S->blob[b][a] = uniform01(&s) * 1.2 - 0.6;
        S->blob[b][3] = 0.15 + 0.25 * uniform01(&s);
    }
}

static double smooth01(double e0, double e1, double x)
{
    double t = (x - e0) / (e1 - e0);
    t = t < 0 ? 0 : (t > 1 ? 1 : t);
    return t * t * (3.0 - 2.0 * t);
}

static uint32_t hash3(uint32_t x, uint32_t y, uint32_t z, uint32_t seed)
{
    /* a linear mix of the four, then MurmurHash3's 32-bit finaliser */
    uint32_t h = (x * 0x8da6b343u) ^ (y * 0xd8163841u) ^ (z * 0xcb1ab31fu) ^ (seed * 0x165667b1u);
    h = (h ^ (h >> 16)) * 0x85ebca6bu;
    h = (h ^ (h >> 13)) * 0xc2b2ae35u;
    return h ^ (h >> 16);
}

/* Normalised coordinate of voxel i on an axis of n voxels: -1 .. 1. */
static double coord(int i, int n)
{
    return -1.0 + (2.0 / (n - 1)) * (double)i;
}

/* The field's values in [0, 1] of the row (y, z) into v[0 .. nx). */
static void field_row(const synth_t *S, int y, int z, double *v)
{
    const int nx = S->dims[0];
    const double py = coord(y, S->dims[1]), pz = coord(z, S->dims[2]);
    if (S->field == F_ZERO || S->field == F_BLOBS) memset(v, 0, (size_t)nx * sizeof *v);
    if (S->field == F_BLOBS) {
        const double h = 2.0 / (nx - 1);
        for (int b = 0; b < NBLOBS; b++) {
            const double dy = py - S->blob[b][1], dz = pz - S->blob[b][2], w2 = S->blob[b][3] * S->blob[b][3];
            const double dyz = dy * dy + dz * dz;
            if (dyz >= w2) continue;
            /* the x-run the support can reach (one voxel of margin; the test below is exact) */
            const double half = sqrt(w2 - dyz);
            int x0 = (int)floor((S->blob[b][0] - half + 1.0) / h) - 1, x1 = (int)ceil((S->blob[b][0] + half + 1.0) / h) + 1;
            if (x0 < 0) x0 = 0;
            if (x1 > nx - 1) x1 = nx - 1;
            for (int x = x0; x <= x1; x++) {
                const double dx = coord(x, nx) - S->blob[b][0], d2 = dx * dx + dyz;
                if (d2 >= w2) continue;
                const double t = 1.0 - d2 / w2;
                v[x] += t * t * t;
            }
        }
        for (int x = 0; x < nx; x++)
            if (v[x] > 1.0) v[x] = 1.0;
    } else if (S->field == F_SPHERE) {
        for (int x = 0; x < nx; x++) {
            const double px = coord(x, nx), r = sqrt(px * px + py * py + pz * pz);
            v[x] = 0.6 * (1.0 - smooth01(0.55, 0.8, r)) + 0.4 * (1.0 - smooth01(0.15, 0.35, r));
        }
    } else if (S->field == F_NOISE) {
        for (int x = 0; x < nx; x++)
            v[x] = (double)(hash3((uint32_t)x, (uint32_t)y, (uint32_t)z, (uint32_t)S->seed) >> 8) / 16777216.0;
    }
}

/* v[0 .. n) into n scalars of the dtype, little endian. */
static void quantise(spsw_dtype_t dt, const double *v, size_t n, unsigned char *out)
{
    for (size_t i = 0; i < n; i++) {
        double c = v[i] < 0 ? 0 : (v[i] > 1 ? 1 : v[i]);
        if (dt == SPSW_U8) {
            out[i] = (unsigned char)floor(c * 255.0 + 0.5);
        } else if (dt == SPSW_U16) {
            unsigned q = (unsigned)floor(c * 65535.0 + 0.5);
            out[2 * i] = (unsigned char)(q & 0xff);
            out[2 * i + 1] = (unsigned char)(q >> 8);
        } else {
            float f = (float)c;
            uint32_t u;
            memcpy(&u, &f, 4);
            for (int k = 0; k < 4; k++) out[4 * i + k] = (unsigned char)(u >> (8 * k));
        }
    }
}

/* ---------------------------------------------------------------- output */
typedef struct writer {
    const char *path;
    int fd, sparse;
    uint64_t off; /* file offset of the next byte */
#ifdef SPSW_SYNTH_ZLIB
    gzFile gz;
#endif
} writer_t;

static int io_fail(const writer_t *w, const char *what)
{
    spsw_cli_error("cannot %s %s: %s", what, w->path, strerror(errno ? errno : EIO));
    return -1;
}

static int pwrite_all(writer_t *w, const unsigned char *p, size_t n, uint64_t off)
{
    while (n) {
        ssize_t got = pwrite(w->fd, p, n, (off_t)off);
        if (got < 0 && errno == EINTR) continue;
        if (got <= 0) return io_fail(w, "write");
        p += got;
        n -= (size_t)got;
        off += (uint64_t)got;
    }
    return 0;
}

static int all_zero(const unsigned char *p, size_t n)
{
    for (size_t i = 0; i < n; i++)
        if (p[i]) return 0;
    return 1;
}

/* n bytes at the writer's offset: plain (zero blocks skipped under
 * --sparse: the file is extended by ftruncate at the end) or deflated. */
static int put(writer_t *w, const unsigned char *p, size_t n)
{
#ifdef SPSW_SYNTH_ZLIB
    if (w->gz) {
        if (gzwrite(w->gz, p, (unsigned)n) != (int)n) {
            int zerr = 0;
            spsw_cli_error("cannot write %s: %s", w->path, gzerror(w->gz, &zerr));
            return -1;
        }
        w->off += n;
        return 0;
    }
#endif
    size_t i = 0;
    while (i < n) {
        /* one piece up to the next aligned block boundary */
        size_t piece = HOLE_BLOCK - (size_t)((w->off + i) % HOLE_BLOCK);
        if (piece > n - i) piece = n - i;
        if (w->sparse && all_zero(p + i, piece)) {
            i += piece;
            continue;
        }
        size_t j = i + piece; /* merge the following non-zero pieces into one write */
        while (j < n) {
            size_t q = n - j < HOLE_BLOCK ? n - j : HOLE_BLOCK;
            if (w->sparse && all_zero(p + j, q)) break;
            j += q;
        }
        if (pwrite_all(w, p + i, j - i, w->off + i)) return -1;
        i = j;
    }
    w->off += n;
    return 0;
}

static const char *dtype_nrrd(spsw_dtype_t dt)
{
    return dt == SPSW_U8 ? "uint8" : dt == SPSW_U16 ? "uint16" : "float";
}

static const char *field_name(int f)
{
    static const char *names[] = {"blobs", "sphere", "noise", "zero"};
    return names[f];
}

static int write_header(const synth_t *S, writer_t *w)
{
    if (S->format == FMT_RAW) return 0;
    char h[512];
    int len = snprintf(h, sizeof h,
                       "NRRD0004\n# spsw-synth: field %s, seed %d\ntype: %s\ndimension: 3\nsizes: %d %d %d\n"
                       "spacings: 1 1 1\n%sencoding: %s\n\n",
                       field_name(S->field), S->seed, dtype_nrrd(S->dtype), S->dims[0], S->dims[1], S->dims[2],
                       S->dtype == SPSW_U8 ? "" : "endian: little\n", S->format == FMT_NRRD_GZIP ? "gzip" : "raw");
    if (pwrite_all(w, (const unsigned char *)h, (size_t)len, 0)) return -1;
    w->off = (uint64_t)len;
    return 0;
}

static int open_data(const synth_t *S, writer_t *w)
{
    if (S->format != FMT_NRRD_GZIP) return 0;
#ifdef SPSW_SYNTH_ZLIB
    if (lseek(w->fd, (off_t)w->off, SEEK_SET) < 0) return io_fail(w, "seek in");
    int dup_fd = dup(w->fd);
    if (dup_fd < 0) return io_fail(w, "open");
    char mode[8];
    snprintf(mode, sizeof mode, "wb%d", S->level);
    w->gz = gzdopen(dup_fd, mode);
    if (!w->gz) {
        close(dup_fd);
        return io_fail(w, "start the gzip stream of");
    }
    w->off = 0; /* counts inflated bytes from here */
    return 0;
#else
    (void)w;
    spsw_cli_error("--format nrrd-gzip needs spsw-synth built with zlib");
    return -1;
#endif
}

static int close_data(writer_t *w, uint64_t total)
{
#ifdef SPSW_SYNTH_ZLIB
    if (w->gz) {
        int zrc = gzclose(w->gz);
        w->gz = NULL;
        if (zrc != Z_OK) {
            spsw_cli_error("cannot finish the gzip stream of %s (zlib error %d)", w->path, zrc);
            return -1;
        }
        return 0;
    }
#endif
    if (ftruncate(w->fd, (off_t)total) != 0) return io_fail(w, "extend");
    return 0;
}

/* The whole file: header, then the rows in file order, CHUNK_BYTES at a time. */
static int write_volume(const synth_t *S)
{
    const size_t nx = (size_t)S->dims[0], es = spsw_dtype_size(S->dtype);
    const size_t rows_per_chunk = CHUNK_BYTES / (nx * es) ? CHUNK_BYTES / (nx * es) : 1;
    double *v = malloc(nx * sizeof *v);
    unsigned char *buf = malloc(rows_per_chunk * nx * es);
    writer_t w;
    memset(&w, 0, sizeof w);
    w.path = S->out;
    w.fd = -1;
    w.sparse = S->format != FMT_NRRD_GZIP && S->sparse;
    int rc = -1;
    if (!v || !buf) {
        spsw_cli_error("out of memory for %zu rows of %zu voxels", rows_per_chunk, nx);
        goto done;
    }
    w.fd = open(S->out, O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (w.fd < 0) {
        io_fail(&w, "create");
        goto done;
    }
    if (write_header(S, &w) || open_data(S, &w)) goto done;
    size_t used = 0;
    for (int z = 0; z < S->dims[2]; z++)
        for (int y = 0; y < S->dims[1]; y++) {
            field_row(S, y, z, v);
            quantise(S->dtype, v, nx, buf + used * nx * es);
            if (++used == rows_per_chunk) {
                if (put(&w, buf, used * nx * es)) goto done;
                used = 0;
            }
        }
    if (used && put(&w, buf, used * nx * es)) goto done;
    if (close_data(&w, w.off)) goto done;
    rc = 0;
done:
#ifdef SPSW_SYNTH_ZLIB
    if (w.gz) gzclose(w.gz);
#endif
    if (w.fd >= 0 && close(w.fd) != 0 && rc == 0) rc = io_fail(&w, "close");
    if (rc && w.fd >= 0) unlink(S->out);
    free(v);
    free(buf);
    return rc;
}

/* ---------------------------------------------------------------- options */
static const spsw_cli_opt_t synth_opts[] = {
    SPSW_CLI_HEADING("Volume:"),
    {"field", "NAME", O_FIELD,
     "blobs (default: 8 smooth blobs of compact support, zero elsewhere),\n"
     "sphere (a soft ball with a denser core), noise (white noise, dense),\n"
     "zero (every voxel 0)"},
    {"dims", "N|X,Y,Z", O_DIMS, "voxels per axis, each 2.." "1048576 (required)"},
    {"dtype", "T", O_DTYPE, "u8 (default), u16 or f32 (values 0..1 scaled to 255 / 65535)"},
    {"seed", "S", O_SEED, "seed of the blobs' placement and of the noise (default 1)"},
    SPSW_CLI_HEADING("File:"),
    {"out", "FILE", O_OUT, "the file to write (required; replaced if it exists)"},
    {"format", "F", O_FORMAT,
     "raw (voxels only, x fastest, little endian), nrrd (attached header,\n"
     "raw encoding) or nrrd-gzip; default: nrrd for a .nrrd FILE, else raw"},
    {"level", "L", O_LEVEL, "gzip level 1..9 (default 1)"},
    {"sparse", NULL, O_SPARSE,
     "raw and nrrd: leave aligned 4096-byte runs of zero bytes as holes\n"
     "(a sparse file: the zero parts of the field take no disk space)"},
    {"quiet", NULL, O_QUIET, "print nothing on success"},
    SPSW_CLI_END};

static int parse_dims(const char *s, int d[3])
{
    char *end;
    for (int i = 0; i < 3; i++) {
        errno = 0;
        long v = strtol(s, &end, 10);
        if (errno || end == s || v < 2 || v > MAX_AXIS) return -1;
        d[i] = (int)v;
        if (i == 0 && *end == 0) {
            d[1] = d[2] = d[0];
            return 0;
        }
        if (i < 2 && *end != ',') return -1;
        s = end + 1;
    }
    return *end ? -1 : 0;
}

static int handle(void *user, int id, const char *val)
{
    synth_t *S = user;
    switch (id) {
    case O_FIELD:
        for (int f = F_BLOBS; f <= F_ZERO; f++)
            if (!strcmp(val, field_name(f))) {
                S->field = f;
                return 0;
            }
        return -1;
    case O_DIMS: return parse_dims(val, S->dims);
    case O_DTYPE:
        if (spsw_cli_parse_dtype(val, &S->dtype) || (S->dtype != SPSW_U8 && S->dtype != SPSW_U16 && S->dtype != SPSW_F32)) {
            spsw_cli_error("bad value '%s' for --dtype: u8, u16 or f32", val);
            return -2;
        }
        return 0;
    case O_FORMAT:
        S->format = !strcmp(val, "raw") ? FMT_RAW : !strcmp(val, "nrrd") ? FMT_NRRD
                  : !strcmp(val, "nrrd-gzip") ? FMT_NRRD_GZIP : -1;
        return S->format < 0 ? -1 : 0;
    case O_OUT: S->out = val; return 0;
    case O_SEED: return spsw_cli_parse_int(val, 0, 2147483647, &S->seed);
    case O_LEVEL: return spsw_cli_parse_int(val, 1, 9, &S->level);
    case O_SPARSE: S->sparse = 1; return 0;
    case O_QUIET: S->quiet = 1; return 0;
    }
    return -1;
}

static int ends_with(const char *s, const char *suffix)
{
    size_t a = strlen(s), b = strlen(suffix);
    return a >= b && !strcasecmp(s + a - b, suffix);
}

int main(int argc, char **argv)
{
    synth_t S;
    memset(&S, 0, sizeof S);
    S.field = F_BLOBS;
    S.dtype = SPSW_U8;
    S.seed = 1;
    S.level = 1;
    const spsw_cli_group_t groups[] = {{synth_opts, handle, &S}};
    const spsw_cli_prog_t prog = {
        "spsw-synth", "--dims N|X,Y,Z --out FILE [options]",
        "Write a synthetic volume file of any size, computed and written a few rows at a time\n"
        "(the memory used does not depend on the volume's size), for tests and benchmarks of\n"
        "data larger than one machine. The same options always give the same file.",
        "Prints what it wrote and the options that read it (raw files: --dims, --dtype).\n"
        "Exit status: 0 written, 2 bad arguments, 1 the file could not be written (it is removed).",
        groups, 1};
    int pr = spsw_cli_parse(&prog, argc, argv);
    if (pr) return pr == SPSW_CLI_DONE ? 0 : pr;
    if (!S.out || !S.dims[0]) {
        spsw_cli_error("--dims and --out are required (see --help)");
        return SPSW_CLI_EXIT_USAGE;
    }
    if (S.format == FMT_AUTO) S.format = ends_with(S.out, ".nrrd") ? FMT_NRRD : FMT_RAW;
    if (S.sparse && S.format == FMT_NRRD_GZIP) {
        spsw_cli_error("--sparse applies to raw and nrrd output, not to nrrd-gzip");
        return SPSW_CLI_EXIT_USAGE;
    }
    blobs_init(&S);
    if (write_volume(&S)) return 1;
    if (!S.quiet) {
        struct stat st;
        unsigned long long disk = stat(S.out, &st) == 0 ? (unsigned long long)st.st_blocks * 512ull : 0;
        unsigned long long vox = (unsigned long long)S.dims[0] * S.dims[1] * S.dims[2];
        printf("wrote %s: %dx%dx%d %s, field %s, seed %d, %s, %llu voxel bytes, %llu bytes on disk\n", S.out,
               S.dims[0], S.dims[1], S.dims[2], dtype_nrrd(S.dtype), field_name(S.field), S.seed,
               S.format == FMT_RAW ? "raw" : S.format == FMT_NRRD ? "nrrd raw" : "nrrd gzip",
               vox * spsw_dtype_size(S.dtype), disk);
        if (S.format == FMT_RAW)
            printf("  --dims %d,%d,%d --dtype %s\n", S.dims[0], S.dims[1], S.dims[2],
                   S.dtype == SPSW_U8 ? "u8" : S.dtype == SPSW_U16 ? "u16" : "f32");
    }
    return 0;
}
