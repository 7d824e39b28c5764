/* Shared pieces of the spsw benchmark harnesses (bench/): clocks, order
 * statistics, JSON records, the benchmark volumes, the VolPack-comparable
 * transfer function and shading, the rotation of views. */
#ifndef SPSW_BENCH_COMMON_H
#define SPSW_BENCH_COMMON_H

#include <stddef.h>
#include <stdio.h>

#include "spsw.h"

/* Monotonic clock, milliseconds. */
double bench_now_ms(void);
/* CPU time of the calling thread, milliseconds: the time it really ran,
 * whatever else shares the core (a shared machine's time-slicing does not
 * count; cache and memory-bandwidth effects still do). */
double bench_cpu_ms(void);

/* Order statistics of n samples (the array is sorted in place). */
typedef struct bench_stat {
    double median, min, max;
    int n;
} bench_stat_t;
void bench_stat(double *v, int n, bench_stat_t *out);

/* One JSON record on `out` (one line).  `extra` is either NULL or a string
 * of further `"key": value` pairs without the braces. */
typedef struct bench_rec {
    const char *experiment, *method, *volume;
    int dims[3];
    int image;               /* screen side in pixels (square screens); 0 = n/a */
    int nodes, threads;
    const char *metric, *unit;
    const char *extra;       /* may be NULL */
} bench_rec_t;
void bench_emit(FILE *out, const bench_rec_t *r, const bench_stat_t *s);

/* Parse "1,2,4" into ints; returns the count or -1. */
int bench_parse_ints(const char *s, int *out, int max);

/*
 * The benchmark volumes (u8, owned):
 *   "head"        brainsmall.den (128x128x84) resampled along z to 128x128x120
 *                 by linear interpolation, z spacing scaled so the shape stays;
 *   "neuron"      a procedural neuron-like field (soma and branching
 *                 dendrites) of the paper's neuron size 386x258x197;
 *   "cube256"     spsw_volume_synthetic("blobs", 256);
 *   "brainsmall"  brainsmall.den as it is;
 * ":S" after a name divides every side by S (quick runs), e.g. "neuron:4".
 * den_path: brainsmall.den.  err gets a message on failure.
 */
int bench_volume(spsw_volume_t **out, const char *name, const char *den_path, char *err,
                 size_t errlen);

/* The transfer function of VolPack's example (classifyvolume.c): opacity =
 * density ramp 0 -> 1 over 0..24 (then 1) times gradient-magnitude ramp
 * 0 -> 1 over 5..20 (then 1); white.  256 entries over 0..255. */
int bench_tf(spsw_tf_t **out);
/* VolPack's example material and light (ambient .18, diffuse .35, specular
 * .39, shininess 10, one white light along (0.3, 0.3, 1)). */
void bench_shading(spsw_shading_t *s);
/* Early ray termination threshold used on both sides (VolPack's example
 * VP_MAX_RAY_OPACITY). */
#define BENCH_ERT 0.95f

/* View v of a rotation of nviews views about the vertical axis: azimuth
 * 360 * v / nviews, elevation 20 degrees, parallel projection, the volume's
 * bounding sphere filling the screen height. */
int bench_camera(spsw_camera_t *cam, const spsw_volume_t *vol, int v, int nviews, int w, int h);

/* Index of the i-th of `frames` views spread evenly over a rotation of
 * nviews (frames <= nviews: distinct views; more: the rotation repeats). */
int bench_view_index(int i, int frames, int nviews);

#endif
