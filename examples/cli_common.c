/* What the example programs share: see cli_common.h. */
#include "cli_common.h"

#include <errno.h>
#include <getopt.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <time.h>

#ifdef SPSW_HAVE_GL
#include "spsw_gl.h"
#endif

/* ================================================================ messages */

static const char *g_prog = "spsw";
static int g_quiet;

void spsw_cli_set_prog(const char *name) { g_prog = name; }
const char *spsw_cli_prog_name(void) { return g_prog; }
void spsw_cli_set_quiet(int quiet) { g_quiet = quiet; }

static void vmessage(const char *kind, const char *fmt, va_list ap)
{
    if (g_quiet) return;
    fprintf(stderr, "%s: %s", g_prog, kind);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
}

void spsw_cli_error(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vmessage("error: ", fmt, ap);
    va_end(ap);
}

void spsw_cli_warning(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vmessage("warning: ", fmt, ap);
    va_end(ap);
}

/* ================================================================ option parsing */

#define MAX_OPTS 128
#define ID_HELP 'h'
#define ID_VERSION 1
#define OPT_BASE 256 /* getopt_long's val of option k of the flat table */

typedef struct flat {
    const spsw_cli_opt_t *opt[MAX_OPTS];
    const spsw_cli_group_t *group[MAX_OPTS];
    struct option lo[MAX_OPTS + 3];
    int n;
} flat_t;

static int flatten(const spsw_cli_prog_t *p, flat_t *t)
{
    t->n = 0;
    for (int g = 0; g < p->ngroups; g++)
        for (const spsw_cli_opt_t *o = p->groups[g].opts; o->name || o->help; o++) {
            if (!o->name) continue;
            if (t->n == MAX_OPTS) return -1;
            t->opt[t->n] = o;
            t->group[t->n] = &p->groups[g];
            t->lo[t->n] = (struct option){o->name, o->arg ? required_argument : no_argument, NULL, OPT_BASE + t->n};
            t->n++;
        }
    t->lo[t->n] = (struct option){"help", no_argument, NULL, ID_HELP};
    t->lo[t->n + 1] = (struct option){"version", no_argument, NULL, ID_VERSION};
    t->lo[t->n + 2] = (struct option){NULL, 0, NULL, 0};
    return 0;
}

/* Levenshtein distance of a and b (each cut at 63 characters). */
static int edit_distance(const char *a, const char *b)
{
    int la = (int)strlen(a), lb = (int)strlen(b);
    if (la > 63) la = 63;
    if (lb > 63) lb = 63;
    int row[64];
    for (int j = 0; j <= lb; j++) row[j] = j;
    for (int i = 1; i <= la; i++) {
        int diag = row[0];
        row[0] = i;
        for (int j = 1; j <= lb; j++) {
            int up = row[j];
            int best = diag + (a[i - 1] != b[j - 1]);
            if (up + 1 < best) best = up + 1;
            if (row[j - 1] + 1 < best) best = row[j - 1] + 1;
            row[j] = best;
            diag = up;
        }
    }
    return row[lb];
}

/* "unknown option '--NAME'" with the nearest option as a suggestion, or
 * "ambiguous" when NAME abbreviates several. */
static void unknown_option(const flat_t *t, const char *arg)
{
    char name[64];
    const char *s = arg[0] == '-' && arg[1] == '-' ? arg + 2 : arg;
    snprintf(name, sizeof name, "%.*s", (int)strcspn(s, "="), s);
    size_t len = strlen(name);
    char amb[512] = "";
    int nprefix = 0, best = -1, best_d = 1 << 30;
    for (int k = 0; t->lo[k].name; k++) {
        const char *cand = t->lo[k].name;
        if (len && !strncmp(cand, name, len)) {
            size_t u = strlen(amb);
            snprintf(amb + u, sizeof amb - u, "%s--%s", nprefix ? ", " : "", cand);
            nprefix++;
        }
        int d = edit_distance(name, cand);
        if (d < best_d) {
            best_d = d;
            best = k;
        }
    }
    if (nprefix > 1) {
        spsw_cli_error("ambiguous option '--%s' (%s) (see --help)", name, amb);
        return;
    }
    int limit = (int)len / 3 > 2 ? (int)len / 3 : 2;
    if (best >= 0 && best_d <= limit)
        spsw_cli_error("unknown option '--%s'; did you mean --%s? (see --help)", name, t->lo[best].name);
    else
        spsw_cli_error("unknown option '--%s' (see --help)", name);
}

static void print_version(const spsw_cli_prog_t *p)
{
    printf("%s %d.%d.%d (libspsw %s)\n", p->name, SPSW_VERSION_MAJOR, SPSW_VERSION_MINOR, SPSW_VERSION_PATCH,
           spsw_version_string());
}

int spsw_cli_wants_info(int argc, char **argv)
{
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--")) break;
        if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h") || !strcmp(argv[i], "--version")) return 1;
    }
    return 0;
}

int spsw_cli_parse(const spsw_cli_prog_t *p, int argc, char **argv)
{
    static flat_t t;
    spsw_cli_set_prog(p->name);
    if (flatten(p, &t) < 0) {
        spsw_cli_error("too many options (raise MAX_OPTS in cli_common.c)");
        return SPSW_CLI_EXIT_USAGE;
    }
    opterr = 0;
    optind = 1;
    for (;;) {
        int prev = optind;
        int v = getopt_long(argc, argv, ":h", t.lo, NULL);
        if (v == -1) break;
        if (v == ID_HELP) {
            spsw_cli_print_help(p, stdout);
            return SPSW_CLI_DONE;
        }
        if (v == ID_VERSION) {
            print_version(p);
            return SPSW_CLI_DONE;
        }
        if (v == ':') {
            if (optopt >= OPT_BASE) spsw_cli_error("option --%s needs a value (see --help)", t.opt[optopt - OPT_BASE]->name);
            else spsw_cli_error("option '%s' needs a value (see --help)", argv[optind - 1]);
            return SPSW_CLI_EXIT_USAGE;
        }
        if (v == '?') {
            if (optopt >= OPT_BASE) spsw_cli_error("option --%s takes no value (see --help)", t.opt[optopt - OPT_BASE]->name);
            else if (optopt == ID_HELP || optopt == ID_VERSION) spsw_cli_error("option '%s' takes no value", argv[optind - 1]);
            else if (optopt) spsw_cli_error("unknown option '-%c' (see --help)", optopt);
            else unknown_option(&t, argv[optind - 1 >= prev ? optind - 1 : prev]);
            return SPSW_CLI_EXIT_USAGE;
        }
        int k = v - OPT_BASE;
        const spsw_cli_group_t *g = t.group[k];
        int rc = g->handle(g->user, t.opt[k]->id, t.opt[k]->arg ? optarg : NULL);
        if (rc == -1) spsw_cli_error("bad value '%s' for --%s (see --help)", optarg ? optarg : "", t.opt[k]->name);
        if (rc < 0) return SPSW_CLI_EXIT_USAGE;
    }
    if (optind < argc) {
        spsw_cli_error("unexpected argument '%s' (options start with --; see --help)", argv[optind]);
        return SPSW_CLI_EXIT_USAGE;
    }
    return 0;
}

/* "  --name ARG" in a 25-column field, then the help's lines. */
static void print_opt(FILE *f, const char *name, const char *arg, const char *help)
{
    char lhs[96];
    snprintf(lhs, sizeof lhs, "  --%s%s%s", name, arg ? " " : "", arg ? arg : "");
    int col = 25, w = (int)strlen(lhs);
    fputs(lhs, f);
    if (w > col - 2) {
        fputc('\n', f);
        w = 0;
    }
    for (const char *s = help; *s;) {
        size_t n = strcspn(s, "\n");
        fprintf(f, "%*s%.*s\n", col - w, "", (int)n, s);
        w = 0;
        s += n;
        if (*s) s++;
    }
}

static void print_lines(FILE *f, const char *first, const char *indent, const char *text)
{
    const char *lead = first;
    for (const char *s = text; *s;) {
        size_t n = strcspn(s, "\n");
        fprintf(f, "%s%.*s\n", lead, (int)n, s);
        lead = indent;
        s += n;
        if (*s) s++;
    }
}

void spsw_cli_print_help(const spsw_cli_prog_t *p, FILE *f)
{
    char first[64], indent[64];
    snprintf(first, sizeof first, "usage: %s ", p->name);
    snprintf(indent, sizeof indent, "%*s%s ", 7, "", p->name);
    print_lines(f, first, indent, p->synopsis);
    if (p->about) print_lines(f, "", "", p->about);
    fputc('\n', f);
    for (int g = 0; g < p->ngroups; g++)
        for (const spsw_cli_opt_t *o = p->groups[g].opts; o->name || o->help; o++) {
            if (!o->name) fprintf(f, "%s\n", o->help);
            else print_opt(f, o->name, o->arg, o->help);
        }
    fprintf(f, "General:\n");
    print_opt(f, "help", NULL, "this text (also -h)");
    print_opt(f, "version", NULL, "print the program's and the library's version and exit");
    if (p->epilog) {
        fputc('\n', f);
        print_lines(f, "", "", p->epilog);
    }
}

/* ================================================================ value parsers */

int spsw_cli_parse_double(const char *s, double *out)
{
    char *end;
    errno = 0;
    double v = strtod(s, &end);
    if (errno || end == s || *end || !isfinite(v)) return -1;
    *out = v;
    return 0;
}

int spsw_cli_parse_int(const char *s, int min, int max, int *out)
{
    char *end;
    errno = 0;
    long v = strtol(s, &end, 10);
    if (errno || end == s || *end || v < min || v > max) return -1;
    *out = (int)v;
    return 0;
}

int spsw_cli_parse_dtype(const char *s, spsw_dtype_t *out)
{
    static const struct { const char *name; spsw_dtype_t t; } names[] = {
        {"u8", SPSW_U8},   {"uint8", SPSW_U8},    {"uchar", SPSW_U8},   {"byte", SPSW_U8},
        {"u16", SPSW_U16}, {"uint16", SPSW_U16},  {"ushort", SPSW_U16}, {"f32", SPSW_F32},
        {"float32", SPSW_F32}, {"float", SPSW_F32}, {"single", SPSW_F32},
        {"i8", SPSW_I8},   {"int8", SPSW_I8},     {"schar", SPSW_I8},
        {"i16", SPSW_I16}, {"int16", SPSW_I16},   {"short", SPSW_I16},
        {"i32", SPSW_I32}, {"int32", SPSW_I32},   {"int", SPSW_I32},
        {"u32", SPSW_U32}, {"uint32", SPSW_U32},  {"uint", SPSW_U32},
        {"f64", SPSW_F64}, {"float64", SPSW_F64}, {"double", SPSW_F64},
    };
    for (size_t k = 0; k < sizeof names / sizeof names[0]; k++)
        if (!strcasecmp(s, names[k].name)) {
            *out = names[k].t;
            return 0;
        }
    return -1;
}

static int parse_list(const char *s, double *v, int min_n, int max_n)
{
    int n = 0;
    const char *p = s;
    while (n < max_n) {
        char *end;
        errno = 0;
        v[n] = strtod(p, &end);
        if (errno || end == p || !isfinite(v[n])) return -1;
        n++;
        if (*end == 0) break;
        if (*end != ',' && *end != 'x') return -1;
        p = end + 1;
    }
    if (*p && n == max_n && strchr(p, ',')) return -1;
    return n >= min_n ? n : -1;
}

/* ================================================================ common options */

enum {
    C_VOLUME = SPSW_CLI_ID_COMMON, C_SYNTHETIC, C_DIMS, C_DTYPE, C_HEADER_BYTES, C_SPACING, C_ALLOW_TRAILING,
    C_ARRAY, C_SIZE, C_AZIMUTH, C_ELEVATION, C_UP, C_DISTANCE, C_PERSPECTIVE, C_ZOOM, C_TF, C_COLORMAP, C_OPACITY, C_NO_SHADING,
    C_ERT, C_BACKGROUND, C_METHOD, C_STEP, C_PARTS, C_THREADS, C_WARP, C_STATS, C_STATS_JSON, C_MODE,
    C_CROP, C_CLIP, C_SUPERSAMPLE
};

const spsw_cli_opt_t spsw_cli_volume_opts[] = {
    SPSW_CLI_HEADING("Volume:"),
    {"volume", "PATH", C_VOLUME, ".den (VolPack), .nrrd/.nhdr, .nii/.nii.gz/.hdr, .vti, or raw with --dims/--dtype"},
    {"dims", "X,Y,Z", C_DIMS, "raw volume size"},
    {"dtype", "TYPE", C_DTYPE, "raw scalar type (little endian):\n" SPSW_CLI_DTYPE_NAMES},
    {"header-bytes", "B", C_HEADER_BYTES, "raw: bytes to skip before the data"},
    {"allow-trailing", NULL, C_ALLOW_TRAILING,
     "raw: accept a file longer than B + X*Y*Z*size (by default an error\n"
     "that names both sizes)"},
    {"spacing", "X,Y,Z", C_SPACING, "voxel spacing (default from the file, else 1,1,1)"},
    {"array", "NAME", C_ARRAY, ".vti: the point-data array to read (default: active Scalars, else first)"},
    {"synthetic", "NAME[:N]", C_SYNTHETIC, "marschner-lobb (f32, default 41^3), sphere (u8, 64^3), blobs (u8, 128^3)"},
    SPSW_CLI_END};

const spsw_cli_opt_t spsw_cli_view_opts[] = {
    SPSW_CLI_HEADING("View:"),
    {"size", "WxH", C_SIZE, "screen size (default 512x512)"},
    {"azimuth", "DEG", C_AZIMUTH, "orbit azimuth around the up axis (default 30; 0 looks from -y)"},
    {"elevation", "DEG", C_ELEVATION, "orbit elevation (default 20)"},
    {"up", "x|y|z|-x|-y|-z|superior", C_UP,
     "world axis that points up on screen (default z; brainsmall.den: -y);\n"
     "superior: the patient's, by a NIfTI file's orientation (azimuth 0 = anterior)"},
    {"distance", "D", C_DISTANCE, "eye distance from the centre, world units (default: fit)"},
    {"perspective", "FOV_DEG", C_PERSPECTIVE, "perspective projection with this vertical field of view (default parallel)"},
    {"zoom", "Z", C_ZOOM, "magnify by Z about the screen centre (default 1: the bounding sphere fits)"},
    SPSW_CLI_END};

/* Named views and fitting: a table of its own (no heading: --help lists it
 * under "View:", after spsw_cli_view_opts) */
enum { C_VIEW = SPSW_CLI_ID_COMMON + 500, C_FIT };

#define VIEW_NAMES "anterior, posterior, left, right, superior, inferior, +x, -x, +y, -y, +z, -z"

const spsw_cli_opt_t spsw_cli_named_view_opts[] = {
    {"view", "NAME", C_VIEW,
     "look at the volume from a side: anterior, posterior, left, right (superior\n"
     "up), superior, inferior (anterior up) by the file's RAS+ orientation\n"
     "(NIfTI); +x, -x, +y, -y (+z up), +z, -z (+y up) for any volume; not with\n"
     "--azimuth, --elevation or --up"},
    {"fit", NULL, C_FIT,
     "frame the visible part (voxels the transfer function gives opacity > 0)\n"
     "instead of the whole domain; --zoom then magnifies that"},
    SPSW_CLI_END};

const spsw_cli_opt_t spsw_cli_look_opts[] = {
    SPSW_CLI_HEADING("Look:"),
    {"tf", "FILE|preset:NAME", C_TF,
     "transfer function file, or a whole preset: ct-bone, ct-soft-tissue (CT in\n"
     "Hounsfield units), mri (docs/TF.md); default suits 8-bit MRI/CT"},
    {"colormap", "NAME", C_COLORMAP, "colour by a colormap over the value range: viridis, magma,\n"
     "inferno, plasma, gray, bone, cool-warm"},
    {"opacity", "SPEC", C_OPACITY,
     "opacity by a preset: linear, sigmoid:CENTER,WIDTH, ramp:LO,HI or step:V,\n"
     "positions as fractions of the value range in [0,1], optionally *AMAX\n"
     "(\"ramp:0.2,0.6*0.5\"); default linear, or the --tf preset's; the colours\n"
     "are gray without --colormap; the value range is --range's"},
    {"no-shading", NULL, C_NO_SHADING, "emission-absorption only"},
    {"ert", "T", C_ERT, "early ray termination threshold in (0,1]; 1 = off (default)"},
    {"background", "R,G,B[,A]", C_BACKGROUND, "background colour in [0,1] (default 0,0,0,1)"},
    SPSW_CLI_END};

/* The value range: a table of its own (no heading: --help lists it under
 * "Look:", after spsw_cli_look_opts) */
enum { C_RANGE = SPSW_CLI_ID_COMMON + 520 };

const spsw_cli_opt_t spsw_cli_range_opts[] = {
    {"range", "robust|minmax|LO,HI", C_RANGE,
     "the value range of the transfer function: robust (default) is 0..255\n"
     "for 8-bit data, else the 0.5th..99.5th percentiles of the finite values;\n"
     "minmax the exact finite min..max; LO,HI a fixed range"},
    SPSW_CLI_END};

const spsw_cli_opt_t spsw_cli_render_opts[] = {
    SPSW_CLI_HEADING("Rendering:"),
    {"method", "shearwarp|raycast", C_METHOD, "renderer (default shearwarp)"},
    {"step", "S", C_STEP, "ray-casting step in voxels (default 0.5)"},
    {"parts", "N", C_PARTS, "partition into N boxes, rendered separately and composited (default 1)"},
    {"threads", "N", C_THREADS, "worker threads per renderer, 0 = every processor (default 0)"},
    {"warp", "gl|cpu", C_WARP,
     "warp by OpenGL texture mapping (OSMesa) or on the CPU (default gl if built);\n" SPSW_CLI_WARP_POLICY},
    SPSW_CLI_END};

/* Shear-warp quality: a table of its own (no heading: --help lists it under
 * "Rendering:"), so that spsw-insitu-server takes it without the rest */
const spsw_cli_opt_t spsw_cli_quality_opts[] = {
    {"supersample", "S", C_SUPERSAMPLE,
     "shear-warp quality 1..4: S x S base-plane pixels a voxel and S samples a\n"
     "voxel along the view, against stripes and magnification blur (default 1;\n"
     "costs about S^3; docs/QUALITY.md)"},
    SPSW_CLI_END};

const spsw_cli_opt_t spsw_cli_crop_opts[] = {
    SPSW_CLI_HEADING("Render mode, cropping and clipping:"),
    {"mode", "composite|mip|minip|average", C_MODE,
     "what a ray makes of its samples: composite (emission-absorption with\n"
     "the transfer function and shading, the default), mip / minip (maximum /\n"
     "minimum intensity projection) or average (X-ray-like); the projected\n"
     "value is coloured by the transfer function (docs/CLI.md)"},
    {"crop", "X0:X1,Y0:Y1,Z0:Z1", C_CROP,
     "render only the voxel index range [X0,X1) x [Y0,Y1) x [Z0,Z1) (what a\n"
     "partition box with those bounds renders; --parts splits the crop)"},
    {"clip", "A,B,C,D", C_CLIP,
     "keep the side A*x + B*y + C*z + D >= 0 of a plane, in world coordinates\n"
     "(voxel spacing, the volume centred on the origin); up to 6 --clip"},
    SPSW_CLI_END};

const spsw_cli_opt_t spsw_cli_stats_opts[] = {
    SPSW_CLI_HEADING("Timings:"),
    {"stats", NULL, C_STATS, "stage timings on stderr"},
    {"stats-json", NULL, C_STATS_JSON, "the same as one JSON object"},
    SPSW_CLI_END};

void spsw_cli_defaults(spsw_cli_t *c)
{
    memset(c, 0, sizeof *c);
    c->width = c->height = 512;
    c->parts = 1;
    c->azimuth = 30;
    c->elevation = 20;
    c->ert = 1.0f;
    c->method = SPSW_SHEARWARP;
    c->step = 0.5f;
    c->supersample = 1;
    c->threads = 0; /* every processor */
    c->background[3] = 1.0f;
    c->up_axis = SPSW_AXIS_POS_Z;
    c->zoom = 1.0;
}

static int handle_volume(spsw_cli_t *c, int id, const char *v)
{
    double l[4];
    int n;
    switch (id) {
    case C_VOLUME: c->volume_path = v; return 0;
    case C_SYNTHETIC: c->synthetic = v; return 0;
    case C_ARRAY: c->read_opts.array = v; return 0;
    case C_ALLOW_TRAILING: c->allow_trailing = 1; return 0;
    case C_DIMS:
        if (parse_list(v, l, 3, 3) != 3) return -1;
        for (int k = 0; k < 3; k++) {
            if (!(l[k] >= 2 && l[k] <= 65536) || l[k] != floor(l[k])) return -1;
            c->read_opts.dims[k] = (int)l[k];
        }
        return 0;
    case C_DTYPE:
        if (spsw_cli_parse_dtype(v, &c->read_opts.dtype) == 0) return 0;
        spsw_cli_error("bad value '%s' for --dtype: the types are " SPSW_CLI_DTYPE_NAMES, v);
        return -2;
    case C_HEADER_BYTES:
        if (spsw_cli_parse_int(v, 0, 2147483647, &n)) return -1;
        c->read_opts.header_bytes = (size_t)n;
        return 0;
    case C_SPACING:
        if (parse_list(v, l, 3, 3) != 3 || !(l[0] > 0 && l[1] > 0 && l[2] > 0)) return -1;
        for (int k = 0; k < 3; k++) c->read_opts.spacing[k] = l[k];
        return 0;
    }
    return 1;
}

static int handle_view(spsw_cli_t *c, int id, const char *v)
{
    double d, l[4];
    switch (id) {
    case C_SIZE:
        if (parse_list(v, l, 2, 2) != 2 || l[0] < 1 || l[1] < 1 || l[0] > 16384 || l[1] > 16384 ||
            l[0] != floor(l[0]) || l[1] != floor(l[1]))
            return -1;
        c->width = (int)l[0];
        c->height = (int)l[1];
        return 0;
    case C_AZIMUTH: return spsw_cli_parse_double(v, &c->azimuth);
    case C_ELEVATION: return spsw_cli_parse_double(v, &c->elevation);
    case C_DISTANCE:
        if (spsw_cli_parse_double(v, &d) || d < 0) return -1;
        c->distance = d;
        return 0;
    case C_PERSPECTIVE:
        if (spsw_cli_parse_double(v, &d) || !(d > 0 && d < 170)) return -1;
        c->fov = d;
        return 0;
    case C_ZOOM:
        if (spsw_cli_parse_double(v, &d) || !(d > 0.01 && d < 100)) return -1;
        c->zoom = d;
        return 0;
    case C_UP: {
        static const char *ax[] = {"x", "y", "z", "-x", "-y", "-z"};
        for (int k = 0; k < 6; k++)
            if (!strcasecmp(v, ax[k]) || (v[0] == '+' && !strcasecmp(v + 1, ax[k]))) {
                c->up_axis = k;
                return 0;
            }
        return -1;
    }
    }
    return 1;
}

/* Does the library know this colormap / preset / opacity spec?  0, or -1
 * after the message (the library's: it lists the known names or forms). */
static int check_preset(const char *opt, const char *name, const char *opacity)
{
    spsw_tf_t *tf = NULL;
    char err[512] = "";
    int rc = spsw_tf_create_preset(&tf, name, opacity, 0.0, 1.0, 2, NULL, err, sizeof err);
    spsw_tf_destroy(tf);
    if (rc < 0) spsw_cli_error("bad value '%s' for %s: %s", opacity ? opacity : name, opt,
                               err[0] ? err : spsw_strerror(rc));
    return rc < 0 ? -1 : 0;
}

/* --tf FILE excludes --colormap and --opacity; --tf preset:NAME excludes
 * --colormap (whichever comes second is the error). */
static int look_conflict(const spsw_cli_t *c)
{
    if (c->tf_path && (c->colormap || c->opacity)) {
        spsw_cli_error("--tf FILE gives colours and opacity itself: drop --%s, or use --tf preset:NAME",
                       c->colormap ? "colormap" : "opacity");
        return -2;
    }
    if (c->tf_preset && c->colormap) {
        spsw_cli_error("--tf preset:%s comes with its own colours: give --tf preset:NAME or --colormap, "
                       "not both", c->tf_preset);
        return -2;
    }
    return 0;
}

static int handle_look(spsw_cli_t *c, int id, const char *v)
{
    double d, l[4];
    int n;
    switch (id) {
    case C_TF:
        if (!strncmp(v, "preset:", 7)) {
            if (check_preset("--tf", v + 7, NULL) < 0) return -2;
            c->tf_preset = v + 7;
            c->tf_path = NULL;
        } else {
            c->tf_path = v;
            c->tf_preset = NULL;
        }
        return look_conflict(c);
    case C_COLORMAP:
        if (check_preset("--colormap", v, NULL) < 0) return -2;
        c->colormap = v;
        return look_conflict(c);
    case C_OPACITY:
        if (check_preset("--opacity", "gray", v) < 0) return -2;
        c->opacity = v;
        return look_conflict(c);
    case C_NO_SHADING: c->no_shading = 1; return 0;
    case C_ERT:
        if (spsw_cli_parse_double(v, &d) || !(d > 0 && d <= 1)) return -1;
        c->ert = (float)d;
        return 0;
    case C_BACKGROUND:
        n = parse_list(v, l, 3, 4);
        if (n < 3) return -1;
        for (int k = 0; k < n; k++)
            if (!(l[k] >= 0 && l[k] <= 1)) return -1;
        for (int k = 0; k < 3; k++) c->background[k] = (float)l[k];
        c->background[3] = n == 4 ? (float)l[3] : 1.0f;
        return 0;
    }
    return 1;
}

static int handle_render(spsw_cli_t *c, int id, const char *v)
{
    double d;
    switch (id) {
    case C_METHOD:
        if (!strcasecmp(v, "shearwarp")) c->method = SPSW_SHEARWARP;
        else if (!strcasecmp(v, "raycast")) c->method = SPSW_RAYCAST;
        else return -1;
        return 0;
    case C_STEP:
        if (spsw_cli_parse_double(v, &d) || !(d >= 0.01 && d <= 16)) return -1;
        c->step = (float)d;
        return 0;
    case C_PARTS: return spsw_cli_parse_int(v, 1, 4096, &c->parts);
    case C_SUPERSAMPLE: return spsw_cli_parse_int(v, 1, SPSW_MAX_SUPERSAMPLE, &c->supersample);
    case C_THREADS: return spsw_cli_parse_int(v, 0, SPSW_CLI_MAX_THREADS, &c->threads);
    case C_WARP:
        if (strcmp(v, "gl") && strcmp(v, "cpu")) return -1;
        c->warp = v;
        return 0;
    case C_STATS: c->stats = 1; return 0;
    case C_STATS_JSON: c->stats = 2; return 0;
    }
    return 1;
}

/* "A:B" as a half-open range, A < B. */
static int parse_range(const char *s, int *lo, int *hi)
{
    char *e;
    long a = strtol(s, &e, 10);
    if (e == s || *e != ':') return -1;
    const char *t = e + 1;
    long b = strtol(t, &e, 10);
    if (e == t || (*e && *e != ',') || a < 0 || b > INT_MAX || a >= b) return -1;
    *lo = (int)a;
    *hi = (int)b;
    return (int)(e - s);
}

static int handle_crop(spsw_cli_t *c, int id, const char *v)
{
    switch (id) {
    case C_MODE:
        if (spsw_mode_parse(v, &c->mode) == SPSW_OK) return 0;
        spsw_cli_error("bad value '%s' for --mode: the modes are composite, mip (max), minip (min), average (mean)", v);
        return -2;
    case C_CROP: {
        const char *p = v;
        for (int d = 0; d < 3; d++) {
            int n = parse_range(p, &c->crop.lo[d], &c->crop.hi[d]);
            if (n < 0 || (d < 2 && p[n] != ',') || (d == 2 && p[n])) {
                spsw_cli_error("bad value '%s' for --crop: give X0:X1,Y0:Y1,Z0:Z1, voxel index ranges with "
                               "0 <= lo < hi", v);
                return -2;
            }
            p += n + 1;
        }
        c->has_crop = 1;
        return 0;
    }
    case C_CLIP: {
        double q[4];
        char *e;
        const char *p = v;
        for (int i = 0; i < 4; i++) {
            q[i] = strtod(p, &e);
            if (e == p || !isfinite(q[i]) || (i < 3 ? *e != ',' : *e != 0)) {
                spsw_cli_error("bad value '%s' for --clip: give A,B,C,D (finite numbers)", v);
                return -2;
            }
            p = e + 1;
        }
        if (q[0] == 0 && q[1] == 0 && q[2] == 0) {
            spsw_cli_error("bad value '%s' for --clip: the normal (A, B, C) is zero", v);
            return -2;
        }
        if (c->nclip >= SPSW_MAX_CLIP_PLANES) {
            spsw_cli_error("more than %d --clip planes", SPSW_MAX_CLIP_PLANES);
            return -2;
        }
        memcpy(c->clip[c->nclip++], q, sizeof q);
        return 0;
    }
    }
    return 1;
}

void spsw_cli_apply_clip(const spsw_cli_t *c, spsw_renderer_t *r)
{
    spsw_renderer_set_crop(r, c->has_crop ? &c->crop : NULL);
    spsw_renderer_set_clip_planes(r, (const double(*)[4])c->clip, c->nclip);
}

void spsw_cli_setup_renderer(const spsw_cli_t *c, spsw_renderer_t *r, const spsw_tf_t *tf)
{
    spsw_shading_t sh;
    spsw_cli_shading(c, &sh);
    spsw_renderer_set_tf(r, tf);
    spsw_renderer_set_shading(r, &sh);
    spsw_renderer_set_ert(r, c->ert);
    spsw_renderer_set_mode(r, c->mode);
    spsw_cli_apply_clip(c, r);
    spsw_renderer_set_threads(r, c->threads);
}

/* --view and --fit; notes --azimuth, --elevation and --up (they exclude
 * --view, whichever comes second is the error) and passes them on (1). */
static int handle_named_view(spsw_cli_t *c, int id, const char *v)
{
    const char *orbit = id == C_AZIMUTH ? "--azimuth" : id == C_ELEVATION ? "--elevation" : id == C_UP ? "--up" : NULL;
    if (orbit) {
        c->orbit_given = orbit;
        if (id == C_UP) {
            c->up_superior = !strcasecmp(v, "superior");
            if (c->up_superior && !strcmp(spsw_cli_prog_name(), "spsw-insitu-server")) {
                spsw_cli_error("--up superior needs a volume file's orientation (spsw-render, spsw-server); "
                               "in situ, give --up x, y, z, -x, -y or -z");
                return -2;
            }
            if (!c->view) return c->up_superior ? 0 : 1;
        }
        if (!c->view) return 1;
    } else if (id == C_VIEW) {
        if (spsw_view_is_anatomical(v) < 0) {
            spsw_cli_error("bad value '%s' for --view: the views are " VIEW_NAMES, v);
            return -2;
        }
        c->view = v;
        if (!c->orbit_given) return 0;
    } else if (id == C_FIT) {
        c->fit = 1;
        return 0;
    } else {
        return 1;
    }
    spsw_cli_error("--view %s sets the direction and the up axis itself: drop %s (or --view)", c->view,
                   c->orbit_given);
    return -2;
}

/* --range robust|minmax|LO,HI; 1 for another option. */
static int handle_range(spsw_cli_t *c, int id, const char *v)
{
    if (id != C_RANGE) return 1;
    double l[2];
    c->range_fixed = 0;
    if (!strcasecmp(v, "robust")) c->range_mode = SPSW_RANGE_ROBUST;
    else if (!strcasecmp(v, "minmax")) c->range_mode = SPSW_RANGE_MINMAX;
    else if (parse_list(v, l, 2, 2) == 2 && l[1] > l[0]) {
        c->range_fixed = 1;
        c->range_lo = l[0];
        c->range_hi = l[1];
    } else {
        spsw_cli_error("bad value '%s' for --range: robust, minmax, or LO,HI with HI > LO", v);
        return -2;
    }
    return 0;
}

int spsw_cli_handle_common(void *cli, int id, const char *value)
{
    spsw_cli_t *c = cli;
    int rc = handle_named_view(c, id, value);
    if (rc == 1) rc = handle_range(c, id, value);
    if (rc == 1) rc = handle_volume(c, id, value);
    if (rc == 1) rc = handle_crop(c, id, value);
    if (rc == 1) rc = handle_view(c, id, value);
    if (rc == 1) rc = handle_look(c, id, value);
    if (rc == 1) rc = handle_render(c, id, value);
    if (rc == 1) {
        spsw_cli_error("internal: option id %d has no handler", id);
        return -2;
    }
    return rc;
}

int spsw_cli_validate(const spsw_cli_t *c)
{
    if (!c->volume_path == !c->synthetic) {
        spsw_cli_error("give exactly one of --volume PATH or --synthetic NAME[:N]");
        return -1;
    }
    return 0;
}

/* ================================================================ loading */

static int ends_with(const char *s, const char *suf)
{
    size_t a = strlen(s), b = strlen(suf);
    return a >= b && !strcasecmp(s + a - b, suf);
}

/* Does the library read path as raw?  (The dispatch of spsw_volume_read:
 * by extension, .img only when dims are given.) */
static int read_as_raw(const char *path, const spsw_read_opts_t *o)
{
    static const char *known[] = {".den", ".nrrd", ".nhdr", ".vti", ".nii", ".nii.gz", ".hdr", ".hdr.gz"};
    for (size_t k = 0; k < sizeof known / sizeof known[0]; k++)
        if (ends_with(path, known[k])) return 0;
    if (ends_with(path, ".img.gz")) return 0;
    return o->dims[0] > 0 && spsw_dtype_size(o->dtype) > 0;
}

/* A raw file must hold header_bytes + dims x dtype size bytes exactly
 * (more with --allow-trailing).  0 or -1 with a message. */
static int check_raw_size(const spsw_cli_t *c)
{
    const spsw_read_opts_t *o = &c->read_opts;
    struct stat st;
    if (stat(c->volume_path, &st) != 0 || !S_ISREG(st.st_mode)) return 0; /* the reader says why */
    size_t elem = spsw_dtype_size(o->dtype);
    unsigned long long want = (unsigned long long)o->header_bytes +
                              (unsigned long long)o->dims[0] * (unsigned long long)o->dims[1] *
                                  (unsigned long long)o->dims[2] * elem;
    unsigned long long have = (unsigned long long)st.st_size;
    if (have == want || (have > want && c->allow_trailing)) return 0;
    spsw_cli_error("%s is %llu bytes, but --header-bytes %zu + %dx%dx%d voxels x %zu bytes = %llu bytes: %s",
                   c->volume_path, have, o->header_bytes, o->dims[0], o->dims[1], o->dims[2], elem, want,
                   have < want ? "truncated (check --dims, --dtype and --header-bytes)"
                               : "extra bytes at the end (check --dims, --dtype and --header-bytes, "
                                 "or pass --allow-trailing to ignore them)");
    return -1;
}

int spsw_cli_check_raw(const spsw_cli_t *c)
{
    if (c->volume_path && read_as_raw(c->volume_path, &c->read_opts) && check_raw_size(c) < 0) return SPSW_EINVAL;
    return 0;
}

int spsw_cli_load_volume(spsw_cli_t *c, spsw_volume_t **vol)
{
    int rc;
    c->have_info = 0;
    if (c->synthetic) {
        rc = spsw_volume_synthetic(vol, c->synthetic, 0, NULL);
        if (rc < 0)
            spsw_cli_error("--synthetic %s: %s (names: marschner-lobb, sphere, blobs; N in 2..2048)", c->synthetic,
                           spsw_strerror(rc));
        return rc;
    }
    if (read_as_raw(c->volume_path, &c->read_opts) && check_raw_size(c) < 0) return SPSW_EINVAL;
    char err[512] = "";
    rc = spsw_volume_read_info(vol, c->volume_path, &c->read_opts, &c->info, err, sizeof err);
    if (rc < 0) spsw_cli_error("%s", err[0] ? err : spsw_strerror(rc));
    c->have_info = rc >= 0;
    return rc;
}

int spsw_cli_load_tf(const spsw_cli_t *c, const spsw_volume_t *vol, spsw_tf_t **tf)
{
    double lo = c->range_lo, hi = c->range_hi;
    if (!c->range_fixed) {
        int rc = spsw_volume_default_range(vol, c->range_mode, &lo, &hi);
        if (rc == SPSW_ERANGE) {
            spsw_cli_error("%s: the volume has no finite value (all NaN or infinite): no value range for the "
                           "transfer function", c->volume_path ? c->volume_path : "the volume");
            return SPSW_ERANGE;
        }
        if (rc < 0) {
            spsw_cli_error("value range: %s", spsw_strerror(rc));
            return rc;
        }
    }
    return spsw_cli_make_tf(c, lo, hi, tf);
}

int spsw_cli_make_tf(const spsw_cli_t *c, double lo, double hi, spsw_tf_t **tf)
{
    int rc;
    char err[512] = "";
    if (c->tf_path) {
        rc = spsw_tf_read(tf, c->tf_path, lo, hi, NULL, err, sizeof err);
        if (rc < 0) spsw_cli_error("%s", err[0] ? err : spsw_strerror(rc));
    } else if (c->tf_preset || c->colormap || c->opacity || c->mode != SPSW_MODE_COMPOSITE) {
        /* a projection without a look of its own: gray with linear opacity,
         * so the projected value reads as brightness */
        const char *name = c->tf_preset ? c->tf_preset : c->colormap ? c->colormap : "gray";
        rc = spsw_tf_create_preset(tf, name, c->opacity, lo, hi, 0, NULL, err, sizeof err);
        if (rc < 0) spsw_cli_error("transfer function %s: %s", name, err[0] ? err : spsw_strerror(rc));
    } else {
        rc = spsw_tf_create_default(tf, lo, hi, NULL);
        if (rc < 0) spsw_cli_error("default transfer function: %s", spsw_strerror(rc));
    }
    return rc;
}

void spsw_cli_shading(const spsw_cli_t *c, spsw_shading_t *s)
{
    spsw_shading_default(s);
    if (c->no_shading) s->enabled = 0;
}

/* Does the volume read carry an anatomical (RAS+) orientation?  NIfTI's
 * sform, qform or pixdim (method 1: the identity is RAS by definition). */
static int has_anatomy(const spsw_cli_t *c)
{
    const char *o = c->info.orient_source;
    return c->have_info && (!strcmp(o, "sform") || !strcmp(o, "qform") || !strcmp(o, "pixdim"));
}

/* The message when `what` needs an anatomical orientation the volume lacks. */
static void no_anatomy(const spsw_cli_t *c, const char *what, const char *instead)
{
    spsw_cli_error("%s needs the volume's anatomical orientation, which only NIfTI files carry; "
                   "%s has %s: use %s", what, c->volume_path ? c->volume_path : "a synthetic volume",
                   c->have_info ? (strcmp(c->info.orient_source, "vti") ? "none" : "VTK axes, not RAS") : "none",
                   instead);
}

/* The camera of --view NAME.  0 or a negative status after the message. */
static int named_view(const spsw_cli_t *c, const spsw_volume_desc_t *d, spsw_camera_t *cam)
{
    const int anat = spsw_view_is_anatomical(c->view);
    if (anat && !has_anatomy(c)) {
        char what[64];
        snprintf(what, sizeof what, "--view %s", c->view);
        no_anatomy(c, what, "+x, -x, +y, -y, +z or -z");
        return SPSW_EINVAL;
    }
    int rc = spsw_camera_view(cam, c->view, anat ? (const double(*)[3])c->info.axes : NULL, d->domain, d->spacing,
                              c->distance, c->fov, c->width, c->height);
    if (rc < 0) spsw_cli_error("--view %s: %s", c->view, spsw_strerror(rc));
    return rc;
}

int spsw_cli_camera(const spsw_cli_t *c, const spsw_volume_t *vol, double azimuth, spsw_camera_t *cam)
{
    spsw_volume_desc_t d;
    spsw_volume_get_desc(vol, &d);
    int rc;
    if (c->view) {
        if ((rc = named_view(c, &d, cam)) < 0) return rc;
    } else if (c->up_superior) {
        if (!has_anatomy(c)) {
            no_anatomy(c, "--up superior", "--up x, y, z, -x, -y or -z");
            return SPSW_EINVAL;
        }
        rc = spsw_camera_orbit_superior(cam, (const double(*)[3])c->info.axes, d.domain, d.spacing, azimuth,
                                        c->elevation, c->distance, c->fov, c->width, c->height);
    } else {
        rc = spsw_camera_orbit_axis(cam, d.domain, d.spacing, c->up_axis, azimuth, c->elevation, c->distance,
                                    c->fov, c->width, c->height);
    }
    if (rc == 0 && c->fit) rc = spsw_camera_fit_box(cam, d.domain, d.spacing, &c->fit_box, 0.05);
    if (rc == 0 && c->zoom != 1.0) rc = spsw_camera_zoom(cam, c->zoom);
    if (rc < 0) spsw_cli_error("camera: %s", spsw_strerror(rc));
    return rc;
}

int spsw_cli_load_scene(spsw_cli_t *c, spsw_volume_t **vol, spsw_tf_t **tf, spsw_camera_t *cam)
{
    int rc = spsw_cli_load_volume(c, vol);
    if (rc >= 0) rc = spsw_cli_load_tf(c, *vol, tf);
    if (rc >= 0 && c->fit && spsw_volume_visible_box(*vol, *tf, &c->fit_box) == SPSW_ERANGE)
        spsw_cli_warning("--fit: the transfer function makes no voxel visible; framing the whole volume");
    if (rc >= 0) rc = spsw_cli_camera(c, *vol, c->azimuth, cam);
    return rc;
}

void spsw_cli_print_stats(const spsw_cli_t *c, const spsw_stats_t *st, FILE *f)
{
    const char *fmt = c->stats == 2
        ? "{\"method\":\"%s\",\"parts\":%d,\"size\":[%d,%d],\"base_plane\":[%d,%d],"
          "\"factor_ms\":%.3f,\"render_ms\":%.3f,\"composite_ms\":%.3f,\"warp_ms\":%.3f,"
          "\"total_ms\":%.3f}\n"
        : "stats: method=%s parts=%d size=%dx%d base=%dx%d factor=%.2fms render=%.2fms "
          "composite=%.2fms warp=%.2fms total=%.2fms\n";
    fprintf(f, fmt, c->method == SPSW_RAYCAST ? "raycast" : "shearwarp", st->parts, c->width, c->height,
            st->base_width, st->base_height, st->factor_ms, st->render_ms, st->composite_ms, st->warp_ms,
            st->total_ms);
}

/* ================================================================ the GL warp */

#ifdef SPSW_HAVE_GL
/* The GL warp, falling back to the CPU warp for a frame it cannot do. */
static int warp_gl_or_cpu(void *user, const spsw_factor_t *f, const spsw_plane_t *base, const float bg[4],
                          uint8_t *rgba8, int width, int height, size_t stride)
{
    int rc = spsw_glwarp_warp(user, f, base, bg, rgba8, width, height, stride);
    if (rc < 0) {
        spsw_cli_warning("GL warp failed (%s); this frame uses the CPU warp", spsw_glwarp_errmsg(user));
        rc = spsw_warp_cpu(f, base, bg, rgba8, width, height, stride);
    }
    return rc;
}
#endif

void spsw_cli_warp_open(const spsw_cli_t *c, spsw_cli_warp_t *w)
{
    memset(w, 0, sizeof *w);
    int want_gl = c->method == SPSW_SHEARWARP && (!c->warp || !strcmp(c->warp, "gl"));
#ifdef SPSW_HAVE_GL
    if (!want_gl) return;
    char err[256] = "";
    spsw_glwarp_opts_t go;
    memset(&go, 0, sizeof go);
    go.threads = c->threads;
    spsw_glwarp_t *gl = NULL;
    if (spsw_glwarp_create(&gl, &go, err, sizeof err) < 0) {
        spsw_cli_warning("OpenGL warp unavailable (%s); using the CPU warp", err);
        return;
    }
    w->gl = gl;
    w->fn = warp_gl_or_cpu;
    w->user = gl;
#else
    if (want_gl && c->warp) spsw_cli_warning("built without OSMesa; using the CPU warp");
#endif
}

void spsw_cli_warp_close(spsw_cli_warp_t *w)
{
#ifdef SPSW_HAVE_GL
    spsw_glwarp_destroy(w->gl);
#endif
    memset(w, 0, sizeof *w);
}

/* ================================================================ output */

typedef enum { IMG_PNG, IMG_PPM, IMG_PAM, IMG_RAW, IMG_UNKNOWN } img_format_t;

static img_format_t image_format(const char *path)
{
    const char *slash = strrchr(path, '/');
    const char *dot = strrchr(slash ? slash : path, '.');
    if (!dot) return IMG_UNKNOWN;
    if (!strcasecmp(dot, ".png")) return IMG_PNG;
    if (!strcasecmp(dot, ".ppm")) return IMG_PPM;
    if (!strcasecmp(dot, ".pam")) return IMG_PAM;
    if (!strcasecmp(dot, ".raw")) return IMG_RAW;
    return IMG_UNKNOWN;
}

int spsw_cli_check_image_path(const char *option, const char *path)
{
    if (image_format(path) != IMG_UNKNOWN) return 0;
    const char *slash = strrchr(path, '/');
    const char *dot = strrchr(slash ? slash : path, '.');
    if (dot) spsw_cli_error("%s %s: cannot write '%s' images; the file name must end in " SPSW_CLI_IMAGE_TYPES,
                            option, path, dot);
    else spsw_cli_error("%s %s: no extension; the file name must end in " SPSW_CLI_IMAGE_TYPES, option, path);
    return -1;
}

/* rows of the image as RGB (drop alpha) or RGBA */
static int write_rows(FILE *fp, const uint8_t *px, int width, int height, size_t stride, int channels)
{
    uint8_t *row = malloc((size_t)width * 4);
    if (!row) {
        errno = ENOMEM;
        return -1;
    }
    int ok = 1;
    for (int y = 0; y < height && ok; y++) {
        const uint8_t *s = px + (size_t)y * stride;
        for (int x = 0; x < width; x++)
            memcpy(row + (size_t)x * channels, s + (size_t)x * 4, (size_t)channels);
        ok = fwrite(row, (size_t)channels, (size_t)width, fp) == (size_t)width;
    }
    free(row);
    return ok ? 0 : -1;
}

static int write_image(const char *path, img_format_t fmt, const uint8_t *rgba8, int width, int height,
                       size_t stride)
{
    uint8_t *png = NULL;
    size_t png_len = 0;
    if (fmt == IMG_PNG) {
        int rc = spsw_encode_png(rgba8, width, height, stride, &png, &png_len);
        if (rc < 0) {
            spsw_cli_error("cannot encode %s: %s", path, spsw_strerror(rc));
            return -1;
        }
    }
    errno = 0;
    FILE *fp = fopen(path, "wb");
    int ok = fp != NULL;
    if (ok && fmt == IMG_PNG) ok = fwrite(png, 1, png_len, fp) == png_len;
    if (ok && fmt == IMG_PPM) ok = fprintf(fp, "P6\n%d %d\n255\n", width, height) > 0 &&
                                   write_rows(fp, rgba8, width, height, stride, 3) == 0;
    if (ok && fmt == IMG_PAM)
        ok = fprintf(fp, "P7\nWIDTH %d\nHEIGHT %d\nDEPTH 4\nMAXVAL 255\nTUPLTYPE RGB_ALPHA\nENDHDR\n", width,
                     height) > 0 &&
             write_rows(fp, rgba8, width, height, stride, 4) == 0;
    if (ok && fmt == IMG_RAW) ok = write_rows(fp, rgba8, width, height, stride, 4) == 0;
    int err = ok ? 0 : errno;
    if (fp && fclose(fp) != 0 && ok) {
        ok = 0;
        err = errno;
    }
    spsw_free(png);
    if (!ok) {
        spsw_cli_error("cannot write %s: %s", path, err ? strerror(err) : "write error");
        return -1;
    }
    return 0;
}

int spsw_cli_write_image(const char *path, const uint8_t *rgba8, int width, int height, size_t stride)
{
    img_format_t fmt = image_format(path);
    if (fmt == IMG_UNKNOWN) return spsw_cli_check_image_path("--out", path);
    return write_image(path, fmt, rgba8, width, height, stride);
}

int spsw_cli_write_raw(const char *path, const uint8_t *rgba8, int width, int height, size_t stride)
{
    return write_image(path, IMG_RAW, rgba8, width, height, stride);
}

int spsw_cli_frame_pattern(const char *pattern, int *nconv)
{
    *nconv = 0;
    for (const char *s = pattern; *s; s++) {
        if (*s != '%') continue;
        s++;
        if (*s == '%') continue;
        while (*s >= '0' && *s <= '9') s++;
        if (*s != 'd') return -1;
        (*nconv)++;
    }
    return *nconv <= 1 ? 0 : -1;
}

int spsw_cli_frame_path(char *out, size_t cap, const char *pattern, int frame)
{
    size_t k = 0;
    int nconv;
    if (cap == 0 || spsw_cli_frame_pattern(pattern, &nconv) < 0) return -1;
    for (const char *s = pattern; *s; s++) {
        char num[32] = "";
        if (*s != '%') num[0] = *s;
        else if (*++s == '%') num[0] = '%';
        else {
            int zero = *s == '0', width = 0;
            while (*s >= '0' && *s <= '9') width = width * 10 + (*s++ - '0');
            snprintf(num, sizeof num, zero ? "%0*d" : "%*d", width > 20 ? 20 : width, frame);
        }
        size_t n = strlen(num);
        if (k + n + 1 > cap) return -1;
        memcpy(out + k, num, n);
        k += n;
    }
    out[k] = '\0';
    return 0;
}

int spsw_cli_make_parent_dirs(const char *path)
{
    char buf[4096];
    if (snprintf(buf, sizeof buf, "%s", path) >= (int)sizeof buf) {
        errno = ENAMETOOLONG;
        return -1;
    }
    char *slash = strrchr(buf, '/');
    if (!slash || slash == buf) return 0;
    *slash = '\0';
    for (char *p = buf + 1; *p; p++) {
        if (*p != '/') continue;
        *p = '\0';
        if (mkdir(buf, 0777) != 0 && errno != EEXIST) return -1;
        *p = '/';
    }
    if (mkdir(buf, 0777) != 0 && errno != EEXIST) return -1;
    return 0;
}

/* ================================================================ misc */

double spsw_cli_now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

int spsw_cli_read_key(const char *path, char out[41])
{
    FILE *f = fopen(path, "r");
    if (!f) return -1;
    char buf[128] = "";
    int ok = fgets(buf, sizeof buf, f) != NULL;
    fclose(f);
    if (!ok) return -1;
    buf[strcspn(buf, "\r\n ")] = '\0';
    if (strlen(buf) != 40) return -1;
    memcpy(out, buf, 41);
    return 0;
}
