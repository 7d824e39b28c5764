/* Options shared by spsw-render and spsw-server: volume, view, transfer
 * function, image size and output.  Not part of the library API. */
#ifndef SPSW_CLI_COMMON_H
#define SPSW_CLI_COMMON_H

#include <stdio.h>
#include "spsw.h"

#define SPSW_CLI_EXIT_USAGE 2  /* bad arguments, unreadable or bad input files */

typedef struct spsw_cli {
    const char *volume_path;   /* --volume PATH */
    const char *synthetic;     /* --synthetic NAME[:N] */
    spsw_read_opts_t read_opts;/* --dims X,Y,Z --dtype u8|u16|f32 --header-bytes B --spacing X,Y,Z */
    int width, height;         /* --size WxH (default 512x512) */
    int parts;                 /* --parts N (default 1) */
    double azimuth, elevation; /* --azimuth DEG --elevation DEG (defaults 30, 20) */
    double distance;           /* --distance D (world units; 0 = auto) */
    double fov;                /* --perspective FOV_DEG (0 = parallel) */
    float ert;                 /* --ert T (default 1.0 = off) */
    const char *tf_path;       /* --tf FILE */
    const char *out;           /* --out FILE.png */
    int stats;                 /* --stats (1 = text on stderr), --stats-json (2) */
    spsw_method_t method;      /* --method shearwarp|raycast */
    float step;                /* --step S (ray casting, voxels; default 0.5) */
    const char *warp;          /* --warp gl|cpu (NULL = gl when built with it) */
    int threads;               /* --threads N (default 1) */
    float background[4];       /* --background R,G,B[,A] (default 0,0,0,1) */
    int no_shading;            /* --no-shading */
    int up_axis;               /* --up x|y|z|-x|-y|-z (default z) */
    double zoom;               /* --zoom Z (default 1) */
} spsw_cli_t;

void spsw_cli_defaults(spsw_cli_t *c);

/* Consume option argv[*i] (and its value, advancing *i) if it is one of the
 * common options.  Returns 1 if consumed, 0 if not a common option, -1 on a
 * bad value (a message is printed to stderr). */
int spsw_cli_parse_common(spsw_cli_t *c, int argc, char **argv, int *i);

/* Check the combination after parsing (exactly one of --volume/--synthetic ...).
 * Returns 0 or -1 with a message printed. */
int spsw_cli_validate(const spsw_cli_t *c);

void spsw_cli_print_common_help(FILE *f);

/* Load the volume / transfer function / shading; print a message and return a
 * negative spsw status on failure. */
int spsw_cli_load_volume(const spsw_cli_t *c, spsw_volume_t **vol);
int spsw_cli_load_tf(const spsw_cli_t *c, const spsw_volume_t *vol, spsw_tf_t **tf);
void spsw_cli_shading(const spsw_cli_t *c, spsw_shading_t *s);

/* Orbit camera for the volume at the given azimuth (the other view options from c). */
int spsw_cli_camera(const spsw_cli_t *c, const spsw_volume_t *vol, double azimuth, spsw_camera_t *cam);

/* Print a line of stage timings ("--stats") or a JSON object ("--stats-json"). */
void spsw_cli_print_stats(const spsw_cli_t *c, const spsw_stats_t *st, FILE *f);

/* Read a Z85 key (40 characters) from the first line of path, as
 * spsw-server --curve-keygen writes it.  0 or -1. */
int spsw_cli_read_key(const char *path, char out[41]);

/* Monotonic clock in milliseconds. */
double spsw_cli_now_ms(void);

#endif
