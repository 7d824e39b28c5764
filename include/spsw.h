/*
 * spsw.h — the core of spsw, a library for parallel volume rendering by the
 * spatially partitioned shear-warp method (Ogata, Muraki, Ma et al.).
 *
 * OVERVIEW
 *   A volume is cut into boxes (any count) by a kd tree.  For a camera the
 *   view is factored once, for the whole volume, into a shear and a warp
 *   (spsw_factor_compute).  Every box is rendered independently into its
 *   footprint: a rectangle of the one global base plane (spsw_render_box).
 *   The partial images are composited front to back with the premultiplied
 *   "over" operator along the kd tree, whose visibility order comes from the
 *   eye (spsw_partition_order, spsw_composite_tree), and the final base plane
 *   is warped to the screen (spsw_warp_cpu, or the OpenGL warp of spsw_gl.h).
 *   With early ray termination off the image from N boxes equals the image
 *   from one box up to float rounding: every sample belongs to exactly one box.
 *
 * USAGE SKETCH (error checks omitted)
 *     spsw_volume_t *vol;   spsw_volume_read(&vol, "brainsmall.den", NULL, NULL, 0);
 *     spsw_tf_t *tf;        spsw_tf_create_default(&tf, 0.0, 255.0, NULL);
 *     spsw_camera_t cam;    spsw_camera_orbit(&cam, dims, spacing, 30, 20, 0, 0, 512, 512);
 *     spsw_renderer_t *r;   spsw_renderer_create(&r, NULL);
 *     spsw_renderer_set_tf(r, tf);
 *     spsw_render_opts_t o; spsw_render_opts_default(&o);  o.parts = 8;
 *     uint8_t *px = malloc(512 * 512 * 4);
 *     spsw_render_image(r, vol, &cam, &o, px, 512 * 4, NULL);
 *     spsw_write_png("head.png", px, 512, 512, 512 * 4);
 *
 * CONVENTIONS
 *   - Status: functions return int, 0 on success or a negative SPSW_E* code;
 *     spsw_strerror() names it.  Objects that carry state keep a message with
 *     the details of their last error (spsw_renderer_errmsg); functions that
 *     create objects from files take a caller buffer for the message.
 *   - Memory: every create function takes an optional allocator (NULL means
 *     malloc/free).  Out-of-memory returns SPSW_ENOMEM, never aborts.
 *     X_destroy(NULL) is a no-op.  Caller-owned buffers are never freed here.
 *   - Threads: no global state.  An object is used by one thread at a time;
 *     distinct objects may be used concurrently.  Pure functions (factor,
 *     footprint, composite, warp, partition queries) are reentrant.  A
 *     renderer starts worker threads only when asked (spsw_renderer_set_threads).
 *   - Voxel (x, y, z) sits at integer index position (x, y, z); memory is
 *     x-fastest with caller strides.  World coordinates: world = spacing *
 *     (index - (domain - 1) / 2), so the domain is centred on the origin.
 *   - Pixels: partial images are premultiplied RGBA float32.  8-bit images
 *     are RGBA, row 0 at the top of the screen, channel order R, G, B, A.
 */
#ifndef SPSW_H
#define SPSW_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#if defined(SPSW_BUILDING) && defined(__GNUC__)
#define SPSW_API __attribute__((visibility("default")))
#else
#define SPSW_API
#endif

/* ------------------------------------------------------------------------ */
/* Version                                                                   */
/* ------------------------------------------------------------------------ */
#define SPSW_VERSION_MAJOR 0
#define SPSW_VERSION_MINOR 1
#define SPSW_VERSION_PATCH 0
#define SPSW_VERSION_NUMBER \
    (SPSW_VERSION_MAJOR * 10000 + SPSW_VERSION_MINOR * 100 + SPSW_VERSION_PATCH)
/* "MAJOR.MINOR.PATCH" of the header compiled against */
#define SPSW__VSTR2(x) #x
#define SPSW__VSTR(x) SPSW__VSTR2(x)
#define SPSW_VERSION_STRING \
    SPSW__VSTR(SPSW_VERSION_MAJOR) "." SPSW__VSTR(SPSW_VERSION_MINOR) "." SPSW__VSTR(SPSW_VERSION_PATCH)

/** Runtime version "MAJOR.MINOR.PATCH" of the loaded library; static string. */
SPSW_API const char *spsw_version_string(void);
/** Runtime version as MAJOR*10000 + MINOR*100 + PATCH. */
SPSW_API int spsw_version_number(void);

/* ------------------------------------------------------------------------ */
/* Errors.  Values are never renumbered; new codes are appended.             */
/* ------------------------------------------------------------------------ */
#define SPSW_ERRNO_MAP(X)                                                   \
    X(EINVAL, -1, "invalid argument")                                       \
    X(ENOMEM, -2, "out of memory")                                          \
    X(ERANGE, -3, "value out of range")                                     \
    X(EIO, -4, "input/output error")                                        \
    X(EFORMAT, -5, "malformed data or file")                                \
    X(EUNSUPPORTED, -6, "not supported")                                    \
    X(EVIEW, -7, "view not supported (eye inside the volume's slab)")       \
    X(ENOGL, -8, "OpenGL (OSMesa) not available")                           \
    X(EGL, -9, "OpenGL error")                                              \
    X(ETIMEOUT, -10, "timed out")                                           \
    X(EPROTO, -11, "protocol error")                                        \
    X(ENET, -12, "network error")                                           \
    X(ENODE, -13, "a render node failed")                                   \
    X(ESTATE, -14, "call not valid in the current state")                   \
    X(EDECOMP, -15, "bad domain decomposition")                             \
    X(ETRUNC, -16, "truncated data")

enum {
    SPSW_OK = 0,
#define SPSW__ERR_ENUM(name, value, text) SPSW_##name = (value),
    SPSW_ERRNO_MAP(SPSW__ERR_ENUM)
#undef SPSW__ERR_ENUM
    SPSW__ERR_LAST = -17
};

/** Message for a status code; never NULL ("unknown error" for unknown codes). */
SPSW_API const char *spsw_strerror(int code);
/** Symbolic name of a status code ("SPSW_EINVAL"); never NULL. */
SPSW_API const char *spsw_errname(int code);

/* ------------------------------------------------------------------------ */
/* Memory and logging                                                        */
/* ------------------------------------------------------------------------ */
typedef struct spsw_allocator {
    void *(*alloc)(void *opaque, size_t size); /* returns NULL on failure */
    void (*free)(void *opaque, void *ptr);     /* accepts NULL */
    void *opaque;
} spsw_allocator_t;

/* ------------------------------------------------------------------------ */
/* Volumes                                                                   */
/* ------------------------------------------------------------------------ */
/**
 * Scalar types of a volume's array, all in host byte order.  The values
 * are part of the ABI and of the wire protocol (never renumbered).  The
 * renderers load every voxel as a float and do all their arithmetic in
 * float32 after the load: integers beyond 2^24 in magnitude (i32, u32) and
 * every f64 value are rounded to the nearest float when loaded (an f64
 * beyond FLT_MAX loads as an infinity).  spsw_volume_minmax scans in double.
 * Non-finite values (NaN, +-inf) of the float types are transparent: every
 * sample interpolated from a non-finite voxel classifies to opacity 0, so
 * the cells around such a voxel render empty, and nothing else is affected
 * (a finite sample next to one is shaded without a gradient direction).
 */
typedef enum spsw_dtype {
    SPSW_U8 = 1,  /* uint8_t */
    SPSW_U16 = 2, /* uint16_t */
    SPSW_F32 = 3, /* float */
    SPSW_I8 = 4,  /* int8_t */
    SPSW_I16 = 5, /* int16_t (CT Hounsfield units, most NIfTI files) */
    SPSW_I32 = 6, /* int32_t */
    SPSW_U32 = 7, /* uint32_t */
    SPSW_F64 = 8  /* double (numpy's default float) */
} spsw_dtype_t;

/** Size in bytes of one scalar of a dtype, 0 for an invalid dtype. */
SPSW_API size_t spsw_dtype_size(spsw_dtype_t dtype);

/**
 * Description of a scalar array.  dims are the voxels present in the array;
 * offset is the global index of its voxel (0,0,0) inside a domain of
 * domain[] voxels (a simulation rank's block with its halo: offset = block
 * start - halo).  strides are in bytes between neighbours along x, y, z
 * (0 = packed x-fastest); any sign or order is accepted as long as the
 * addressed bytes lie in the array.
 */
typedef struct spsw_volume_desc {
    spsw_dtype_t dtype;
    int dims[3];           /* >= 1 each; the domain must be >= 2 on each axis */
    ptrdiff_t strides[3];  /* bytes; 0 = packed */
    const void *data;      /* borrowed unless copy != 0 */
    int offset[3];         /* global index of array voxel (0,0,0); 0 for whole volumes */
    int domain[3];         /* global domain size; 0,0,0 = dims */
    double spacing[3];     /* world size of a voxel; 0 = 1.0 */
    int copy;              /* nonzero: copy into volume-owned packed memory */
} spsw_volume_desc_t;

typedef struct spsw_volume spsw_volume_t;

/**
 * Create a volume from an array.  Without copy the data stays the caller's
 * and must outlive the volume (or be replaced by spsw_volume_set_data).
 * Errors: SPSW_EINVAL (NULL, bad dtype, dims < 1, domain < 2, array outside
 * domain), SPSW_ERANGE (size overflow), SPSW_ENOMEM.
 */
SPSW_API int spsw_volume_create(spsw_volume_t **out, const spsw_volume_desc_t *desc,
                                const spsw_allocator_t *alloc);
SPSW_API void spsw_volume_destroy(spsw_volume_t *vol);

/** Point a borrowed volume at new data of the same layout (in-situ: a new
 *  time step); starts a new data generation (see spsw_volume_touch).
 *  SPSW_ESTATE if the volume owns a copy. */
SPSW_API int spsw_volume_set_data(spsw_volume_t *vol, const void *data);

/**
 * Say that the array's contents changed in place (a simulation wrote its
 * next step into the same memory).  Renderers keep preprocessed forms of a
 * volume (which cells can contribute, their gradients) keyed by the
 * volume's data generation and the transfer function's; a new generation
 * starts at spsw_volume_create, spsw_volume_set_data, spsw_volume_touch and
 * spsw_insitu_step, and nothing of an older generation is ever used again.
 * Data changed without one of these calls may render from the old
 * preprocessed form.  Transfer functions start a new generation at every
 * spsw_tf_set_* call by themselves.
 */
SPSW_API int spsw_volume_touch(spsw_volume_t *vol);

/** The volume's current data generation: a number unique in the process,
 *  new at every change listed under spsw_volume_touch (0 for NULL). */
SPSW_API unsigned long long spsw_volume_generation(const spsw_volume_t *vol);

/** The volume's description (data points at its memory; copy is 0). */
SPSW_API int spsw_volume_get_desc(const spsw_volume_t *vol, spsw_volume_desc_t *out);

/**
 * Minimum and maximum finite scalar value of the array (scans it, in
 * double: exact for every dtype).  NaN and +-inf are skipped.  SPSW_ERANGE
 * when the array holds no finite value at all (an all-NaN field); *vmin and
 * *vmax are then NaN.  SPSW_EINVAL for NULL arguments.
 */
SPSW_API int spsw_volume_minmax(const spsw_volume_t *vol, double *vmin, double *vmax);

/* ---- Robust value ranges (lib/core/range.c) */

/**
 * Percentiles of the array's finite values (NaN and +-inf skipped):
 * *lo is at most the lo_pct-th percentile and *hi at least the hi_pct-th
 * (nearest rank: the value with ceil(p/100 * n) of the n finite values at
 * or below it), both values the array holds, each the exact percentile
 * or within a relative 1e-7 of it (integer data: exact).  Computed by
 * histograms of 4096 bins over the values' ordered bit patterns (bins of
 * ulps: a far outlier does not coarsen the bins where the data are),
 * refined at most three times: at most four passes over the array (the
 * range and count, then one per level, stopping at the level where each
 * percentile's bin holds a single value: integer data such as CT takes
 * three), about 200 KiB from the volume's allocator whatever the array's
 * size.  0 <= lo_pct <= hi_pct <=
 * 100; (0, 100) is (min, max).  Errors: SPSW_EINVAL, SPSW_ERANGE (no
 * finite value; *lo and *hi are then NaN), SPSW_ENOMEM.
 */
SPSW_API int spsw_volume_percentiles(const spsw_volume_t *vol, double lo_pct, double hi_pct, double *lo,
                                     double *hi);

/** How a transfer function's value range is taken from the data. */
typedef enum spsw_range_mode {
    SPSW_RANGE_ROBUST = 0, /* the default: 0..255 for u8 volumes, else the
                              SPSW_RANGE_LO_PCT..SPSW_RANGE_HI_PCT percentiles
                              (min..max when they coincide) */
    SPSW_RANGE_MINMAX = 1  /* the exact finite min..max, for every dtype */
} spsw_range_mode_t;
#define SPSW_RANGE_LO_PCT 0.5
#define SPSW_RANGE_HI_PCT 99.5

/**
 * The value range the programs and the Python binding give a transfer
 * function when the user gives none (the CLI's --range, Python's
 * default_tf_range).  A flat result is widened to [v, v + max(1, |v| *
 * 1e-6)].  The robust range keeps a few extreme voxels (a hot pixel, a
 * fill value, a far outlier of a simulation) from squeezing the
 * transfer function's colours into a sliver.  Errors: SPSW_EINVAL,
 * SPSW_ERANGE (no finite value), SPSW_ENOMEM.
 */
SPSW_API int spsw_volume_default_range(const spsw_volume_t *vol, spsw_range_mode_t mode, double *lo,
                                       double *hi);

/**
 * Copy the global index region [lo, hi) into dst, packed x-fastest, in the
 * volume's dtype.  The region must lie inside the array.  dst_size is checked
 * against the region's byte size (SPSW_ERANGE when too small).
 */
SPSW_API int spsw_volume_copy_region(const spsw_volume_t *vol, const int lo[3], const int hi[3],
                                     void *dst, size_t dst_size);

/** Options of spsw_volume_read.  A zeroed struct is the default; dims,
 *  dtype, header_bytes and big_endian concern raw files only. */
typedef struct spsw_read_opts {
    int dims[3];          /* raw: required */
    spsw_dtype_t dtype;   /* raw: required */
    size_t header_bytes;  /* raw: bytes to skip */
    int big_endian;       /* raw: data is big endian */
    double spacing[3];    /* 0 = 1.0 (or from the file) */
    size_t max_bytes;     /* every reader: cap on the bytes of the volume as
                             stored (SPSW_ERANGE beyond); 0 = no cap beyond
                             what the file's size can hold */
    const char *array;    /* .vti: name of the point-data array (borrowed for
                             the call); NULL = the active Scalars, else the first */
} spsw_read_opts_t;

/** Scalar type as found in a file, before the conversion on read. */
typedef enum spsw_file_type {
    SPSW_FT_NONE = 0,
    SPSW_FT_U8, SPSW_FT_I8, SPSW_FT_U16, SPSW_FT_I16, SPSW_FT_U32, SPSW_FT_I32,
    SPSW_FT_U64, SPSW_FT_I64, SPSW_FT_F32, SPSW_FT_F64
} spsw_file_type_t;

/** Name of a file scalar type ("int16", "float64"); "none" for unknown. */
SPSW_API const char *spsw_file_type_name(spsw_file_type_t t);

/**
 * What a reader found in a file (spsw_volume_read_info).  Orientation:
 * axes[i] is the unit world direction of array axis i (x, y, z): RAS+ for
 * NIfTI (from the sform when sform_code > 0, else the qform when
 * qform_code > 0, else the identity), the Direction matrix's columns for
 * .vti (identity when absent), the identity otherwise.  origin is the world
 * position of voxel (0, 0, 0) in the same frame.  The volume itself stays
 * axis-aligned (index space): orientation is information for the caller
 * (spsw_camera_view places named views by axes).
 */
typedef struct spsw_read_info {
    char format[16];              /* "den", "nrrd", "raw", "nifti-1", "nifti-2", "analyze", "vti" */
    spsw_file_type_t file_type;   /* scalar type in the file */
    spsw_dtype_t dtype;           /* scalar type of the volume (after conversion) */
    int dims[3];
    double spacing[3];
    double scl_slope, scl_inter;  /* NIfTI scaling applied (1, 0 when none) */
    int scaled;                   /* nonzero: value = slope * stored + inter was applied */
    int qform_code, sform_code;   /* NIfTI codes (0 otherwise) */
    char orient_source[8];        /* "sform", "qform", "pixdim", "vti", "none" */
    double origin[3];
    double axes[3][3];            /* axes[i][k]: component k of array axis i */
    char axcodes[4];              /* nearest RAS letters of each axis ("LPS"), NIfTI only, else "" */
    int extra_volumes;            /* NIfTI 4D+: volumes beyond the first (not read) */
    int whole_extent[6];          /* .vti: WholeExtent */
    int extent[6];                /* .vti: extent of the volume read */
    char array[64];               /* .vti: name of the array read (truncated) */
} spsw_read_info_t;

/**
 * Read a volume file chosen by extension: ".den" (VolPack density file),
 * ".nrrd" (attached header) and ".nhdr" (detached header; raw or gzip
 * encoding), ".nii", ".nii.gz", ".hdr"/".img" pairs (NIfTI-1, NIfTI-2,
 * Analyze 7.5; gzip needs zlib), ".vti" (VTK XML ImageData: ascii, base64,
 * raw appended, zlib-compressed), anything else as raw with opts.  The
 * volume owns its data.  Types: the file's scalar type is kept when it is
 * a native dtype (uint8, int8, uint16, int16, uint32, int32, float32,
 * float64: NIfTI, .vti, NRRD; raw files are read as opts->dtype); 64-bit
 * integers become f32.  NIfTI data with a scaling (scl_slope != 0 other
 * than slope 1, intercept 0) becomes f32 with value = slope * stored +
 * inter applied in double and rounded once to float.  Every size
 * in a header is checked against the file's size (for gzip/zlib: what the
 * compressed bytes can expand to) and opts->max_bytes before anything is
 * allocated.  See docs/FORMATS.md.
 * err (may be NULL) receives a one-line message on failure.
 * Errors: SPSW_EIO (cannot open/read; "not found" for a missing file),
 * SPSW_EFORMAT (bad header), SPSW_ETRUNC (file shorter than its header
 * says), SPSW_EUNSUPPORTED (gzip without zlib, unknown type, several
 * components), SPSW_ERANGE (over opts->max_bytes), SPSW_EINVAL, SPSW_ENOMEM.
 */
SPSW_API int spsw_volume_read(spsw_volume_t **out, const char *path, const spsw_read_opts_t *opts,
                              char *err, size_t errlen);

/** spsw_volume_read that also fills info (may be NULL; zeroed first) with
 *  what was found in the file.  Same errors. */
SPSW_API int spsw_volume_read_info(spsw_volume_t **out, const char *path,
                                   const spsw_read_opts_t *opts, spsw_read_info_t *info,
                                   char *err, size_t errlen);

/** spsw_volume_read_info whose volume (object and data) lives in alloc's
 *  memory (NULL = malloc/free).  The readers decode into malloc'ed buffers
 *  first, so with an allocator the peak is twice the volume for the moment
 *  of the copy.  Same errors. */
SPSW_API int spsw_volume_read_alloc(spsw_volume_t **out, const char *path, const spsw_read_opts_t *opts,
                                    const spsw_allocator_t *alloc, spsw_read_info_t *info, char *err,
                                    size_t errlen);

/**
 * What spsw_volume_read_info would report about path (format, file_type,
 * dtype after conversion, dims, spacing, scaling, orientation), from the
 * header alone: no voxel is read and nothing the size of the volume is
 * allocated.  The same header checks as the full reader, including that
 * the file can hold the whole volume; opts->max_bytes is not applied.
 * .vti files: only those spsw_volume_read_region reads (else
 * SPSW_EUNSUPPORTED: read them whole).  Same errors otherwise.
 */
SPSW_API int spsw_volume_read_header(const char *path, const spsw_read_opts_t *opts,
                                     spsw_read_info_t *info, char *err, size_t errlen);

/**
 * Read the region *region (half-open global voxel indices, inside the
 * file's dims) of a volume file into a new volume that owns exactly that
 * region: dims = region size, offset = region->lo, domain = the file's
 * dims, spacing and dtype as spsw_volume_read gives them (NIfTI scaling
 * applied).  Raw (opts as for spsw_volume_read), .den, NRRD (attached or
 * detached header, raw or gzip), NIfTI (.nii, .nii.gz, .hdr/.img) and .vti
 * with one piece of raw appended, uncompressed data.
 * Plain data is read by pread of the region's contiguous x-runs (whole
 * rows or slices merged); gzip streams are inflated sequentially up to
 * the region's last byte (slower: the cost grows with the region's end in
 * the file, not its size).  The header is checked as by the full reader
 * (the file must be able to hold the whole volume); opts->max_bytes bounds
 * the region's stored bytes (SPSW_ERANGE) before anything is allocated.
 * The region with the whole volume equals spsw_volume_read's voxels.
 * Errors: those of spsw_volume_read; SPSW_EINVAL for a NULL argument or a
 * region that is empty or not inside the dims; SPSW_EUNSUPPORTED for a
 * .vti with several pieces, inline, base64 or compressed data.
 */
struct spsw_box; /* spsw_box_t, below under "Partition" */
SPSW_API int spsw_volume_read_region(spsw_volume_t **out, const char *path, const struct spsw_box *region,
                                     const spsw_read_opts_t *opts, char *err, size_t errlen);

/**
 * The voxels spsw_volume_read_region gives, into the caller's memory: dst
 * holds cap bytes, and the region's voxels are written there x fastest,
 * then y, then z, without padding, in the stored dtype (*dtype when not
 * NULL, set before reading: spsw_volume_read_header tells it in advance).
 * Nothing is allocated beyond a few MiB of scratch (opts->max_bytes is
 * not applied: cap bounds the read).  Errors: those of
 * spsw_volume_read_region (SPSW_EINVAL also for a NULL dst), SPSW_ERANGE
 * when the region's bytes exceed cap.  On an error dst may hold part of
 * the region.
 */
SPSW_API int spsw_volume_read_region_into(const char *path, const struct spsw_box *region,
                                          const spsw_read_opts_t *opts, void *dst, size_t cap,
                                          spsw_dtype_t *dtype, char *err, size_t errlen);

/**
 * Procedural volumes, n voxels per side (n <= 0: the default size):
 *   "marschner-lobb" f32 in [0,1] (default 41, the classic test signal),
 *   "sphere"         u8 soft-edged ball (default 64),
 *   "blobs"          u8 sum of Gaussian blobs, a stand-in for a large field (default 128).
 * "name:n" in `name` is accepted too.  Errors: SPSW_EINVAL (unknown name),
 * SPSW_ERANGE (n < 2 or too large), SPSW_ENOMEM.
 */
SPSW_API int spsw_volume_synthetic(spsw_volume_t **out, const char *name, int n,
                                   const spsw_allocator_t *alloc);

/* ------------------------------------------------------------------------ */
/* Transfer function                                                         */
/* ------------------------------------------------------------------------ */
typedef struct spsw_tf spsw_tf_t;

typedef struct spsw_tf_point {
    double value;          /* scalar value in data units */
    float r, g, b, a;      /* colour (not premultiplied) and opacity, [0,1] */
} spsw_tf_point_t;

/** An all-transparent lookup table of `entries` (>= 2; >= 256 recommended)
 *  over the scalar range [vmin, vmax] (vmax > vmin, both finite).
 *  Errors: SPSW_EINVAL, SPSW_ERANGE (vmax - vmin or the lookup scale not
 *  finite, e.g. a range of +-1.7e308), SPSW_ENOMEM. */
SPSW_API int spsw_tf_create(spsw_tf_t **out, int entries, double vmin, double vmax,
                            const spsw_allocator_t *alloc);
SPSW_API void spsw_tf_destroy(spsw_tf_t *tf);

/** The default transfer function (the CLI's): tuned for 8-bit MRI/CT data,
 *  scaled to the range [vmin, vmax]; 1024 entries. */
SPSW_API int spsw_tf_create_default(spsw_tf_t **out, double vmin, double vmax,
                                    const spsw_allocator_t *alloc);

/** Fill the table by piecewise-linear interpolation of control points
 *  (sorted by value, n >= 1); constant beyond the end points. */
SPSW_API int spsw_tf_set_points(spsw_tf_t *tf, const spsw_tf_point_t *pts, int n);

/** Opacity times a ramp of gradient magnitude (data units per voxel):
 *  0 below g_lo, 1 above g_hi, linear between.  g_lo = g_hi = 0 disables. */
SPSW_API int spsw_tf_set_gradient_ramp(spsw_tf_t *tf, double g_lo, double g_hi);

/** Replace the table (entries RGBA floats, not premultiplied); used by the
 *  transport layer to ship a transfer function. */
SPSW_API int spsw_tf_set_table(spsw_tf_t *tf, const float *rgba, int entries);

typedef struct spsw_tf_info {
    int entries;
    double vmin, vmax;
    double g_lo, g_hi;
    const float *table;    /* entries * 4 floats, owned by the tf, valid until changed */
} spsw_tf_info_t;
SPSW_API int spsw_tf_get_info(const spsw_tf_t *tf, spsw_tf_info_t *out);

/**
 * Read a transfer-function text file.  Format (one directive per line, '#'
 * starts a comment):
 *     range LO HI            scalar range of the table (default: vmin vmax given)
 *     entries N              table size (default 1024)
 *     point V R G B A        control point (at least one)
 *     gradient G_LO G_HI     gradient-magnitude opacity ramp (optional)
 */
SPSW_API int spsw_tf_read(spsw_tf_t **out, const char *path, double vmin, double vmax,
                          const spsw_allocator_t *alloc, char *err, size_t errlen);

/**
 * A transfer function from a named colormap or a whole preset (docs/TF.md
 * shows each one).
 *
 * `name` is either
 *   - a colormap: "viridis", "magma", "inferno", "plasma", "gray", "bone",
 *     "cool-warm" (spsw_tf_colormap_names), stretched over [vmin, vmax]; the
 *     opacity is `opacity`, or "linear" when `opacity` is NULL; or
 *   - a whole preset (spsw_tf_preset_names), colour and opacity together:
 *       "ct-bone"         CT in Hounsfield units: colormap bone over
 *                         -500..1500 HU, opacity ramp:200,1000 (in HU)
 *       "ct-soft-tissue"  CT in Hounsfield units: cool-warm over -200..300 HU,
 *                         opacity ramp:-100,100 (in HU) times 0.2
 *       "mri"             any range: gray over [vmin, vmax], opacity
 *                         ramp:0.1,0.5*0.6 (fractions of the range)
 *     The CT presets mean what they say only when [vmin, vmax] is in HU
 *     (e.g. -1024..3071); a non-NULL `opacity` replaces the preset's opacity.
 *
 * `opacity` is one of (positions as FRACTIONS of [vmin, vmax], in [0, 1]):
 *     linear            0 at vmin rising to 1 at vmax
 *     sigmoid:C,W       1 / (1 + exp(-(t - C) / W)), W in (0, 1]: 0.5 at C
 *     ramp:LO,HI        0 up to LO, 1 from HI on, linear between (LO < HI)
 *     step:V            0 below V, 1 from V on
 *   each optionally followed by "*AMAX" (AMAX in (0, 1]) to scale the
 *   opacity to at most AMAX: "sigmoid:0.5,0.1*0.3".  Opacity is per unit
 *   length as everywhere (docs/TF.md).
 *
 * The table has `entries` entries (0 means 1024; else 2..2^20) over
 * [vmin, vmax] (finite, vmin < vmax).  Colours are the colormap's, linear
 * between its control points.  *out is the caller's (spsw_tf_destroy).
 * Errors: SPSW_EINVAL (NULL, unknown name: `err` lists the known ones; bad
 * opacity spec: `err` says why and lists the forms; bad range),
 * SPSW_ERANGE (entries), SPSW_ENOMEM.  `err` (may be NULL) gets a message
 * on failure.
 */
SPSW_API int spsw_tf_create_preset(spsw_tf_t **out, const char *name, const char *opacity,
                                   double vmin, double vmax, int entries,
                                   const spsw_allocator_t *alloc, char *err, size_t errlen);

/** The colormap names spsw_tf_create_preset knows: a static array of static
 *  strings ending with NULL ("viridis", ..., "cool-warm", NULL). */
SPSW_API const char *const *spsw_tf_colormap_names(void);
/** The whole-preset names ("ct-bone", "ct-soft-tissue", "mri", NULL); static. */
SPSW_API const char *const *spsw_tf_preset_names(void);

/* ------------------------------------------------------------------------ */
/* Shading                                                                   */
/* ------------------------------------------------------------------------ */
#define SPSW_MAX_LIGHTS 4

typedef struct spsw_shading {
    int enabled;            /* 0: emission-absorption only, no gradients */
    float ambient, diffuse, specular, shininess;
    int n_lights;           /* 1..SPSW_MAX_LIGHTS */
    float light_dir[SPSW_MAX_LIGHTS][3];   /* towards the light, eye space */
    float light_color[SPSW_MAX_LIGHTS][3];
} spsw_shading_t;

/** Phong shading with one white headlight slightly above-left of the eye. */
SPSW_API void spsw_shading_default(spsw_shading_t *s);

/* ------------------------------------------------------------------------ */
/* Camera                                                                    */
/* ------------------------------------------------------------------------ */
typedef enum spsw_projection { SPSW_PARALLEL = 0, SPSW_PERSPECTIVE = 1 } spsw_projection_t;

typedef struct spsw_camera {
    double view[16];        /* world -> eye, row-major, rigid (or rigid then a mirror of
                               eye x: spsw_camera_view); eye looks down -z, +y up */
    spsw_projection_t projection;
    double fov_deg;         /* perspective: full vertical field of view, (0, 170) */
    double ortho_height;    /* parallel: world height of the screen */
    int width, height;      /* screen pixels */
} spsw_camera_t;

/** Look-at camera.  fov_deg <= 0 means parallel, with ortho_height the world
 *  height of the screen.  Errors: SPSW_EINVAL (degenerate up, sizes). */
SPSW_API int spsw_camera_lookat(spsw_camera_t *cam, const double eye[3], const double center[3],
                                const double up[3], double fov_deg, double ortho_height,
                                int width, int height);

/**
 * Orbit camera around the centre of a domain of `domain` voxels with the
 * given spacing (NULL = 1).  World +z is up; azimuth 0, elevation 0 looks
 * from -y towards +y; azimuth turns counter-clockwise seen from above;
 * elevation lifts the eye towards +z.  distance <= 0: parallel, or for
 * perspective far enough that the bounding sphere fits the field of view.
 * fov_deg <= 0: parallel projection, screen height = bounding-sphere
 * diameter.  Angles in degrees.
 */
SPSW_API int spsw_camera_orbit(spsw_camera_t *cam, const int domain[3], const double spacing[3],
                               double azimuth, double elevation, double distance, double fov_deg,
                               int width, int height);

/** Magnify the view by `factor` (> 0) about the screen centre: parallel
 *  projection divides ortho_height, perspective narrows the field of view
 *  (tan(fov/2) / factor).  The eye does not move. */
SPSW_API int spsw_camera_zoom(spsw_camera_t *cam, double factor);

/** Up axes of spsw_camera_orbit_axis. */
enum {
    SPSW_AXIS_POS_X = 0, SPSW_AXIS_POS_Y = 1, SPSW_AXIS_POS_Z = 2,
    SPSW_AXIS_NEG_X = 3, SPSW_AXIS_NEG_Y = 4, SPSW_AXIS_NEG_Z = 5
};

/**
 * Orbit camera with a chosen world axis as up (MRI data often has -y up).
 * With up axis a (sign s), the frame is right-handed (c, b, a) with
 * b = (a + 2) mod 3 and c = s * axis (a + 1) mod 3: azimuth 0, elevation 0
 * looks from -b towards +b.  SPSW_AXIS_POS_Z gives spsw_camera_orbit.
 */
SPSW_API int spsw_camera_orbit_axis(spsw_camera_t *cam, const int domain[3], const double spacing[3],
                                    int up_axis, double azimuth, double elevation, double distance,
                                    double fov_deg, int width, int height);

/* ------------------------------------------------------------------------ */
/* Shear-warp factorisation                                                   */
/* ------------------------------------------------------------------------ */
/**
 * The view factored for a whole domain.  Read-only for callers; filled by
 * spsw_factor_compute.  Axes: slices are planes of constant index along
 * `axis` (k); base-plane u runs along iaxis (i), v along jaxis (j).  Slice k
 * maps to the base plane by u = scale_k * x_i + tu_k, v = scale_k * x_j + tv_k
 * (spsw_factor_slice); scale_k is 1 under parallel projection.
 */
typedef struct spsw_factor {
    spsw_camera_t camera;
    int domain[3];
    double spacing[3];
    int axis, iaxis, jaxis;   /* principal axis and in-slice axes */
    int kfront, kstep;        /* front slice index and +1/-1 towards the back */
    double shear_u, shear_v;  /* parallel: base-plane shift per slice */
    double off_u, off_v;      /* base-plane origin offset */
    double eye[3];            /* perspective: eye in voxel index space */
    double dir[3];            /* view direction (into the scene) in voxel index space */
    int width, height;        /* global base-plane size in pixels */
    double warp[9];           /* base plane (u, v, 1) -> screen pixel (x, y, w), row-major;
                                 screen pixel centres at integer + 0.5, row 0 at top */
    double obj2eye[16];       /* voxel index space -> eye space, row-major */
    double sample_dist;       /* parallel: world distance between samples of consecutive slices
                                 (voxel slices; supersampling layers are sample_dist / supersample apart) */
    int supersample;          /* S: base-plane pixels per voxel (front slice) and samples per voxel
                                 spacing along the principal axis (1 = classic shear-warp) */
} spsw_factor_t;

/** Largest supersampling factor. */
#define SPSW_MAX_SUPERSAMPLE 4

/** Factor the camera for a domain (spacing NULL = 1).  Errors: SPSW_EINVAL
 *  (also an infinite parallel ortho_height), SPSW_EVIEW (perspective eye
 *  inside the domain's slab along the principal axis), SPSW_ERANGE (base
 *  plane absurdly large, or any derived quantity — extent, eye, shear,
 *  sample distance, warp — not finite). */
SPSW_API int spsw_factor_compute(spsw_factor_t *f, const spsw_camera_t *cam, const int domain[3],
                                 const double spacing[3]);

/** As spsw_factor_compute, for shear-warp supersampled S times (1 <= S <=
 *  SPSW_MAX_SUPERSAMPLE; 1 is spsw_factor_compute): the base plane has S
 *  pixels per voxel of the front slice (width and height about S times
 *  larger, the warp scaled to match), and the shear-warp kernel takes S
 *  samples per voxel spacing along the principal axis, from layers
 *  interpolated between neighbouring voxel slices (docs/QUALITY.md,
 *  "Supersampling").  Samples stay on one global grid (1/S voxel in the
 *  slice and along the axis), so the N-box image equals the 1-box image at
 *  every S.  The ray caster ignores S.  Errors: as spsw_factor_compute,
 *  SPSW_EINVAL for S out of range. */
SPSW_API int spsw_factor_compute_supersampled(spsw_factor_t *f, const spsw_camera_t *cam, const int domain[3],
                                              const double spacing[3], int supersample);

/** Most edges of a coverage polygon (spsw_factor_coverage). */
#define SPSW_COVERAGE_EDGES 8
/** Width, in base-plane pixels, of the band inside the silhouette over
 *  which the warps fade the image out (see spsw_factor_coverage). */
#define SPSW_COVERAGE_RAMP 0.25

/** The base-plane polygon the domain covers: the points whose ray meets the
 *  box of voxel centres [0, n - 1] on every axis (the projection of its 8
 *  corners; convex).  Writes its edges as (a, b, c): a u + b v + c is the
 *  signed distance of base-plane point (u, v) (global pixels) to the edge
 *  in units of SPSW_COVERAGE_RAMP pixels, positive inside.  Returns the
 *  number of edges (3..8), or 0 when f is not a factorisation of a domain
 *  (a bare warp matrix; then nothing is masked).  Both warps
 *  (spsw_warp_cpu, spsw_glwarp_warp) weight a screen pixel by clamp(min over
 *  the edges, 0, 1): nothing of the image lies outside the volume's
 *  silhouette, where the ray caster stops too (the bilinear reconstruction
 *  would otherwise blend the last covered pixel into its empty neighbour,
 *  one base-plane pixel beyond the box). */
SPSW_API int spsw_factor_coverage(const spsw_factor_t *f, double edges[SPSW_COVERAGE_EDGES][3]);

/** Scale and translation of slice k (0 <= k < domain[axis]) on the base plane. */
SPSW_API void spsw_factor_slice(const spsw_factor_t *f, int k, double *scale, double *tu, double *tv);

/* ------------------------------------------------------------------------ */
/* Partition and BSP order                                                   */
/* ------------------------------------------------------------------------ */
/** An axis-aligned box of global voxel indices, half-open [lo, hi). */
typedef struct spsw_box {
    int lo[3], hi[3];
} spsw_box_t;

/** A node of the kd (= BSP = compositing) tree.  Node 0 is the root. */
typedef struct spsw_kdnode {
    int axis;        /* split axis (internal nodes), -1 for leaves */
    int cut;         /* child[0] owns indices < cut, child[1] >= cut */
    int child[2];    /* node indices, -1 for leaves */
    int parent;      /* -1 for the root */
    int box;         /* leaf: box index; internal: -1 */
    int first, count;/* the node's leaves are positions first .. first+count-1
                        of the tree-order leaf list (depth first, child[0]
                        first).  spsw_partition_create numbers boxes in that
                        order, so these are also its box indices;
                        spsw_partition_from_boxes keeps the caller's box
                        numbering, so there they are positions, not boxes. */
} spsw_kdnode_t;

typedef struct spsw_partition spsw_partition_t;

/**
 * Partition a domain into n >= 1 boxes by recursive kd splits of the longest
 * axis into floor(n/2) and ceil(n/2) parts, cut in proportion.  Boxes are
 * numbered in tree order, so siblings are adjacent.  Errors: SPSW_EINVAL,
 * SPSW_ERANGE (n larger than the domain allows).
 */
SPSW_API int spsw_partition_create(spsw_partition_t **out, const int domain[3], int n,
                                   const spsw_allocator_t *alloc);

/**
 * Build the BSP tree over boxes that a caller already has (in situ: the
 * blocks of a simulation's ranks).  Box i keeps index i.  The boxes must
 * tile the domain without gap or overlap and admit guillotine cuts (any
 * regular block decomposition does).  Errors: SPSW_EDECOMP with err naming
 * the offending boxes, SPSW_EINVAL, SPSW_ENOMEM.
 */
SPSW_API int spsw_partition_from_boxes(spsw_partition_t **out, const int domain[3],
                                       const spsw_box_t *boxes, int n,
                                       const spsw_allocator_t *alloc, char *err, size_t errlen);
/** spsw_partition_create over a region of the domain (a crop box): the n
 *  boxes tile the region, the kd cuts are in the domain's indices, and the
 *  boxes keep the partition rules of the domain (the far face of the
 *  domain is owned closed, a region's face inside it open).  Errors as
 *  spsw_partition_create; SPSW_EINVAL for a region outside the domain. */
SPSW_API int spsw_partition_create_region(spsw_partition_t **out, const int domain[3],
                                          const spsw_box_t *region, int n,
                                          const spsw_allocator_t *alloc);
SPSW_API void spsw_partition_destroy(spsw_partition_t *p);

SPSW_API int spsw_partition_count(const spsw_partition_t *p);
SPSW_API int spsw_partition_node_count(const spsw_partition_t *p);
SPSW_API int spsw_partition_get_domain(const spsw_partition_t *p, int domain[3]);

/** Box i's owned range, and (ghost may be NULL) the voxel range it needs:
 *  voxels lo-1 .. hi+1 inclusive, clipped to the domain, returned half-open
 *  as [lo-1, hi+2): voxels lo .. hi for interpolation, one more on each side
 *  for central-difference gradients. */
SPSW_API int spsw_partition_box(const spsw_partition_t *p, int i, spsw_box_t *owned,
                                spsw_box_t *ghost);
SPSW_API int spsw_partition_node(const spsw_partition_t *p, int i, spsw_kdnode_t *out);

/** Which child (0 or 1) of internal node `node` is in front for the view. */
SPSW_API int spsw_partition_front_child(const spsw_partition_t *p, int node, const spsw_factor_t *f);

/** Front-to-back order of the boxes for a view: order[0] is the front box.
 *  order must hold spsw_partition_count() ints. */
SPSW_API int spsw_partition_order(const spsw_partition_t *p, const spsw_factor_t *f, int *order);

/** The ghost range of a box inside a domain: voxels lo-1 .. hi+1 inclusive,
 *  clipped, returned half-open as [lo-1, hi+2). */
SPSW_API void spsw_box_ghost(const spsw_box_t *owned, const int domain[3], spsw_box_t *ghost);

/* ---- The compositing schedule (the paper's binary-tree compositing)
 *
 * One process per box.  Each kd subtree is represented by the box of its
 * leftmost leaf: that box's process renders its own box, then, walking up
 * from its leaf while it is the child[0] of its parent, receives the image
 * of the parent's child[1] subtree from that subtree's representative and
 * merges it into its own (in the view's BSP order, spsw_partition_front_child
 * of the merge's kd node: child 1 in front means the incoming image goes in
 * front).  At the first parent where it is child[1] it sends its image to the
 * parent's representative and is done; the representative of the root (box
 * of the leftmost leaf) holds the final image.  The schedule depends on the
 * partition only, not on the view: compute it once, reuse it every frame.
 * The image of subtree k covers the footprint of spsw_partition_subtree_box. */
#define SPSW_MAX_MERGES 64  /* merges of one box (tree depth; spsw partitions stay far below) */

typedef struct spsw_merge_step {
    int kdnode;   /* internal kd node this merge completes (its front child orders it) */
    int child;    /* that node's child[1]: the subtree whose image arrives */
    int from;     /* the box whose process sends it (the subtree's representative) */
} spsw_merge_step_t;

typedef struct spsw_schedule {
    int box;            /* the box this schedule is for */
    int leaf;           /* its kd leaf */
    int nmerge;         /* merges, bottom-up, in the order they happen */
    spsw_merge_step_t merge[SPSW_MAX_MERGES];
    int target;         /* box to send the merged image to; -1: none, it is the final image */
    int target_kdnode;  /* kd node whose image is sent (0, the root, when target is -1) */
} spsw_schedule_t;

/** The schedule of box `box`.  Errors: SPSW_EINVAL, SPSW_ERANGE (more than
 *  SPSW_MAX_MERGES merges). */
SPSW_API int spsw_partition_schedule(const spsw_partition_t *p, int box, spsw_schedule_t *out);
/* ---- Binary-swap compositing (beside the paper's tree)
 *
 * Every box's process renders into a plane over the whole image's region
 * (the root subtree's footprint), then, bottom-up over the kd tree, trades
 * half of its current region with a partner in the other child subtree:
 * it keeps the half `keep`, sends the other half of its image to `partner`
 * and merges the partner's image of its own half (in the view's BSP order
 * at `kdnode`: spsw_partition_front_child), so that all processes composite
 * at once; after the rounds each holds one finished piece of the region
 * (spsw_swap_region), gathered by whoever shows the image.  Any box count:
 * a balanced kd tree (spsw_partition_create's) whose leaves lie on two
 * depths first folds each deepest sibling pair (the child[1] leaf sends its
 * whole image to the child[0] leaf, `fold_to` / `fold_from`), leaving a
 * perfect tree.  Every pixel is composited in the same grouping as the
 * tree schedule's, so the image is the same bit for bit.  Regions halve
 * along their longer side (spsw_rect_half). */
typedef struct spsw_swap_round {
    int kdnode;   /* the internal kd node this round composites */
    int partner;  /* the box traded with */
    int keep;     /* 0: this box keeps the first half of the region, 1: the second */
} spsw_swap_round_t;

typedef struct spsw_swap_schedule {
    int box;
    int fold_to;      /* >= 0: send the whole image to this box first and take no part in the rounds */
    int fold_from;    /* >= 0: first merge this box's whole image (order of fold_kdnode), -1: none */
    int fold_kdnode;
    int nrounds;
    spsw_swap_round_t round[SPSW_MAX_MERGES];
    int pieces;       /* processes that end with a piece (2^nrounds) */
} spsw_swap_schedule_t;

/** The binary-swap schedule of box `box`.  SPSW_EINVAL for a tree that is
 *  not balanced as described (spsw_partition_from_boxes can give one):
 *  use the tree schedule then. */
SPSW_API int spsw_partition_swap_schedule(const spsw_partition_t *p, int box, spsw_swap_schedule_t *out);

/** The representative box of kd subtree `kdnode` (its leftmost leaf's box),
 *  or a negative status (SPSW_EINVAL). */
SPSW_API int spsw_partition_representative(const spsw_partition_t *p, int kdnode);
/** The box a kd subtree covers (the union of its boxes: a kd subtree is a box). */
SPSW_API int spsw_partition_subtree_box(const spsw_partition_t *p, int kdnode, spsw_box_t *out);

/* ------------------------------------------------------------------------ */
/* Render modes                                                              */
/* ------------------------------------------------------------------------ */
/**
 * Render modes: what a ray makes of its samples.
 *  - SPSW_MODE_COMPOSITE (the default): emission and absorption with the
 *    transfer function, shading and the "over" operator.
 *  - SPSW_MODE_MIP / SPSW_MODE_MINIP: the largest / smallest data value
 *    among the ray's samples (maximum / minimum intensity projection).
 *  - SPSW_MODE_AVERAGE: the mean of the samples' data values (X-ray-like).
 * The projection modes sample where composite rendering does (one bilinear
 * sample per slice for shear-warp, trilinear samples every `step` for ray
 * casting, each sample owned by exactly one box); non-finite samples are
 * left out.  Shading, opacity correction, the gradient ramp and early ray
 * termination do not apply.  Their partial planes hold, per pixel,
 * (value, samples, 0, 0) instead of RGBA: value is the max / min / sum of
 * the samples' data values and samples their count (0: no sample).  Such
 * planes are combined with spsw_plane_merge_mode (max, min and sums are
 * associative and commutative, so any partition gives the same image to
 * float rounding) and turned into premultiplied RGBA by
 * spsw_plane_project_finish: the projected value (the mean for AVERAGE)
 * looked up in the transfer function, its colour times its opacity; a
 * pixel without samples stays transparent.  spsw_render_image does all of
 * that itself.
 */
typedef enum spsw_mode {
    SPSW_MODE_COMPOSITE = 0,
    SPSW_MODE_MIP = 1,
    SPSW_MODE_MINIP = 2,
    SPSW_MODE_AVERAGE = 3
} spsw_mode_t;
#define SPSW_MODE_COUNT 4

/* ------------------------------------------------------------------------ */
/* Partial images                                                            */
/* ------------------------------------------------------------------------ */
typedef struct spsw_rect {
    int x, y, w, h;         /* w or h == 0: empty */
} spsw_rect_t;

/* (binary swap, see spsw_partition_swap_schedule) */
/** Half `which` (0 or 1) of r, split across its longer side (the first
 *  half the lower coordinates, w/2 or h/2 rounded down). */
SPSW_API void spsw_rect_half(const spsw_rect_t *r, int which, spsw_rect_t *out);
/** The region a box holds after `rounds` rounds of its schedule, starting
 *  from the whole region. */
SPSW_API void spsw_swap_region(const spsw_swap_schedule_t *s, const spsw_rect_t *whole, int rounds,
                               spsw_rect_t *out);

/** A premultiplied RGBA float32 image placed at (x, y) of a larger plane
 *  (the global base plane, or the screen for ray casting).  Pixel (px, py)
 *  of the plane is at rgba[(py - y) * stride + 4 * (px - x)].  The caller
 *  owns rgba (or uses spsw_plane_alloc / spsw_plane_free). */
typedef struct spsw_plane {
    int x, y, w, h;
    size_t stride;          /* floats per row, >= 4 * w */
    float *rgba;
} spsw_plane_t;

/** Allocate a zeroed plane for a rect (stride 4*w); alloc NULL = malloc.
 *  Errors: SPSW_EINVAL (NULL, negative size), SPSW_ERANGE (x + w or y + h
 *  past INT32_MAX: checked in 64-bit), SPSW_ENOMEM. */
SPSW_API int spsw_plane_alloc(spsw_plane_t *p, const spsw_rect_t *r, const spsw_allocator_t *alloc);
SPSW_API void spsw_plane_free(spsw_plane_t *p, const spsw_allocator_t *alloc);
/** Set all pixels to (0,0,0,0). */
SPSW_API void spsw_plane_clear(spsw_plane_t *p);

/** Smallest rect containing a and b (empty and invalid rects ignored; a
 *  union that does not fit an int comes back empty). */
SPSW_API void spsw_rect_union(const spsw_rect_t *a, const spsw_rect_t *b, spsw_rect_t *out);

/** out = front over back.  out must contain both rects; out pixels outside
 *  both are cleared.  out may be the same plane as front or back only if its
 *  rect equals that plane's rect.  C = Cf + (1 - Af) Cb. */
SPSW_API int spsw_composite_over(const spsw_plane_t *front, const spsw_plane_t *back,
                                 spsw_plane_t *out);

/** Merge src into dst in place: dst = src over dst (src_in_front != 0) or
 *  dst over src.  dst must contain src's rect. */
SPSW_API int spsw_plane_merge(spsw_plane_t *dst, const spsw_plane_t *src, int src_in_front);
/** spsw_plane_merge for any render mode: SPSW_MODE_COMPOSITE is the "over"
 *  merge; the projection modes combine (value, samples) pixels by max, min
 *  or sum (src_in_front then makes no difference).  SPSW_EINVAL for an
 *  unknown mode. */
SPSW_API int spsw_plane_merge_mode(spsw_plane_t *dst, const spsw_plane_t *src, int src_in_front,
                                   spsw_mode_t mode);

/**
 * Sparse images (active-pixel encoding, for sending partial images): per
 * row, u32 nruns, then per run u32 start, u32 count and count x 4 f32
 * pixels, all little endian; a pixel is active when any of its floats is
 * not +0.0, so decoding gives the same bits (lossless).  Fully transparent
 * regions cost 4 bytes a row.  spsw_plane_sparse_bound: the most bytes a
 * w x h plane can take (0 on overflow).  spsw_plane_encode_sparse writes
 * *len bytes into buf (SPSW_ERANGE when cap is too small).
 * spsw_plane_merge_sparse merges an encoded image of rect `rect` into dst
 * straight from the encoding, as spsw_plane_merge_mode would merge the
 * decoded plane; it checks the whole encoding first (runs inside the row,
 * in order, not overlapping, at most ceil(w/2) a row, the length exact)
 * and returns SPSW_EFORMAT without touching dst when anything is wrong.
 * spsw_plane_sparse_check runs that check alone (*active_px may be NULL).
 *
 * spsw_plane_encode_sparse_active writes the same bytes as
 * spsw_plane_encode_sparse but reads only the pixels of p inside `active`
 * (global coordinates; NULL: all of p): the caller's promise that every
 * pixel of p outside it is (+0, +0, +0, +0), e.g. the bounding rect of
 * what was rendered and merged into a cleared plane.  Rows outside cost 4
 * bytes and no reading.  spsw_plane_merge_sparse_extent is
 * spsw_plane_merge_sparse that also gives the bounding rect of the image's
 * active pixels in *extent (empty, w = h = 0, when it has none or on an
 * error; extent may be NULL), to grow the receiver's active rect by.
 * spsw_plane_place_sparse gives dst what spsw_plane_merge_sparse(dst,
 * rect, buf, len, 0, mode) gives when dst is transparent (+0.0) under the
 * image's active pixels (a cleared plane the pieces of one image land on),
 * bit for bit, without reading dst (SPSW_MODE_COMPOSITE; the other modes
 * merge); the same checks and errors.
 */
SPSW_API size_t spsw_plane_sparse_bound(int w, int h);
SPSW_API int spsw_plane_encode_sparse(const spsw_plane_t *p, uint8_t *buf, size_t cap, size_t *len);
SPSW_API int spsw_plane_encode_sparse_active(const spsw_plane_t *p, const spsw_rect_t *active, uint8_t *buf,
                                             size_t cap, size_t *len);
SPSW_API int spsw_plane_sparse_check(const spsw_rect_t *rect, const uint8_t *buf, size_t len, size_t *active_px);
SPSW_API int spsw_plane_merge_sparse(spsw_plane_t *dst, const spsw_rect_t *rect, const uint8_t *buf, size_t len,
                                     int src_in_front, spsw_mode_t mode);
SPSW_API int spsw_plane_merge_sparse_extent(spsw_plane_t *dst, const spsw_rect_t *rect, const uint8_t *buf,
                                            size_t len, int src_in_front, spsw_mode_t mode, spsw_rect_t *extent);
SPSW_API int spsw_plane_place_sparse(spsw_plane_t *dst, const spsw_rect_t *rect, const uint8_t *buf, size_t len,
                                     spsw_mode_t mode);

/** Composite per-box planes (planes[i] for box i) along the kd tree in the
 *  view's BSP order into out (which must contain every plane's rect). */
SPSW_API int spsw_composite_tree(const spsw_partition_t *p, const spsw_factor_t *f,
                                 const spsw_plane_t *planes, spsw_plane_t *out,
                                 const spsw_allocator_t *alloc);
/** spsw_composite_tree for any render mode (see spsw_plane_merge_mode). */
SPSW_API int spsw_composite_tree_mode(const spsw_partition_t *p, const spsw_factor_t *f,
                                      const spsw_plane_t *planes, spsw_plane_t *out,
                                      const spsw_allocator_t *alloc, spsw_mode_t mode);
/** Turn a projection mode's (value, samples) plane into premultiplied RGBA
 *  in place through the transfer function (see spsw_mode_t).  COMPOSITE
 *  leaves the plane as it is.  SPSW_EINVAL for NULL or an unknown mode. */
SPSW_API int spsw_plane_project_finish(spsw_plane_t *p, spsw_mode_t mode, const spsw_tf_t *tf);

/* ------------------------------------------------------------------------ */
/* Rendering                                                                 */
/* ------------------------------------------------------------------------ */
typedef struct spsw_renderer spsw_renderer_t;

/** A render context: transfer function, shading, early-ray-termination
 *  threshold, worker threads and scratch memory.  One thread at a time. */
SPSW_API int spsw_renderer_create(spsw_renderer_t **out, const spsw_allocator_t *alloc);
SPSW_API void spsw_renderer_destroy(spsw_renderer_t *r);

/** The transfer function to use (borrowed: must outlive its use; it may be
 *  changed between frames). */
SPSW_API int spsw_renderer_set_tf(spsw_renderer_t *r, const spsw_tf_t *tf);
/** Shading parameters (copied). */
SPSW_API int spsw_renderer_set_shading(spsw_renderer_t *r, const spsw_shading_t *s);
/** Early ray termination threshold in (0, 1]; 1.0 (the default) turns it off. */
SPSW_API int spsw_renderer_set_ert(spsw_renderer_t *r, float threshold);
/** Most worker threads a renderer runs. */
#define SPSW_MAX_THREADS 256
/** Worker threads, 1..SPSW_MAX_THREADS, or 0 for every online processor (default 1).
 *  The renderer starts them once (at the first render call that uses them)
 *  and keeps them parked between calls until it is destroyed or the count
 *  changes.  Results do not depend on the count. */
SPSW_API int spsw_renderer_set_threads(spsw_renderer_t *r, int threads);
/** (With more than one thread, the renderer's allocator is called from its
 *  worker threads concurrently: it must be thread-safe.) */
/** The number of threads a render call uses (after 0 = all processors). */
SPSW_API int spsw_renderer_get_threads(const spsw_renderer_t *r);

/**
 * Bytes of preprocessed boxes the renderer may keep (default
 * SPSW_CACHE_DEFAULT_BYTES).  The shear-warp renderer preprocesses a box
 * for a principal axis per (volume generation, transfer function
 * generation): per slice and voxel row, the runs of cells that can
 * contribute a non-zero opacity and the value and gradient of their corner
 * voxels (8 bytes per kept voxel for u8 data, 16 otherwise, plus 16 per
 * run).  The first frame of a (generation, box, axis) is rendered in slabs
 * of slices, front to back, preprocessed into scratch memory as they come;
 * with early ray termination, slabs whose pixels are all opaque are never
 * preprocessed (a simulation rendering each step once pays for no more).
 * A second frame of the same key preprocesses the whole box and keeps it;
 * every later frame touches only what it kept.  A box that does not fit
 * the limit keeps going by slabs — slower, never a failure.  0 keeps
 * nothing.  Images do not depend on the limit or the path.
 */
#define SPSW_CACHE_DEFAULT_BYTES ((size_t)1 << 30)
SPSW_API int spsw_renderer_set_cache_limit(spsw_renderer_t *r, size_t bytes);

/** What a renderer's shear-warp cache holds now and did so far. */
typedef struct spsw_cache_info {
    size_t bytes;           /* preprocessed boxes kept */
    size_t voxels;          /* voxels kept in them (each 16 bytes) */
    size_t runs;            /* cell runs kept in them */
    int entries;            /* (box, axis) entries kept */
    unsigned long builds;   /* preprocessing passes of whole boxes */
    unsigned long hits;     /* box renders served from a kept entry */
    unsigned long slabbed;  /* box renders that went by slabs (a key's first frame, or no fit) */
    unsigned long slabs_skipped; /* slabs never preprocessed: their pixels were opaque already */
} spsw_cache_info_t;
SPSW_API int spsw_renderer_get_cache_info(const spsw_renderer_t *r, spsw_cache_info_t *out);

/**
 * Per-sample arithmetic.  0 (the default): the specular power h^shininess
 * and the opacity correction 1-(1-a)^e come from tables with linear
 * interpolation (2048 and 4096 entries), which change an 8-bit image by at
 * most a level or two (docs/QUALITY.md has the measured figure).  Nonzero:
 * powf, expm1f and log1pf per sample, as the ray caster does.
 */
SPSW_API int spsw_renderer_set_exact(spsw_renderer_t *r, int exact);
/** Details of the last error of this renderer (empty string if none). */
SPSW_API const char *spsw_renderer_errmsg(const spsw_renderer_t *r);
/** Set the renderer's mode (default SPSW_MODE_COMPOSITE).  SPSW_EINVAL for
 *  an unknown mode. */
SPSW_API int spsw_renderer_set_mode(spsw_renderer_t *r, spsw_mode_t mode);
SPSW_API spsw_mode_t spsw_renderer_get_mode(const spsw_renderer_t *r);
/**
 * Cropping and clipping (both renderers, every mode).
 *
 * A crop box keeps what a partition box with the same bounds would render:
 * along each axis the sample positions p with lo <= p < hi (p <= n - 1 at
 * the domain's far face, as for every box), clipped to the domain.
 * spsw_render_box and spsw_raycast_box render box ∩ crop (an empty
 * intersection leaves the cleared plane); spsw_render_image partitions the
 * crop itself into o->parts boxes (spsw_partition_create_region), so no
 * box is wasted outside it.  NULL removes the crop.  SPSW_EINVAL for
 * lo >= hi on an axis.
 *
 * Clip planes (up to SPSW_MAX_CLIP_PLANES, world coordinates, see the top
 * of this header): a sample at world position w is kept when
 * a*w.x + b*w.y + c*w.z + d >= 0 for every plane (a, b, c, d) (the side
 * the normal points to stays).  The test is a function of the sample's
 * global position alone, so N boxes still give the image of one.  n = 0
 * removes them.  SPSW_EINVAL for n outside 0..6, a non-finite coefficient
 * or a zero normal.
 */
#define SPSW_MAX_CLIP_PLANES 6
SPSW_API int spsw_renderer_set_crop(spsw_renderer_t *r, const spsw_box_t *crop);
SPSW_API int spsw_renderer_set_clip_planes(spsw_renderer_t *r, const double planes[][4], int n);
/** "composite", "mip", "minip", "average"; "unknown" otherwise. */
SPSW_API const char *spsw_mode_name(spsw_mode_t mode);
/** The mode of a name (the names above, case-insensitive; also "max" for
 *  mip, "min" for minip, "mean" for average).  SPSW_EINVAL if unknown. */
SPSW_API int spsw_mode_parse(const char *name, spsw_mode_t *out);


/** The rect of the global base plane that a box's owned samples can touch
 *  for a view (empty rect possible). */
SPSW_API int spsw_box_footprint(const spsw_factor_t *f, const spsw_box_t *box, spsw_rect_t *out);

/**
 * Shear-warp render one box into its footprint.  out must contain the
 * footprint (spsw_box_footprint); it is cleared first.  The volume must hold
 * the box's ghost range.  Needs a transfer function.  In a projection mode
 * (spsw_renderer_set_mode) out receives (value, samples) pixels instead of
 * RGBA (see spsw_mode_t); spsw_raycast_box likewise.  Errors: SPSW_EINVAL,
 * SPSW_ESTATE (no tf), SPSW_ERANGE (volume lacks ghost voxels), SPSW_ENOMEM.
 */
SPSW_API int spsw_render_box(spsw_renderer_t *r, const spsw_volume_t *vol, const spsw_factor_t *f,
                             const spsw_box_t *box, spsw_plane_t *out);

/** The screen rect a box projects to (ray casting's partial image). */
SPSW_API int spsw_raycast_footprint(const spsw_factor_t *f, const spsw_box_t *box, spsw_rect_t *out);

/**
 * Ray-cast one box into a screen-space partial image: rays from the pixel
 * centres, clipped to the box's owned region, trilinear samples every `step`
 * voxels, the same classification, shading, opacity correction and early
 * ray termination as spsw_render_box.  out must contain
 * spsw_raycast_footprint's rect.
 */
SPSW_API int spsw_raycast_box(spsw_renderer_t *r, const spsw_volume_t *vol, const spsw_factor_t *f,
                              const spsw_box_t *box, float step, spsw_plane_t *out);

/** Warp a base plane (full or partial) to the screen, bilinear, over a
 *  background colour (non-premultiplied RGBA in [0,1]; NULL = transparent
 *  black).  rgba8 holds height rows of stride bytes, row 0 at the top. */
SPSW_API int spsw_warp_cpu(const spsw_factor_t *f, const spsw_plane_t *base, const float bg[4],
                           uint8_t *rgba8, int width, int height, size_t stride);

/** Convert a screen-space plane (ray casting) to 8-bit RGBA over bg. */
SPSW_API int spsw_plane_to_rgba8(const spsw_plane_t *screen, const float bg[4], uint8_t *rgba8,
                                 int width, int height, size_t stride);

/** A warp function (the CPU warp, or the OpenGL one of spsw_gl.h). */
typedef int (*spsw_warp_fn)(void *user, const spsw_factor_t *f, const spsw_plane_t *base,
                            const float bg[4], uint8_t *rgba8, int width, int height, size_t stride);

typedef enum spsw_method { SPSW_SHEARWARP = 0, SPSW_RAYCAST = 1 } spsw_method_t;

typedef struct spsw_render_opts {
    int parts;              /* boxes, >= 1 */
    spsw_method_t method;
    float step;             /* ray casting step in voxels (default 0.5) */
    float background[4];    /* default opaque black */
    spsw_warp_fn warp;      /* NULL: spsw_warp_cpu */
    void *warp_user;
    int supersample;        /* shear-warp quality S, 1..SPSW_MAX_SUPERSAMPLE (0 = 1): S x S
                               base-plane pixels a voxel and S samples a voxel along the
                               principal axis (spsw_factor_compute_supersampled); default 1 */
} spsw_render_opts_t;

SPSW_API void spsw_render_opts_default(spsw_render_opts_t *o);

/** Stage timings of one spsw_render_image call, milliseconds. */
typedef struct spsw_stats {
    double factor_ms, render_ms, composite_ms, warp_ms, total_ms;
    int base_width, base_height;   /* base plane (shear-warp) */
    int parts;
} spsw_stats_t;

/**
 * The whole pipeline in one process: factor, partition into o->parts boxes,
 * render every box (shear-warp or ray casting), composite in BSP order along
 * the kd tree, warp; writes cam->width x cam->height 8-bit RGBA.
 * stats may be NULL.
 */
SPSW_API int spsw_render_image(spsw_renderer_t *r, const spsw_volume_t *vol, const spsw_camera_t *cam,
                               const spsw_render_opts_t *o, uint8_t *rgba8, size_t stride,
                               spsw_stats_t *stats);

/* ------------------------------------------------------------------------ */
/* Image output                                                              */
/* ------------------------------------------------------------------------ */
/** Write 8-bit RGBA to a PNG file (zlib-compressed when built with zlib,
 *  stored deflate blocks otherwise).  Errors: SPSW_EINVAL, SPSW_ENOMEM,
 *  SPSW_EIO (then errno holds the OS cause, e.g. ENOENT, for strerror). */
SPSW_API int spsw_write_png(const char *path, const uint8_t *rgba8, int width, int height,
                            size_t stride);
/** Encode a PNG into memory: *out (release it with spsw_free), *out_len its size. */
SPSW_API int spsw_encode_png(const uint8_t *rgba8, int width, int height, size_t stride,
                             uint8_t **out, size_t *out_len);
/** Release memory that the library allocated for the caller (the buffer of
 *  spsw_encode_png).  NULL is a no-op. */
SPSW_API void spsw_free(void *p);

/* ------------------------------------------------------------------------ */
/* Named views and fitting (lib/core/views.c)                                */
/* ------------------------------------------------------------------------ */
/**
 * Named views.  The camera looks at the volume FROM the side the name
 * says, towards the domain's centre:
 *
 *   anatomical (RAS+: x to the patient's Right, y Anterior, z Superior):
 *     "anterior", "posterior", "left", "right"   up = superior
 *     "superior", "inferior"                       up = anterior
 *   the volume's own world axes (index axes scaled by the spacing):
 *     "+x", "-x", "+y", "-y"                       up = +z
 *     "+z", "-z"                                   up = +y
 *
 * "x" means "+x" (and so on); names are case-insensitive.  So the anterior
 * view shows the face with the patient's left on the right of the screen,
 * the superior view is seen from above with the nose up (the patient's
 * right on the screen's right), the inferior view is the radiological one
 * from the feet (the patient's left on the screen's right).  With the
 * identity orientation "anterior" is "+y" and "superior" is "+z".
 *
 * The anatomical names need the volume's orientation: axes[i] is the RAS+
 * unit direction of array axis i, as spsw_read_info_t.axes gives it for
 * NIfTI files (NULL = the identity: array x, y, z are R, A, S).  A RAS
 * direction r becomes the volume-frame vector w solving sum_i w_i axes[i]
 * = r (the axes need not be orthogonal), normalised; up is then made
 * perpendicular to the view direction.  The axis names ignore axes.
 */
/** The names spsw_view_frame knows, in the order above; static, NULL-ended. */
SPSW_API const char *const *spsw_view_names(void);

/** 1 for an anatomical name, 0 for an axis name, -1 for an unknown name. */
SPSW_API int spsw_view_is_anatomical(const char *name);

/** The named view in the volume's world frame: eye_dir is the unit vector
 *  from the domain's centre towards the eye, up the unit screen-up vector
 *  (perpendicular to eye_dir), right the unit screen-right vector.  right
 *  is (-eye_dir) x up when the orientation is right-handed (det of axes >
 *  0, and for the axis names), and the opposite when it is left-handed:
 *  such an array is the mirror image of the anatomy, and a camera that
 *  shows the anatomy as it is mirrors the screen (spsw_camera_view).
 *  Errors: SPSW_EINVAL (NULL outputs, unknown name, singular or non-finite
 *  axes, up parallel to the view). */
SPSW_API int spsw_view_frame(const char *name, const double axes[3][3], double eye_dir[3], double up[3],
                             double right[3]);

/**
 * Camera of a named view for a domain of `domain` voxels with the given
 * spacing (NULL = 1), with the distances and the screen height of
 * spsw_camera_orbit: distance <= 0 is automatic, fov_deg <= 0 is parallel
 * projection with the bounding sphere fitting the screen.  For a
 * left-handed orientation (det of axes < 0: many NIfTI files, e.g. LAS or
 * LPI storage) the view matrix is look-at's with its first row negated, a
 * rigid motion followed by a mirror of the screen's x, so that the image
 * shows the anatomy unmirrored; every part of the core accepts it.  Same
 * errors as spsw_view_frame and spsw_camera_lookat.
 */
SPSW_API int spsw_camera_view(spsw_camera_t *cam, const char *name, const double axes[3][3],
                              const int domain[3], const double spacing[3], double distance,
                              double fov_deg, int width, int height);

/**
 * The orbit camera of spsw_camera_orbit in the patient's frame (`--up
 * superior`): the eye turns about the superior axis of the orientation
 * `axes` (as for the named views; NULL = the identity).  Azimuth 0,
 * elevation 0 is the anterior view (spsw_camera_view "anterior"); the
 * azimuth turns counter-clockwise seen from above: 90 is the left view,
 * 180 the posterior, 270 the right; the elevation lifts the eye towards
 * superior (up stays superior at 0 and tilts posterior on the way over the
 * top, as in spsw_camera_orbit).  A left-handed orientation mirrors the
 * screen as spsw_camera_view does.  Distances, projections and errors as
 * spsw_camera_view.
 */
SPSW_API int spsw_camera_orbit_superior(spsw_camera_t *cam, const double axes[3][3], const int domain[3],
                                        const double spacing[3], double azimuth, double elevation,
                                        double distance, double fov_deg, int width, int height);

/**
 * The visible part of a volume for a transfer function: the smallest box
 * (global voxel indices, half-open [lo, hi)) holding every voxel of the
 * array whose value the table gives an opacity > 0 (the lookup and linear
 * interpolation of the renderers; NaN and +-inf voxels never count; the
 * gradient ramp is not applied, so the box may be larger than what shows).
 * One pass over the array, no allocation, reentrant.
 * SPSW_ERANGE when no voxel is visible (*box is then the whole array);
 * SPSW_EINVAL for NULL arguments.
 */
SPSW_API int spsw_volume_visible_box(const spsw_volume_t *vol, const spsw_tf_t *tf, spsw_box_t *box);

/**
 * Frame a box of a domain (global voxel indices, half-open, as
 * spsw_volume_visible_box gives it, with two voxels around it, for the
 * interpolation and the warp's reconstruction, but at most one beyond
 * the domain): the view direction stays, the
 * eye moves sideways so that the box's projection is centred on the
 * screen, and the screen is made to hold it with `margin` (a fraction:
 * 0.05 leaves 5 %) to spare along its tighter side.  Parallel:
 * ortho_height changes; perspective: the eye keeps its depth and the field
 * of view changes.  Apply spsw_camera_zoom afterwards for more.
 * Errors: SPSW_EINVAL (NULL, empty box or one outside the domain, margin
 * outside [0, 10]),
 * SPSW_EVIEW (perspective: a corner at or behind the eye), SPSW_ERANGE
 * (the field of view needed is outside (0, 170) degrees).
 */
SPSW_API int spsw_camera_fit_box(spsw_camera_t *cam, const int domain[3], const double spacing[3],
                                 const spsw_box_t *box, double margin);

/* ------------------------------------------------------------------------ */
/* Halo exchange (in situ)                                                   */
/* ------------------------------------------------------------------------ */
/* A simulation rank hands over its array with whatever halo its code keeps
 * (0, 1, 2 ... layers per side).  The renderer needs the ghost range of the
 * rank's owned box (spsw_box_ghost: one voxel below, two above, clipped to
 * the domain).  What the array lacks of it is held by the neighbouring
 * ranks' owned boxes; the schedule below says which slab comes from whom.
 * It depends on the declared boxes only: compute it once, reuse it every
 * step (the in-situ layer of spsw_net.h executes it). */

/** One slab of a halo exchange: voxels `box` (global indices, half-open,
 *  inside the domain) lie in rank `to`'s ghost range but not in its array;
 *  rank `from` owns them (they are inside its owned box) and sends them. */
typedef struct spsw_halo_slab {
    spsw_box_t box;
    int from;
    int to;
} spsw_halo_slab_t;

/**
 * The halo-exchange schedule of n ranks: rank r owns owned[r] and its array
 * holds array[r] (global indices, half-open: owned[r] widened by its halo
 * widths; it may reach outside the domain, as a periodic or boundary halo
 * does, and that part is never used).  Writes every slab of every rank into
 * slabs (cap entries), sorted by receiving rank, then sending rank, then the
 * box's z, y, x start, and their number into *count.  Rank r receives the
 * slabs with to == r and sends those with from == r; every voxel of r's
 * ghost range outside its array is covered by exactly one slab, and no slab
 * holds a voxel the receiver's array has.  A rank whose array holds its
 * ghost range appears in no `to`; a decomposition where every array does
 * has *count 0.  Size query: slabs NULL and cap 0 give *count and 0 (only
 * the filling call detects two ranks owning one needed voxel).  The
 * pieces of one rank are cut box minus box, axis by axis, so a count is at
 * most 6 slabs per (receiver, sender) pair.  Reentrant, no allocation.
 * Errors: SPSW_EINVAL (NULL, n < 1, an owned box empty or outside the
 * domain, an array not holding its owned box; err says which rank),
 * SPSW_EDECOMP (a needed voxel that no other rank owns, or two do; err
 * names the ranks and the box), SPSW_ERANGE (cap < *count, which is set).
 * err may be NULL.
 */
SPSW_API int spsw_halo_schedule(const int domain[3], const spsw_box_t *owned, const spsw_box_t *array, int n,
                                spsw_halo_slab_t *slabs, int cap, int *count, char *err, size_t errlen);

/** 1 with *out = a ∩ b when the two boxes share a voxel, else 0 (*out is
 *  then unspecified); 0 for NULL.  Boxes half-open, as everywhere. */
SPSW_API int spsw_box_meet(const spsw_box_t *a, const spsw_box_t *b, spsw_box_t *out);

/** The most pieces spsw_box_pieces makes: 6 rims and the interior. */
#define SPSW_BOX_PIECES_MAX 7

/**
 * Rendering a box straight from an array that lacks part of its ghost
 * range (a rank's block with a thin halo), without copying the array:
 * cuts `owned` into pieces that tile it, written to out[0..*n): up to 6
 * rims (along x the one below and the one above, then along y within the
 * rest, then along z), then the interior, the largest sub-box whose ghost
 * range (spsw_box_ghost) lies inside `array` (global indices; `array`
 * holds `owned`).  Render the interior from the array itself and each rim
 * from a small volume of its own ghost range (the array's layers next to
 * it and the received slabs), then composite the pieces in
 * spsw_box_pieces_order: the image equals the box's own to float rounding
 * (boxes are exact at seams).  A rim is 1 voxel thick below and 2 above at
 * most, less by the halo the array has; an array that holds the ghost
 * range gives the one piece `owned`; an interior that would be empty is
 * left out.  Errors: SPSW_EINVAL (NULL, owned empty or outside the domain,
 * array not holding owned).
 */
SPSW_API int spsw_box_pieces(const spsw_box_t *owned, const spsw_box_t *array, const int domain[3],
                             spsw_box_t out[SPSW_BOX_PIECES_MAX], int *n);

/** Front-to-back order of n pieces (1..SPSW_BOX_PIECES_MAX) that tile a
 *  box by axis-aligned cuts (spsw_box_pieces' pieces, or any guillotine
 *  tiling) for the view f: order[0] is the index of the front piece.  The
 *  rule is the BSP's (spsw_partition_front_child).  SPSW_EINVAL for NULL,
 *  n out of range, an empty piece or pieces no cut separates. */
SPSW_API int spsw_box_pieces_order(const spsw_box_t *pieces, int n, const spsw_factor_t *f, int *order);

/** Voxels rank `rank` receives (sent 0) or sends (sent 1) per exchange
 *  under a schedule of count slabs; multiply by spsw_dtype_size for bytes.
 *  0 for NULL. */
SPSW_API long long spsw_halo_voxels(const spsw_halo_slab_t *slabs, int count, int rank, int sent);

#ifdef __cplusplus
}
#endif
#endif /* SPSW_H */
