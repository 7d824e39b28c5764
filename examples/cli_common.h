/* What the example programs share (spsw-render, spsw-server, spsw-node,
 * spsw-insitu-server, spsw-grayscott): one option parser on getopt_long,
 * the common volume / view / rendering options, one message style, one
 * frame-path formatter, one image writer chosen by extension, one way to
 * open the GL warp, one clock.  Not part of the library API. */
#ifndef SPSW_CLI_COMMON_H
#define SPSW_CLI_COMMON_H

#include <stdint.h>
#include <stdio.h>
#include "spsw.h"

#define SPSW_CLI_EXIT_USAGE 2  /* bad arguments, unreadable or bad input files */
#define SPSW_CLI_DONE (-1)     /* spsw_cli_parse: --help or --version printed; exit 0 */

/* ------------------------------------------------------------ option parsing */

/* One row of an option table.  A table ends with a row whose name and help
 * are both NULL; a row with a NULL name and a help text is a heading of the
 * --help output.  Every option is in exactly one table, so --help lists it
 * once.  (The tables of the programs are data, alike in shape by nature.) */
typedef struct spsw_cli_opt {
    const char *name; /* long name without "--" */
    const char *arg;  /* placeholder of the value ("PATH"), NULL for a flag */
    int id;           /* handed to the group's handler */
    const char *help; /* one or more lines, '\n' between them */
} spsw_cli_opt_t;

#define SPSW_CLI_HEADING(text) {NULL, NULL, 0, text}
#define SPSW_CLI_END {NULL, NULL, 0, NULL}

/* Called for every option given: value is NULL for a flag.  Returns 0, -1
 * for a bad value (the parser says "bad value 'V' for --NAME"), or -2 when
 * the handler has printed its own message. */
typedef int (*spsw_cli_handler_t)(void *user, int id, const char *value);

typedef struct spsw_cli_group {
    const spsw_cli_opt_t *opts;
    spsw_cli_handler_t handle;
    void *user;
} spsw_cli_group_t;

typedef struct spsw_cli_prog {
    const char *name;     /* "spsw-render": in usage, version and every message */
    const char *synopsis; /* usage line(s) after the name, '\n' between them */
    const char *about;    /* what the program does (printed after the usage) */
    const char *epilog;   /* after the options: exit status, notes (may be NULL) */
    const spsw_cli_group_t *groups;
    int ngroups;
} spsw_cli_prog_t;

/* Parse argv with getopt_long against the groups' tables (plus --help, -h
 * and --version): "--opt value" and "--opt=value" both work; an unknown
 * option gets "did you mean --xyz?"; a non-option argument is an error.
 * Returns 0 to go on, SPSW_CLI_DONE after --help / --version (exit 0), or
 * SPSW_CLI_EXIT_USAGE after printing the error. */
int spsw_cli_parse(const spsw_cli_prog_t *p, int argc, char **argv);
void spsw_cli_print_help(const spsw_cli_prog_t *p, FILE *f);

/* Is --help, -h or --version among the arguments?  (spsw-grayscott answers
 * them before MPI_Init, so that they work without mpirun.) */
int spsw_cli_wants_info(int argc, char **argv);

/* Messages: "PROG: error: ...", "PROG: warning: ..." on stderr, PROG as set
 * by spsw_cli_parse (or spsw_cli_set_prog).  spsw_cli_set_quiet(1) silences
 * them (the MPI ranks other than 0). */
void spsw_cli_set_prog(const char *name);
const char *spsw_cli_prog_name(void);
void spsw_cli_set_quiet(int quiet);
void spsw_cli_error(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
void spsw_cli_warning(const char *fmt, ...) __attribute__((format(printf, 1, 2)));

/* The most worker threads a renderer takes (spsw_renderer_set_threads,
 * include/spsw.h): --threads' bound in every program. */
#define SPSW_CLI_MAX_THREADS SPSW_MAX_THREADS

/* Value parsers for handlers: 0 or -1 (nothing printed). */
int spsw_cli_parse_int(const char *s, int min, int max, int *out);
int spsw_cli_parse_double(const char *s, double *out);
/* u8 uint8 uchar byte | u16 uint16 ushort | f32 float32 float single, any case */
int spsw_cli_parse_dtype(const char *s, spsw_dtype_t *out);
#define SPSW_CLI_DTYPE_NAMES                                                                \
    "u8|uint8|uchar|byte, i8|int8|schar, u16|uint16|ushort, i16|int16|short, "           \
    "u32|uint32|uint, i32|int32|int, f32|float32|float|single, f64|float64|double (any case)"

/* ------------------------------------------------------------ common options */

typedef struct spsw_cli {
    const char *volume_path;   /* --volume PATH */
    const char *synthetic;     /* --synthetic NAME[:N] */
    spsw_read_opts_t read_opts;/* --dims X,Y,Z --dtype T --header-bytes B --spacing X,Y,Z --array NAME */
    int allow_trailing;        /* --allow-trailing: a raw file may be longer than its voxels */
    int width, height;         /* --size WxH (default 512x512) */
    int parts;                 /* --parts N (default 1) */
    double azimuth, elevation; /* --azimuth DEG --elevation DEG (defaults 30, 20) */
    double distance;           /* --distance D (world units; 0 = auto) */
    double fov;                /* --perspective FOV_DEG (0 = parallel) */
    float ert;                 /* --ert T (default 1.0 = off) */
    const char *tf_path;       /* --tf FILE */
    const char *tf_preset;     /* --tf preset:NAME (NAME; a whole preset or a colormap) */
    const char *colormap;      /* --colormap NAME */
    const char *opacity;       /* --opacity SPEC */
    const char *out;           /* --out (each program has its own row for it) */
    int stats;                 /* --stats (1 = text on stderr), --stats-json (2) */
    spsw_method_t method;      /* --method shearwarp|raycast */
    spsw_mode_t mode;          /* --mode composite|mip|minip|average (default composite) */
    int has_crop;              /* --crop X0:X1,Y0:Y1,Z0:Z1 */
    spsw_box_t crop;
    int nclip;                 /* --clip A,B,C,D (repeatable) */
    double clip[SPSW_MAX_CLIP_PLANES][4];
    float step;                /* --step S (ray casting, voxels; default 0.5) */
    const char *warp;          /* --warp gl|cpu (NULL = gl when built with it) */
    int threads;               /* --threads N (default 0 = every processor) */
    float background[4];       /* --background R,G,B[,A] (default 0,0,0,1) */
    int no_shading;            /* --no-shading */
    int up_axis;               /* --up x|y|z|-x|-y|-z (default z) */
    double zoom;               /* --zoom Z (default 1) */

    /* Named views and fitting (spsw_cli_named_view_opts) */
    const char *view;          /* --view NAME (NULL: the orbit of --azimuth/--elevation/--up) */
    int fit;                   /* --fit: frame the visible part of the volume */
    const char *orbit_given;   /* "--azimuth", "--elevation" or "--up" when given (excludes --view) */
    spsw_read_info_t info;     /* what the reader found (spsw_cli_load_volume); have_info */
    int have_info;
    int up_superior;           /* --up superior: orbit in the patient's frame (spsw_camera_orbit_superior) */
    spsw_box_t fit_box;        /* the visible box (spsw_cli_load_scene with --fit) */

    /* The transfer function's value range (spsw_cli_range_opts) */
    spsw_range_mode_t range_mode; /* --range robust (default) | minmax */
    int range_fixed;           /* --range LO,HI given */
    double range_lo, range_hi;

    int supersample;           /* --supersample S (shear-warp quality, default 1) */
} spsw_cli_t;

/* The common tables, by theme; a program takes the ones it uses, with
 * spsw_cli_handle_common and its spsw_cli_t as the group's handler and user. */
extern const spsw_cli_opt_t spsw_cli_volume_opts[];  /* --volume --synthetic --dims --dtype ... */
extern const spsw_cli_opt_t spsw_cli_view_opts[];    /* --size --azimuth --elevation --up ... */
/* --view NAME --fit, listed under the View heading; the programs that read
 * a volume (spsw-render, spsw-server: SPSW_CLI_VOLUME_GROUPS) take them */
extern const spsw_cli_opt_t spsw_cli_named_view_opts[];
/* --range robust|minmax|LO,HI, listed under the Look heading (the same
 * programs: SPSW_CLI_VOLUME_GROUPS) */
extern const spsw_cli_opt_t spsw_cli_range_opts[];
extern const spsw_cli_opt_t spsw_cli_look_opts[];    /* --tf --colormap --opacity --no-shading --ert --background */
extern const spsw_cli_opt_t spsw_cli_render_opts[];  /* --method --step --parts --threads --warp */
extern const spsw_cli_opt_t spsw_cli_quality_opts[]; /* --supersample (listed under Rendering) */
extern const spsw_cli_opt_t spsw_cli_stats_opts[];   /* --stats --stats-json */
extern const spsw_cli_opt_t spsw_cli_crop_opts[];    /* --mode --crop --clip */
/* The crop and clip planes of the options into a renderer. */
void spsw_cli_apply_clip(const spsw_cli_t *c, spsw_renderer_t *r);
/* Everything the options say about how a renderer renders: the transfer
 * function tf, shading, early ray termination, mode, crop and clip planes,
 * worker threads (spsw-render; spsw_cli_setup_server is the server's). */
void spsw_cli_setup_renderer(const spsw_cli_t *c, spsw_renderer_t *r, const spsw_tf_t *tf);
int spsw_cli_handle_common(void *cli, int id, const char *value);
#define SPSW_CLI_COMMON_GROUP(table, cli) {table, spsw_cli_handle_common, cli}
/* Every common table, for the programs that render a volume they read. */
#define SPSW_CLI_VOLUME_GROUPS(cli)                                                                     \
    SPSW_CLI_COMMON_GROUP(spsw_cli_volume_opts, cli), SPSW_CLI_COMMON_GROUP(spsw_cli_view_opts, cli),   \
        SPSW_CLI_COMMON_GROUP(spsw_cli_named_view_opts, cli),                                           \
        SPSW_CLI_COMMON_GROUP(spsw_cli_look_opts, cli), SPSW_CLI_COMMON_GROUP(spsw_cli_range_opts, cli),   \
        SPSW_CLI_COMMON_GROUP(spsw_cli_render_opts, cli), SPSW_CLI_COMMON_GROUP(spsw_cli_quality_opts, cli), \
        SPSW_CLI_COMMON_GROUP(spsw_cli_crop_opts, cli),                                                  \
        SPSW_CLI_COMMON_GROUP(spsw_cli_stats_opts, cli)
/* Ids of the common options (a program's own ids stay below SPSW_CLI_ID_COMMON). */
enum { SPSW_CLI_ID_COMMON = 1000 };

void spsw_cli_defaults(spsw_cli_t *c);

/* Check the combination after parsing (exactly one of --volume/--synthetic).
 * Returns 0 or -1 with a message printed. */
int spsw_cli_validate(const spsw_cli_t *c);

/* Load the volume / transfer function / shading; print a message and return a
 * negative spsw status on failure.  A raw volume's file must be exactly
 * header_bytes + dims x dtype size long (longer is accepted with
 * --allow-trailing). */
int spsw_cli_load_volume(spsw_cli_t *c, spsw_volume_t **vol);
int spsw_cli_load_tf(const spsw_cli_t *c, const spsw_volume_t *vol, spsw_tf_t **tf);
/* A raw --volume: its size must match --dims/--dtype/--header-bytes (error
 * said, SPSW_EINVAL); 0 otherwise (and for other files). */
int spsw_cli_check_raw(const spsw_cli_t *c);
/* The transfer function the options ask for over [lo, hi]: --tf FILE, a
 * preset (--tf preset:NAME, --colormap, --opacity) or the default.  The
 * range spsw_cli_load_tf passes is --range LO,HI, else
 * spsw_volume_default_range of --range's mode: by default 0..255 for u8
 * volumes, else the 0.5th..99.5th percentiles of the finite values. */
int spsw_cli_make_tf(const spsw_cli_t *c, double lo, double hi, spsw_tf_t **tf);
void spsw_cli_shading(const spsw_cli_t *c, spsw_shading_t *s);

/* The three above and the camera at c->azimuth, in that order; stops at the
 * first failure (message printed, negative status).  With --fit it keeps
 * the visible box of the volume under the transfer function in c->fit_box. */
int spsw_cli_load_scene(spsw_cli_t *c, spsw_volume_t **vol, spsw_tf_t **tf, spsw_camera_t *cam);

/* Orbit camera for the volume at the given azimuth (the other view options
 * from c); with --view the named view instead (the azimuth is not used:
 * every frame shows that view); with --fit framed on c->fit_box. */
int spsw_cli_camera(const spsw_cli_t *c, const spsw_volume_t *vol, double azimuth, spsw_camera_t *cam);

/* Print a line of stage timings ("--stats") or a JSON object ("--stats-json"). */
void spsw_cli_print_stats(const spsw_cli_t *c, const spsw_stats_t *st, FILE *f);

/* ------------------------------------------------------------ the GL warp */

/* The one fallback policy of every program (also in --help of --warp):
 * --warp cpu, a method other than shear-warp, or a build without OSMesa:
 * the CPU warp.  Otherwise the GL warp; when it cannot be set up, a warning
 * and the CPU warp for the whole run; when it cannot warp one frame (a
 * visible base plane over the texture limit, a GL error), a warning and
 * that frame is warped on the CPU.  A frame never fails for the GL's sake. */
typedef struct spsw_cli_warp {
    spsw_warp_fn fn; /* NULL = the CPU warp */
    void *user;
    void *gl;        /* the spsw_glwarp_t, or NULL */
} spsw_cli_warp_t;
void spsw_cli_warp_open(const spsw_cli_t *c, spsw_cli_warp_t *w);
void spsw_cli_warp_close(spsw_cli_warp_t *w);
#define SPSW_CLI_WARP_POLICY                                                                       \
    "if the GL warp cannot be set up, the CPU warp is used for the run; if it\n"                   \
    "cannot warp a frame, that frame is warped on the CPU (a warning each time)"

/* ------------------------------------------------------------ output */

/* Images by extension (case-insensitive): .png; .ppm (binary P6, RGB, alpha
 * dropped); .pam (P7, RGB_ALPHA); .raw (RGBA, 8 bits per channel, no
 * header, width*height*4 bytes, row-major, top row first).  Anything else
 * is an error. */
#define SPSW_CLI_IMAGE_TYPES ".png, .ppm, .pam or .raw"
/* 0 when path (or a frame pattern) ends in one of the extensions, else -1
 * with a message naming the option. */
int spsw_cli_check_image_path(const char *option, const char *path);
/* Write rgba8 (height rows of stride bytes) to path in the format of its
 * extension.  0, or -1 with "cannot write PATH: <OS cause>" printed. */
int spsw_cli_write_image(const char *path, const uint8_t *rgba8, int width, int height, size_t stride);
/* The same as .raw whatever the extension (spsw-server --raw). */
int spsw_cli_write_raw(const char *path, const uint8_t *rgba8, int width, int height, size_t stride);

/* Frame patterns: a path with at most one %d, %0Nd or %Nd conversion (the
 * frame number) and %% for a per cent sign.  spsw_cli_frame_pattern: 0 (and
 * *nconv = 0 or 1) or -1 for anything else.  spsw_cli_frame_path: the path
 * of one frame; -1 when it does not fit in cap. */
int spsw_cli_frame_pattern(const char *pattern, int *nconv);
#define SPSW_CLI_PATTERN_HELP                                                                      \
    "image path; one %d (e.g. %04d) is replaced by the frame number, %% is a %;\n"                \
    "the extension picks the format: .png, .ppm, .pam or .raw (as spsw-render --out)"
int spsw_cli_frame_path(char *out, size_t cap, const char *pattern, int frame);

/* mkdir -p of the directory part of path.  0 or -1 (errno set). */
int spsw_cli_make_parent_dirs(const char *path);

/* ------------------------------------------------------------ misc */

/* Read a Z85 key (40 characters) from the first line of path, as
 * spsw-server --curve-keygen writes it.  0 or -1. */
int spsw_cli_read_key(const char *path, char out[41]);

/* Monotonic clock in milliseconds. */
double spsw_cli_now_ms(void);

#endif
