/* Helpers shared by the volume readers (io.c, io_nifti.c, io_vti.c).  Not
 * installed; symbols spsw__*. */
#ifndef SPSW_IO_INTERNAL_H
#define SPSW_IO_INTERNAL_H

#include <stdint.h>
#include "internal.h"

/* Longest axis a reader accepts. */
#define SPSW__MAX_AXIS 65536

/* deflate cannot expand its input by more than about 1032:1 (zlib's
 * technical notes); what a compressed stream of n bytes can decode to is
 * bounded by n * SPSW__INFLATE_RATIO + SPSW__INFLATE_SLACK. */
#define SPSW__INFLATE_RATIO 1032u
#define SPSW__INFLATE_SLACK 4096u

/* Wrap a packed malloc'd buffer into an owned volume (the buffer is freed
 * on failure). */
int spsw__read_make_owned(spsw_volume_t **out, spsw_dtype_t dt, const int dims[3],
                          const double sp[3], void *buf);

/* Each dim in 2..SPSW__MAX_AXIS (SPSW_EFORMAT otherwise); *bytes = product * elem
 * (SPSW_ERANGE on overflow). */
int spsw__read_check_dims(const int dims[3], size_t elem, size_t *bytes, const char *path,
                          char *err, size_t errlen);

/* need (bytes the header announces) against cap (what the file can hold):
 * SPSW_ETRUNC naming `what` when need > cap. */
int spsw__read_check_cap(uint64_t need, uint64_t cap, const char *path, const char *what,
                         char *err, size_t errlen);

/* stored bytes against opts->max_bytes (SPSW_ERANGE). */
int spsw__read_check_max(size_t stored, const spsw_read_opts_t *o, const char *path, char *err,
                         size_t errlen);

/* fopen failure: "PATH: not found" for ENOENT, else the system's reason.
 * Returns SPSW_EIO. */
int spsw__open_error(const char *path, char *err, size_t errlen);

int spsw__host_big_endian(void);
size_t spsw__file_type_size(spsw_file_type_t t);

/* The volume dtype a file type is stored as: its native dtype when not
 * scaled, f32 when scaled and for 64-bit integers. */
spsw_dtype_t spsw__stored_dtype(spsw_file_type_t t, int scaled);
/* The native dtype of a file type (0 for 64-bit integers), and back
 * (SPSW_FT_NONE for an invalid dtype). */
spsw_dtype_t spsw__native_dtype(spsw_file_type_t t);
spsw_file_type_t spsw__dtype_file_type(spsw_dtype_t dt);

/* Convert n scalars of file type t at src (byte-swapped first when swap)
 * into dst of dtype dt (= spsw__stored_dtype(t, scaled)), applying
 * value * slope + inter when scaled.  src and dst must not overlap unless
 * they are the same buffer and t's size equals dt's. */
void spsw__convert(void *dst, spsw_dtype_t dt, const void *src, spsw_file_type_t t, size_t n,
                   int swap, int scaled, double slope, double inter);

/* Convert a packed buffer read from a file into the stored dtype: either
 * in place (native types unscaled, f32 scaled) or into a new buffer, freeing raw.  *out_buf
 * is the stored data.  SPSW_ENOMEM (raw freed) on failure. */
int spsw__convert_owned(void *raw, size_t n, spsw_file_type_t t, int swap, int scaled,
                        double slope, double inter, void **out_buf, spsw_dtype_t *out_dt);

/* The fields every reader fills alike: format, file_type, dtype, dims,
 * spacing, and scl_slope = 1 (orientation is the reader's). */
void spsw__info_plain(spsw_read_info_t *info, const char *format, spsw_file_type_t ft, spsw_dtype_t dt,
                      const int dims[3], const double sp[3]);
/* Identity axes, zero origin. */
void spsw__info_identity(spsw_read_info_t *info);
/* Fill info->axcodes from info->axes (nearest of R/L, A/P, S/I). */
void spsw__info_axcodes(spsw_read_info_t *info);

int spsw__read_nifti(spsw_volume_t **out, const char *path, const spsw_read_opts_t *o,
                     spsw_read_info_t *info, char *err, size_t errlen);
int spsw__read_vti(spsw_volume_t **out, const char *path, const spsw_read_opts_t *o,
                   spsw_read_info_t *info, char *err, size_t errlen);

/* Where and how a file stores its voxels (region reading, io_region.c):
 * the data file, the offset of voxel (0,0,0), the scalar type and byte
 * order, the dims, spacing and scaling.  gzip: data_off is where the gzip
 * stream starts in data_path and gz_skip the inflated bytes before voxel
 * (0,0,0); else data_off is a byte offset in the plain file.  Filled by
 * spsw__read_layout after the same header checks as the full readers and
 * after checking that the file can hold the whole volume (for gzip: what
 * its compressed bytes can inflate to). */
typedef struct spsw__layout {
    char format[16];
    char data_path[4096];
    uint64_t data_off, gz_skip;
    int gzip;
    spsw_file_type_t ft;
    int swap, scaled;
    double slope, inter;
    int dims[3];
    double sp[3];
} spsw__layout_t;

/* The layout of path (chosen by extension as spsw_volume_read does), and
 * info (may be NULL; zeroed first) as the full reader fills it, without
 * reading any voxel.  opts->max_bytes is not applied (the caller bounds
 * what it reads).  .vti: one piece of raw appended, uncompressed data
 * only (else SPSW_EUNSUPPORTED). */
int spsw__read_layout(const char *path, const spsw_read_opts_t *o, spsw__layout_t *L,
                      spsw_read_info_t *info, char *err, size_t errlen);
int spsw__nifti_layout(const char *path, const spsw_read_opts_t *o, spsw__layout_t *L,
                       spsw_read_info_t *info, char *err, size_t errlen);
int spsw__vti_layout(const char *path, const spsw_read_opts_t *o, spsw__layout_t *L,
                     spsw_read_info_t *info, char *err, size_t errlen);

/* io_region.c: the most bytes one pread of a region's rows takes (rows of
 * a slice with small gaps between them are read together); 4 MiB.  Tests
 * lower it to cross group boundaries. */
extern size_t spsw__region_group_bytes;

#endif
