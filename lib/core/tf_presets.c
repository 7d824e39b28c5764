/* Named colormaps, opacity presets and whole presets (spsw_tf_create_preset).
 *
 * The colormaps are piecewise linear through control points sampled from the
 * published definitions:
 *   viridis, magma, inferno, plasma: S. van der Walt and N. Smith (2015), the
 *     256-entry tables published with matplotlib (CC0); sampled at the listed
 *     entries i (position i / 255), chosen greedily until linear
 *     interpolation reproduces every one of the 256 entries within 1 level in
 *     8 bits (docs/TF.md says how this was checked).
 *   cool-warm: K. Moreland, "Diverging Color Maps for Scientific
 *     Visualization" (2009), as matplotlib's 256-entry "coolwarm"; sampled the
 *     same way, same tolerance.
 *   gray: black to white.  bone: matplotlib's "bone" (GNU Octave/MATLAB),
 *     itself piecewise linear: its knots are written here exactly.
 * Values are rounded to 4 decimals. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "internal.h"

typedef struct cm_point {
    double t; /* position on [0, 1] */
    float r, g, b;
} cm_point_t;

/* The tables below are data, one per colormap: alike in shape by nature. */
#define S(i, r, g, b) {(i) / 255.0, r, g, b}

static const cm_point_t cm_viridis[] = {
    S(0, 0.2670, 0.0049, 0.3294), S(15, 0.2819, 0.0897, 0.4124), S(29, 0.2809, 0.1608, 0.4729),
    S(42, 0.2680, 0.2235, 0.5120), S(57, 0.2431, 0.2921, 0.5385), S(72, 0.2143, 0.3556, 0.5512),
    S(91, 0.1806, 0.4300, 0.5573), S(129, 0.1265, 0.5706, 0.5498), S(143, 0.1201, 0.6222, 0.5349),
    S(154, 0.1373, 0.6623, 0.5156), S(162, 0.1664, 0.6909, 0.4965), S(170, 0.2080, 0.7187, 0.4729),
    S(179, 0.2669, 0.7488, 0.4406), S(188, 0.3359, 0.7770, 0.4020), S(208, 0.5160, 0.8312, 0.2943),
    S(231, 0.7519, 0.8750, 0.1432), S(238, 0.8249, 0.8847, 0.1062), S(242, 0.8660, 0.8899, 0.0960),
    S(246, 0.9063, 0.8949, 0.0981), S(250, 0.9456, 0.8998, 0.1128), S(255, 0.9932, 0.9062, 0.1439),
};
static const cm_point_t cm_magma[] = {
    S(0, 0.0015, 0.0005, 0.0139), S(4, 0.0060, 0.0048, 0.0371), S(12, 0.0248, 0.0207, 0.1007),
    S(28, 0.0929, 0.0599, 0.2392), S(37, 0.1409, 0.0687, 0.3245), S(47, 0.2049, 0.0629, 0.4115),
    S(54, 0.2522, 0.0594, 0.4532), S(61, 0.2977, 0.0661, 0.4782), S(70, 0.3538, 0.0854, 0.4955),
    S(81, 0.4208, 0.1129, 0.5052), S(107, 0.5818, 0.1716, 0.5028), S(129, 0.7228, 0.2172, 0.4733),
    S(142, 0.8048, 0.2499, 0.4421), S(152, 0.8633, 0.2837, 0.4124), S(163, 0.9177, 0.3355, 0.3799),
    S(175, 0.9585, 0.4113, 0.3600), S(184, 0.9767, 0.4762, 0.3645), S(194, 0.9885, 0.5504, 0.3884),
    S(207, 0.9958, 0.6463, 0.4414), S(221, 0.9972, 0.7480, 0.5169), S(237, 0.9935, 0.8629, 0.6193),
    S(255, 0.9871, 0.9914, 0.7495),
};
static const cm_point_t cm_inferno[] = {
    S(0, 0.0015, 0.0005, 0.0139), S(3, 0.0045, 0.0034, 0.0309), S(8, 0.0140, 0.0112, 0.0719),
    S(16, 0.0423, 0.0281, 0.1411), S(28, 0.1046, 0.0470, 0.2534), S(36, 0.1558, 0.0446, 0.3253),
    S(42, 0.1973, 0.0384, 0.3675), S(48, 0.2383, 0.0366, 0.3964), S(55, 0.2843, 0.0439, 0.4166),
    S(63, 0.3352, 0.0601, 0.4285), S(73, 0.3977, 0.0833, 0.4332), S(90, 0.5035, 0.1216, 0.4234),
    S(107, 0.6093, 0.1595, 0.3936), S(124, 0.7124, 0.2037, 0.3444), S(143, 0.8173, 0.2710, 0.2704),
    S(158, 0.8863, 0.3426, 0.2030), S(173, 0.9387, 0.4301, 0.1304), S(192, 0.9784, 0.5579, 0.0349),
    S(197, 0.9838, 0.5938, 0.0238), S(201, 0.9865, 0.6231, 0.0278), S(206, 0.9879, 0.6602, 0.0518),
    S(213, 0.9862, 0.7132, 0.1039), S(221, 0.9788, 0.7745, 0.1760), S(228, 0.9680, 0.8285, 0.2500),
    S(236, 0.9532, 0.8889, 0.3514), S(244, 0.9469, 0.9433, 0.4750), S(249, 0.9579, 0.9710, 0.5563),
    S(255, 0.9884, 0.9984, 0.6449),
};
static const cm_point_t cm_plasma[] = {
    S(0, 0.0504, 0.0298, 0.5280), S(4, 0.0964, 0.0252, 0.5471), S(11, 0.1564, 0.0207, 0.5741),
    S(32, 0.2999, 0.0096, 0.6316), S(48, 0.3994, 0.0009, 0.6561), S(63, 0.4891, 0.0101, 0.6585),
    S(71, 0.5350, 0.0312, 0.6502), S(88, 0.6260, 0.1033, 0.6113), S(110, 0.7277, 0.2006, 0.5353),
    S(134, 0.8197, 0.3068, 0.4483), S(153, 0.8814, 0.3925, 0.3832), S(171, 0.9308, 0.4779, 0.3227),
    S(187, 0.9650, 0.5591, 0.2685), S(202, 0.9863, 0.6410, 0.2179), S(215, 0.9943, 0.7167, 0.1772),
    S(227, 0.9912, 0.7905, 0.1494), S(236, 0.9812, 0.8483, 0.1423), S(250, 0.9517, 0.9417, 0.1529),
    S(253, 0.9442, 0.9619, 0.1469), S(255, 0.9400, 0.9752, 0.1313),
};
static const cm_point_t cm_cool_warm[] = {
    S(0, 0.2298, 0.2987, 0.7537), S(16, 0.3042, 0.4069, 0.8453), S(32, 0.3837, 0.5102, 0.9178),
    S(48, 0.4677, 0.6056, 0.9685), S(64, 0.5543, 0.6901, 0.9955), S(80, 0.6408, 0.7608, 0.9978),
    S(96, 0.7240, 0.8149, 0.9757), S(112, 0.8006, 0.8504, 0.9300), S(128, 0.8674, 0.8644, 0.8626),
    S(143, 0.9227, 0.8286, 0.7771), S(159, 0.9582, 0.7712, 0.6803), S(175, 0.9699, 0.6958, 0.5813),
    S(191, 0.9583, 0.6043, 0.4833), S(200, 0.9417, 0.5464, 0.4297), S(215, 0.8995, 0.4407, 0.3441),
    S(231, 0.8350, 0.3136, 0.2598), S(239, 0.7959, 0.2418, 0.2208), S(247, 0.7527, 0.1576, 0.1843),
    S(255, 0.7057, 0.0156, 0.1502),
};
static const cm_point_t cm_gray[] = {{0.0, 0.0f, 0.0f, 0.0f}, {1.0, 1.0f, 1.0f, 1.0f}};
/* matplotlib _bone_data: red knots 0, 0.746032; green and blue 0.365079,
 * 0.746032 (blue's value there is its linear interpolation, 7/9). */
static const cm_point_t cm_bone[] = {{0.0, 0.0f, 0.0f, 0.0f},
                                     {0.365079, 0.3194f, 0.3194f, 0.4444f},
                                     {0.746032, 0.6528f, 0.7778f, 0.7778f},
                                     {1.0, 1.0f, 1.0f, 1.0f}};
#undef S

typedef struct colormap {
    const char *name;
    const cm_point_t *p;
    int n;
} colormap_t;

/* Each colormap once: its name and its table (the table of colormaps and
 * the list of names are both made from it). */
#define COLORMAPS(X)                                                                          \
    X("viridis", cm_viridis) X("magma", cm_magma) X("inferno", cm_inferno)                    \
    X("plasma", cm_plasma) X("gray", cm_gray) X("bone", cm_bone) X("cool-warm", cm_cool_warm)
#define CM_ROW(name, arr) {name, arr, (int)(sizeof arr / sizeof arr[0])},
#define CM_NAME(name, arr) name,
static const colormap_t colormaps[] = {COLORMAPS(CM_ROW)};
static const char *const colormap_names[] = {COLORMAPS(CM_NAME) NULL};
#undef CM_ROW
#undef CM_NAME
#define N_COLORMAPS ((int)(sizeof colormaps / sizeof colormaps[0]))

/* A whole preset: a colormap over a colour window and an opacity spec, both
 * in data units when `hu` (Hounsfield units, CT), else as fractions of the
 * table's range. */
typedef struct preset {
    const char *name;
    const char *colormap;
    int hu;
    double c_lo, c_hi;   /* colour window */
    const char *opacity; /* spec; its positions in HU when hu */
} preset_t;

/* Each preset once (name, colormap, hu, colour window, opacity):
 *   ct-bone: cancellous bone from ~200 HU, cortical above ~1000 HU;
 *   ct-soft-tissue: fat (-100 HU) bluish and faint, muscle and organs
 *     (+20..+80 HU) warm;
 *   mri: no absolute units in MRI; the background below 10% transparent. */
#define PRESETS(X)                                                          \
    X("ct-bone", "bone", 1, -500.0, 1500.0, "ramp:200,1000")                \
    X("ct-soft-tissue", "cool-warm", 1, -200.0, 300.0, "ramp:-100,100*0.2") \
    X("mri", "gray", 0, 0.0, 1.0, "ramp:0.1,0.5*0.6")
#define PRE_ROW(name, cm, hu, lo, hi, op) {name, cm, hu, lo, hi, op},
#define PRE_NAME(name, cm, hu, lo, hi, op) name,
static const preset_t presets[] = {PRESETS(PRE_ROW)};
static const char *const preset_names[] = {PRESETS(PRE_NAME) NULL};
#undef PRE_ROW
#undef PRE_NAME
#define N_PRESETS ((int)(sizeof presets / sizeof presets[0]))

SPSW_API const char *const *spsw_tf_colormap_names(void) { return colormap_names; }
SPSW_API const char *const *spsw_tf_preset_names(void) { return preset_names; }

/* ------------------------------------------------------------ opacity specs */

typedef enum { OP_LINEAR, OP_SIGMOID, OP_RAMP, OP_STEP } op_kind_t;

typedef struct opacity {
    op_kind_t kind;
    double a, b;  /* sigmoid: centre, width; ramp: lo, hi; step: v (data units) */
    double lo, hi; /* linear: the value range */
    double amax;  /* the opacity's maximum, (0, 1] */
} opacity_t;

#define OPACITY_SPECS "linear, sigmoid:CENTER,WIDTH, ramp:LO,HI, step:V, each optionally followed by *AMAX"

/* Parse up to `max` comma-separated finite numbers ending at '\0' or '*'. */
static int parse_nums(const char *s, double *v, int max, const char **end)
{
    int n = 0;
    for (;;) {
        char *e;
        if (n == max) return -1;
        v[n] = strtod(s, &e);
        if (e == s || !isfinite(v[n])) return -1;
        n++;
        s = e;
        if (*s != ',') break;
        s++;
    }
    *end = s;
    return n;
}

/* `spec` into `o`, its positions as fractions of [lo, hi] (hu = 0) or in data
 * units (hu = 1, for the presets' own specs). */
static int parse_opacity(const char *spec, double lo, double hi, int hu, opacity_t *o, char *err, size_t errlen)
{
    static const struct { const char *name; op_kind_t kind; int nargs; } kinds[] = {
        {"linear", OP_LINEAR, 0}, {"sigmoid", OP_SIGMOID, 2}, {"ramp", OP_RAMP, 2}, {"step", OP_STEP, 1}};
    const char *why = "unknown shape";
    memset(o, 0, sizeof *o);
    o->amax = 1.0;
    o->lo = lo;
    o->hi = hi;
    size_t nl = strcspn(spec, ":*");
    int k = -1;
    for (int i = 0; i < 4; i++)
        if (strlen(kinds[i].name) == nl && !strncmp(spec, kinds[i].name, nl)) k = i;
    if (k < 0) goto bad;
    o->kind = kinds[k].kind;
    const char *s = spec + nl;
    double v[2] = {0, 0};
    why = "wrong number of values";
    if (kinds[k].nargs) {
        if (*s != ':' || parse_nums(s + 1, v, kinds[k].nargs, &s) != kinds[k].nargs) goto bad;
    } else if (*s == ':') goto bad;
    if (*s == '*') {
        why = "AMAX must be a number in (0, 1]";
        double am;
        if (parse_nums(s + 1, &am, 1, &s) != 1 || !(am > 0.0 && am <= 1.0)) goto bad;
        o->amax = am;
    }
    why = "trailing characters";
    if (*s) goto bad;
    if (!hu) {
        why = "positions are fractions of the range and must lie in [0, 1]";
        int npos = o->kind == OP_SIGMOID ? 1 : kinds[k].nargs;
        for (int i = 0; i < npos; i++)
            if (!(v[i] >= 0.0 && v[i] <= 1.0)) goto bad;
        for (int i = 0; i < npos; i++) v[i] = lo + (hi - lo) * v[i];
        if (o->kind == OP_SIGMOID) {
            why = "the sigmoid's WIDTH must lie in (0, 1]";
            if (!(v[1] > 0.0 && v[1] <= 1.0)) goto bad;
            v[1] *= hi - lo;
        }
    }
    why = o->kind == OP_RAMP ? "the ramp needs LO < HI" : "the sigmoid needs WIDTH > 0";
    if (o->kind == OP_RAMP && !(v[1] > v[0])) goto bad;
    if (o->kind == OP_SIGMOID && !(v[1] > 0.0)) goto bad;
    o->a = v[0];
    o->b = v[1];
    return SPSW_OK;
bad:
    spsw__seterr(err, errlen, "bad opacity '%s' (%s): the opacity specs are " OPACITY_SPECS
                 ", positions and widths as fractions of the range in [0, 1], AMAX in (0, 1]", spec, why);
    return SPSW_EINVAL;
}

static double opacity_at(const opacity_t *o, double x)
{
    double a = 0.0;
    switch (o->kind) {
    case OP_LINEAR: a = (x - o->lo) / (o->hi - o->lo); break;
    case OP_SIGMOID: a = 1.0 / (1.0 + exp(-(x - o->a) / o->b)); break;
    case OP_RAMP: a = x <= o->a ? 0.0 : x >= o->b ? 1.0 : (x - o->a) / (o->b - o->a); break;
    case OP_STEP: a = x >= o->a ? 1.0 : 0.0; break;
    }
    if (!(a >= 0.0)) a = 0.0;
    if (a > 1.0) a = 1.0;
    return a * o->amax;
}

static void colormap_at(const colormap_t *cm, double t, float rgb[3])
{
    const cm_point_t *p = cm->p;
    int i = 1;
    if (!(t >= 0.0)) t = 0.0;
    if (t > 1.0) t = 1.0;
    while (i < cm->n - 1 && p[i].t < t) i++;
    double u = (t - p[i - 1].t) / (p[i].t - p[i - 1].t);
    if (u < 0.0) u = 0.0;
    if (u > 1.0) u = 1.0;
    rgb[0] = (float)(p[i - 1].r + u * (p[i].r - p[i - 1].r));
    rgb[1] = (float)(p[i - 1].g + u * (p[i].g - p[i - 1].g));
    rgb[2] = (float)(p[i - 1].b + u * (p[i].b - p[i - 1].b));
}

static const colormap_t *find_colormap(const char *name)
{
    for (int i = 0; i < N_COLORMAPS; i++)
        if (!strcmp(colormaps[i].name, name)) return &colormaps[i];
    return NULL;
}

static void list_names(char *buf, size_t cap, const char *const *names)
{
    size_t u = 0;
    buf[0] = 0;
    for (int i = 0; names[i] && u < cap; i++) {
        int w = snprintf(buf + u, cap - u, "%s%s", i ? ", " : "", names[i]);
        if (w < 0) break;
        u += (size_t)w;
    }
}

SPSW_API int spsw_tf_create_preset(spsw_tf_t **out, const char *name, const char *opacity, double vmin,
                                   double vmax, int entries, const spsw_allocator_t *alloc, char *err,
                                   size_t errlen)
{
    if (!out) return SPSW_EINVAL;
    *out = NULL;
    if (!name) {
        spsw__seterr(err, errlen, "no colormap or preset name");
        return SPSW_EINVAL;
    }
    if (!(vmax > vmin) || !isfinite(vmin) || !isfinite(vmax) || !isfinite(vmax - vmin)) {
        spsw__seterr(err, errlen, "bad value range [%g, %g]: need finite vmin < vmax", vmin, vmax);
        return SPSW_EINVAL;
    }
    if (entries == 0) entries = 1024;
    const preset_t *pre = NULL;
    const colormap_t *cm = find_colormap(name);
    for (int i = 0; !cm && i < N_PRESETS; i++)
        if (!strcmp(presets[i].name, name)) pre = &presets[i];
    if (!cm && !pre) {
        char a[256], b[256];
        list_names(a, sizeof a, colormap_names);
        list_names(b, sizeof b, preset_names);
        spsw__seterr(err, errlen, "unknown colormap or preset '%s': the colormaps are %s; the presets are %s",
                     name, a, b);
        return SPSW_EINVAL;
    }
    double c_lo = vmin, c_hi = vmax;
    opacity_t op;
    int rc;
    if (pre) {
        cm = find_colormap(pre->colormap);
        if (pre->hu) {
            c_lo = pre->c_lo;
            c_hi = pre->c_hi;
        } else {
            c_lo = vmin + (vmax - vmin) * pre->c_lo;
            c_hi = vmin + (vmax - vmin) * pre->c_hi;
        }
    }
    if (opacity) rc = parse_opacity(opacity, vmin, vmax, 0, &op, err, errlen);
    else if (pre) rc = parse_opacity(pre->opacity, vmin, vmax, pre->hu, &op, err, errlen);
    else rc = parse_opacity("linear", vmin, vmax, 0, &op, err, errlen);
    if (rc < 0) return rc;
    spsw_tf_t *tf;
    rc = spsw_tf_create(&tf, entries, vmin, vmax, alloc);
    if (rc < 0) {
        spsw__seterr(err, errlen, "%s: %s (entries %d must lie in 2..%d)", name, spsw_strerror(rc), entries,
                     1 << 20);
        return rc;
    }
    for (int e = 0; e < entries; e++) {
        double v = vmin + (vmax - vmin) * e / (entries - 1);
        float *o = tf->table + 4 * e;
        colormap_at(cm, (v - c_lo) / (c_hi - c_lo), o);
        o[3] = (float)opacity_at(&op, v);
    }
    spsw__tf_changed(tf);
    *out = tf;
    return SPSW_OK;
}
