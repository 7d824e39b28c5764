/* NIfTI-1, NIfTI-2 and Analyze 7.5 reader: .nii, .nii.gz, .hdr/.img pairs
 * (either half may be gzipped).  No dependency beyond the optional zlib. */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#ifdef SPSW_HAVE_ZLIB
#include <zlib.h>
#endif

#include "io_internal.h"

#define NII1_HDR 348
#define NII2_HDR 540
#define PATH_MAX_LEN 4096

/* ---------------------------------------------------------------- input */
/* A file read either plainly or through zlib (gzip magic 1f 8b). */
typedef struct src {
    FILE *f;
#ifdef SPSW_HAVE_ZLIB
    gzFile z;
#endif
    int gz;
    uint64_t size;   /* bytes on disk */
    uint64_t pos;    /* decoded bytes consumed */
} src_t;

static int src_open(src_t *s, const char *path, char *err, size_t errlen)
{
    memset(s, 0, sizeof *s);
    s->f = fopen(path, "rb");
    if (!s->f) return spsw__open_error(path, err, errlen);
    struct stat st;
    if (fstat(fileno(s->f), &st) != 0 || !S_ISREG(st.st_mode)) {
        fclose(s->f);
        s->f = NULL;
        spsw__seterr(err, errlen, "%s: not a regular file", path);
        return SPSW_EIO;
    }
    s->size = (uint64_t)st.st_size;
    unsigned char m[2] = {0, 0};
    size_t got = fread(m, 1, 2, s->f);
    rewind(s->f);
    if (got == 2 && m[0] == 0x1f && m[1] == 0x8b) {
#ifdef SPSW_HAVE_ZLIB
        /* gzopen on the path again: the FILE keeps its own descriptor. */
        s->z = gzopen(path, "rb");
        fclose(s->f);
        s->f = NULL;
        if (!s->z) {
            spsw__seterr(err, errlen, "%s: cannot open gzip stream", path);
            return SPSW_EIO;
        }
        gzbuffer(s->z, 1 << 16);
        s->gz = 1;
#else
        fclose(s->f);
        s->f = NULL;
        spsw__seterr(err, errlen, "%s: gzip-compressed NIfTI needs spsw built with zlib", path);
        return SPSW_EUNSUPPORTED;
#endif
    }
    return SPSW_OK;
}

static void src_close(src_t *s)
{
    if (s->f) fclose(s->f);
#ifdef SPSW_HAVE_ZLIB
    if (s->z) gzclose(s->z);
#endif
    memset(s, 0, sizeof *s);
}

/* Largest number of decoded bytes the file can deliver from here. */
static uint64_t src_capacity(const src_t *s)
{
    if (!s->gz) return s->size > s->pos ? s->size - s->pos : 0;
    if (s->size > (UINT64_MAX - SPSW__INFLATE_SLACK) / SPSW__INFLATE_RATIO) return UINT64_MAX;
    return s->size * SPSW__INFLATE_RATIO + SPSW__INFLATE_SLACK;
}

/* Read up to n bytes; returns the count, *zerr < 0 on a stream error. */
static size_t src_read(src_t *s, void *buf, size_t n, int *zerr)
{
    size_t done = 0;
    *zerr = 0;
#ifdef SPSW_HAVE_ZLIB
    if (s->gz) {
        while (done < n) {
            unsigned chunk = (n - done) > (1u << 30) ? (1u << 30) : (unsigned)(n - done);
            int k = gzread(s->z, (char *)buf + done, chunk);
            if (k <= 0) {
                gzerror(s->z, zerr);
                if (*zerr == Z_BUF_ERROR) *zerr = 0; /* truncated stream: reported as short */
                break;
            }
            done += (size_t)k;
        }
        s->pos += done;
        return done;
    }
#endif
    done = fread(buf, 1, n, s->f);
    if (done < n && ferror(s->f)) *zerr = -1;
    s->pos += done;
    return done;
}

static int src_skip_to(src_t *s, uint64_t off, const char *path, char *err, size_t errlen)
{
    if (off < s->pos) {
        spsw__seterr(err, errlen, "%s: data offset %llu inside the header", path,
                     (unsigned long long)off);
        return SPSW_EFORMAT;
    }
    unsigned char tmp[4096];
    while (s->pos < off) {
        uint64_t left = off - s->pos;
        size_t k = left > sizeof tmp ? sizeof tmp : (size_t)left;
        int zerr;
        size_t got = src_read(s, tmp, k, &zerr);
        if (got != k) {
            spsw__seterr(err, errlen, "%s: truncated before the data offset %llu", path,
                         (unsigned long long)off);
            return zerr < 0 ? SPSW_EFORMAT : SPSW_ETRUNC;
        }
    }
    return SPSW_OK;
}

/* ---------------------------------------------------------------- fields */
static void get(const unsigned char *h, size_t off, size_t n, int swap, void *out)
{
    unsigned char b[8];
    for (size_t i = 0; i < n; i++) b[i] = swap ? h[off + n - 1 - i] : h[off + i];
    memcpy(out, b, n);
}
static int16_t g16(const unsigned char *h, size_t off, int swap) { int16_t v; get(h, off, 2, swap, &v); return v; }
static int32_t g32(const unsigned char *h, size_t off, int swap) { int32_t v; get(h, off, 4, swap, &v); return v; }
static int64_t g64(const unsigned char *h, size_t off, int swap) { int64_t v; get(h, off, 8, swap, &v); return v; }
static double gf32(const unsigned char *h, size_t off, int swap) { float v; get(h, off, 4, swap, &v); return v; }
static double gf64(const unsigned char *h, size_t off, int swap) { double v; get(h, off, 8, swap, &v); return v; }

static spsw_file_type_t nifti_type(int code)
{
    switch (code) {
    case 2: return SPSW_FT_U8;
    case 4: return SPSW_FT_I16;
    case 8: return SPSW_FT_I32;
    case 16: return SPSW_FT_F32;
    case 64: return SPSW_FT_F64;
    case 256: return SPSW_FT_I8;
    case 512: return SPSW_FT_U16;
    case 768: return SPSW_FT_U32;
    case 1024: return SPSW_FT_I64;
    case 1280: return SPSW_FT_U64;
    default: return SPSW_FT_NONE;
    }
}

/* Everything the reader takes from either header version. */
typedef struct hdr {
    int version;          /* 0 Analyze, 1, 2 */
    int pair;             /* header and data in separate files */
    int swap;
    int64_t dim[8];
    int datatype, bitpix;
    double pixdim[8];
    double vox_offset;    /* NIfTI-1 stores a float */
    double slope, inter;
    int qform_code, sform_code;
    double qb, qc, qd, qx, qy, qz;
    double srow[3][4];
} hdr_t;

/* Where the two header versions keep the fields both have: byte offsets,
 * and the widths of their integers (dim, codes) and reals (pixdim, scaling,
 * quatern, srow).  The later fields are consecutive in both. */
typedef struct layout {
    size_t datatype, dim, pixdim, slope, qform, quatern, srow;
    int dim_w, code_w, real_w;
} layout_t;

static const layout_t NII1 = {70, 40, 76, 112, 252, 256, 280, 2, 2, 4};
static const layout_t NII2 = {12, 16, 104, 176, 344, 352, 400, 8, 4, 8};

static int64_t g_int(const unsigned char *h, size_t off, int w, int swap)
{
    return w == 2 ? g16(h, off, swap) : w == 4 ? g32(h, off, swap) : g64(h, off, swap);
}

static double g_real(const unsigned char *h, size_t off, int w, int swap)
{
    return w == 4 ? gf32(h, off, swap) : gf64(h, off, swap);
}

/* The fields at the places F gives (datatype, bitpix, dim, pixdim; with
 * xform also scaling, qform and sform). */
static void read_fields(hdr_t *H, const unsigned char *h, const layout_t *F, int xform)
{
    const int swap = H->swap, w = F->real_w;
    H->datatype = g16(h, F->datatype, swap);
    H->bitpix = g16(h, F->datatype + 2, swap);
    for (int i = 0; i < 8; i++) H->dim[i] = g_int(h, F->dim + (size_t)(F->dim_w * i), F->dim_w, swap);
    for (int i = 0; i < 8; i++) H->pixdim[i] = g_real(h, F->pixdim + (size_t)(w * i), w, swap);
    if (!xform) return;
    H->slope = g_real(h, F->slope, w, swap);
    H->inter = g_real(h, F->slope + (size_t)w, w, swap);
    H->qform_code = (int)g_int(h, F->qform, F->code_w, swap);
    H->sform_code = (int)g_int(h, F->qform + (size_t)F->code_w, F->code_w, swap);
    double *q[6] = {&H->qb, &H->qc, &H->qd, &H->qx, &H->qy, &H->qz};
    for (int i = 0; i < 6; i++) *q[i] = g_real(h, F->quatern + (size_t)(w * i), w, swap);
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 4; c++) H->srow[r][c] = g_real(h, F->srow + (size_t)(w * (4 * r + c)), w, swap);
}

static int parse_header(hdr_t *H, const unsigned char *h, size_t got, const char *path, char *err,
                        size_t errlen)
{
    memset(H, 0, sizeof *H);
    if (got < 4) {
        spsw__seterr(err, errlen, "%s: truncated NIfTI header (%zu bytes)", path, got);
        return got == 0 ? SPSW_EFORMAT : SPSW_ETRUNC;
    }
    int32_t sz;
    memcpy(&sz, h, 4);
    int swap = 0;
    if (sz != NII1_HDR && sz != NII2_HDR) {
        swap = 1;
        sz = g32(h, 0, 1);
    }
    if (sz != NII1_HDR && sz != NII2_HDR) {
        spsw__seterr(err, errlen, "%s: not a NIfTI/Analyze file (sizeof_hdr is neither 348 nor 540)",
                     path);
        return SPSW_EFORMAT;
    }
    if ((size_t)sz > got) {
        spsw__seterr(err, errlen, "%s: truncated NIfTI header (%zu of %d bytes)", path, got, (int)sz);
        return SPSW_ETRUNC;
    }
    H->swap = swap;
    if (sz == NII1_HDR) {
        const unsigned char *m = h + 344;
        if (!memcmp(m, "n+1", 4)) H->version = 1;
        else if (!memcmp(m, "ni1", 4)) { H->version = 1; H->pair = 1; }
        else { H->version = 0; H->pair = 1; } /* Analyze 7.5: no magic */
        read_fields(H, h, &NII1, H->version);
        H->vox_offset = gf32(h, 108, swap);
    } else {
        const unsigned char *m = h + 4;
        static const unsigned char tail[4] = {'\r', '\n', 0x1a, '\n'};
        if (!memcmp(m, "n+2", 4) && !memcmp(m + 4, tail, 4)) H->version = 2;
        else if (!memcmp(m, "ni2", 4) && !memcmp(m + 4, tail, 4)) { H->version = 2; H->pair = 1; }
        else {
            spsw__seterr(err, errlen, "%s: NIfTI-2 header without a valid magic (n+2 / ni2)", path);
            return SPSW_EFORMAT;
        }
        read_fields(H, h, &NII2, 1);
        int64_t vo = g64(h, 168, swap);
        if (vo < 0) {
            spsw__seterr(err, errlen, "%s: negative vox_offset %lld", path, (long long)vo);
            return SPSW_EFORMAT;
        }
        H->vox_offset = (double)vo;
    }
    return SPSW_OK;
}

/* ---------------------------------------------------------------- orientation */
static int finite3(const double *v, int n)
{
    for (int i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

static void orient(const hdr_t *H, spsw_read_info_t *info)
{
    spsw__info_identity(info);
    info->qform_code = H->qform_code;
    info->sform_code = H->sform_code;
    if (H->version == 0) {
        snprintf(info->orient_source, sizeof info->orient_source, "none");
        return;
    }
    if (H->sform_code > 0 && finite3(&H->srow[0][0], 12)) {
        double ax[3][3];
        int ok = 1;
        for (int i = 0; i < 3 && ok; i++) {
            double n = 0;
            for (int k = 0; k < 3; k++) n += H->srow[k][i] * H->srow[k][i];
            n = sqrt(n);
            if (!(n > 0)) ok = 0;
            for (int k = 0; k < 3 && ok; k++) ax[i][k] = H->srow[k][i] / n;
        }
        if (ok) {
            memcpy(info->axes, ax, sizeof ax);
            for (int k = 0; k < 3; k++) info->origin[k] = H->srow[k][3];
            snprintf(info->orient_source, sizeof info->orient_source, "sform");
            spsw__info_axcodes(info);
            return;
        }
    }
    double q[6] = {H->qb, H->qc, H->qd, H->qx, H->qy, H->qz};
    if (H->qform_code > 0 && finite3(q, 6)) {
        double b = H->qb, c = H->qc, d = H->qd;
        double a = 1.0 - (b * b + c * c + d * d);
        if (a < 1e-7) { /* 180-degree rotation: renormalise (b, c, d) */
            double n = sqrt(b * b + c * c + d * d);
            if (n > 0) { b /= n; c /= n; d /= n; }
            a = 0;
        } else {
            a = sqrt(a);
        }
        double R[3][3] = {{a * a + b * b - c * c - d * d, 2 * (b * c - a * d), 2 * (b * d + a * c)},
                          {2 * (b * c + a * d), a * a + c * c - b * b - d * d, 2 * (c * d - a * b)},
                          {2 * (b * d - a * c), 2 * (c * d + a * b), a * a + d * d - c * c - b * b}};
        double qfac = H->pixdim[0] < 0 ? -1.0 : 1.0;
        for (int i = 0; i < 3; i++)
            for (int k = 0; k < 3; k++) info->axes[i][k] = R[k][i] * (i == 2 ? qfac : 1.0);
        info->origin[0] = H->qx;
        info->origin[1] = H->qy;
        info->origin[2] = H->qz;
        snprintf(info->orient_source, sizeof info->orient_source, "qform");
        spsw__info_axcodes(info);
        return;
    }
    snprintf(info->orient_source, sizeof info->orient_source, "pixdim");
    spsw__info_axcodes(info);
}

/* ---------------------------------------------------------------- paths */
static int has_suffix(const char *s, const char *suf)
{
    size_t a = strlen(s), b = strlen(suf);
    if (a < b) return 0;
    for (size_t i = 0; i < b; i++) {
        char x = s[a - b + i];
        if (x >= 'A' && x <= 'Z') x = (char)(x - 'A' + 'a');
        if (x != suf[i]) return 0;
    }
    return 1;
}

static int file_exists(const char *p)
{
    struct stat st;
    return stat(p, &st) == 0;
}

/* The sibling of a .hdr/.img path: from_ext replaced by to_ext, trying the
 * name with and without ".gz".  Returns 0, or -1 when the path is too long. */
static int sibling(const char *path, char *out, size_t outlen, const char *to_ext)
{
    size_t n = strlen(path);
    int gz = has_suffix(path, ".gz");
    size_t stem = n - 4 - (gz ? 3 : 0);
    if (stem + 8 >= outlen) return -1;
    memcpy(out, path, stem);
    /* keep the case of the original extension's first letter */
    int upper = path[stem + 1] >= 'A' && path[stem + 1] <= 'Z';
    for (int i = 0; i < 4; i++) {
        char ch = to_ext[i];
        if (upper && ch >= 'a' && ch <= 'z') ch = (char)(ch - 'a' + 'A');
        out[stem + i] = ch;
    }
    out[stem + 4] = 0;
    if (gz) strcpy(out + stem + 4, path + n - 3);
    if (file_exists(out)) return 0;
    /* the other compression state */
    if (gz) out[stem + 4] = 0;
    else strcpy(out + stem + 4, ".gz");
    if (file_exists(out)) return 0;
    /* neither exists: report the plain name */
    if (gz) strcpy(out + stem + 4, path + n - 3);
    else out[stem + 4] = 0;
    return 0;
}

/* ---------------------------------------------------------------- reader */
/* A NIfTI file opened up to its data: the header checked, the data file
 * open (s) and the data's size checked against what it can hold.  The full
 * reader (spsw__read_nifti) and the region layout (spsw__nifti_layout)
 * share it. */
typedef struct nii {
    src_t s;
    hdr_t H;
    char hpath[PATH_MAX_LEN], dpath[PATH_MAX_LEN];
    const char *datapath;
    int given_img;        /* path names the .img of a pair */
    int dims[3], scaled;
    size_t bytes, nvox;
    spsw_file_type_t ft;
    double slope, inter;
    uint64_t voff;
    int64_t extra;
} nii_t;

/* Step 1: the header file (path, or the .hdr beside a given .img) opened
 * into N->s, and its header read and parsed into N->H. */
static int nifti_header(nii_t *N, const char *path, char *err, size_t errlen)
{
    N->given_img = has_suffix(path, ".img") || has_suffix(path, ".img.gz");
    if (strlen(path) >= PATH_MAX_LEN) {
        spsw__seterr(err, errlen, "path too long");
        return SPSW_EINVAL;
    }
    if (N->given_img) {
        if (sibling(path, N->hpath, PATH_MAX_LEN, ".hdr") < 0) return SPSW_EINVAL;
    } else {
        snprintf(N->hpath, PATH_MAX_LEN, "%s", path);
    }
    int rc = src_open(&N->s, N->hpath, err, errlen);
    if (rc < 0) return rc;
    unsigned char h[NII2_HDR];
    memset(h, 0, sizeof h);
    int zerr;
    size_t got = src_read(&N->s, h, NII1_HDR, &zerr);
    if (got == NII1_HDR) {
        int32_t sz;
        memcpy(&sz, h, 4);
        if (sz == NII2_HDR || g32(h, 0, 1) == NII2_HDR)
            got += src_read(&N->s, h + NII1_HDR, NII2_HDR - NII1_HDR, &zerr);
    }
    if (zerr < 0) {
        spsw__seterr(err, errlen, "%s: corrupt gzip stream in the header", N->hpath);
        return SPSW_EFORMAT;
    }
    rc = parse_header(&N->H, h, got, N->hpath, err, errlen);
    if (rc < 0) return rc;
    if ((has_suffix(path, ".nii") || has_suffix(path, ".nii.gz")) && N->H.pair) {
        spsw__seterr(err, errlen, "%s: a .nii file needs the single-file magic (n+1 / n+2)", path);
        return SPSW_EFORMAT;
    }
    /* (a .hdr with the single-file magic n+1 carries its data itself) */
    return SPSW_OK;
}

/* Step 2: the volume the header describes: dims (the first three axes;
 * the product of the others is N->extra), the file type, the bytes, the
 * scaling, bounded by opts->max_bytes. */
static int nifti_shape(nii_t *N, const spsw_read_opts_t *o, char *err, size_t errlen)
{
    const hdr_t *H = &N->H;
    const char *hpath = N->hpath;
    int64_t nd = H->dim[0];
    if (nd < 1 || nd > 7) {
        spsw__seterr(err, errlen, "%s: dim[0] = %lld, not 1..7", hpath, (long long)nd);
        return SPSW_EFORMAT;
    }
    for (int i = 0; i < 3; i++) {
        int64_t v = i < nd ? H->dim[i + 1] : 1;
        if (v < 1 || v > SPSW__MAX_AXIS) {
            spsw__seterr(err, errlen, "%s: dim[%d] = %lld out of range 1..%d", hpath, i + 1,
                         (long long)v, SPSW__MAX_AXIS);
            return SPSW_EFORMAT;
        }
        N->dims[i] = (int)v;
    }
    N->extra = 1;
    for (int i = 4; i <= nd; i++) {
        if (H->dim[i] < 1) {
            spsw__seterr(err, errlen, "%s: dim[%d] = %lld, must be >= 1", hpath, i,
                         (long long)H->dim[i]);
            return SPSW_EFORMAT;
        }
        N->extra = N->extra > INT32_MAX / H->dim[i] ? INT32_MAX : N->extra * H->dim[i];
    }
    N->ft = nifti_type(H->datatype);
    if (N->ft == SPSW_FT_NONE) {
        spsw__seterr(err, errlen, "%s: NIfTI datatype %d not supported (uint8, int8, int16, uint16, "
                     "int32, uint32, int64, uint64, float32, float64)", hpath, H->datatype);
        return SPSW_EUNSUPPORTED;
    }
    size_t elem = spsw__file_type_size(N->ft);
    if (H->bitpix != (int)(8 * elem)) {
        spsw__seterr(err, errlen, "%s: bitpix %d does not match datatype %d (%s)", hpath, H->bitpix,
                     H->datatype, spsw_file_type_name(N->ft));
        return SPSW_EFORMAT;
    }
    int rc = spsw__read_check_dims(N->dims, elem, &N->bytes, hpath, err, errlen);
    if (rc < 0) return rc;
    N->nvox = N->bytes / elem;
    N->scaled = 0;
    N->slope = 1.0;
    N->inter = 0.0;
    if (H->version && isfinite(H->slope) && H->slope != 0.0) {
        N->slope = H->slope;
        N->inter = isfinite(H->inter) ? H->inter : 0.0;
        N->scaled = !(N->slope == 1.0 && N->inter == 0.0);
    }
    size_t stored;
    if (spsw__mul_size(N->nvox, spsw_dtype_size(spsw__stored_dtype(N->ft, N->scaled)), &stored))
        return SPSW_ERANGE;
    return spsw__read_check_max(stored, o, hpath, err, errlen);
}

/* Step 3: where the data is: vox_offset, the data file of a pair opened
 * into N->s in place of the header's, and the data's size against what
 * that file can hold (before anything is allocated). */
static int nifti_data(nii_t *N, const char *path, char *err, size_t errlen)
{
    const hdr_t *H = &N->H;
    if (!(H->vox_offset >= 0) || H->vox_offset > 9.0e18) {
        spsw__seterr(err, errlen, "%s: bad vox_offset %g", N->hpath, H->vox_offset);
        return SPSW_EFORMAT;
    }
    N->voff = (uint64_t)H->vox_offset;
    N->datapath = N->hpath;
    if (H->pair) {
        src_close(&N->s);
        if (N->given_img) snprintf(N->dpath, PATH_MAX_LEN, "%s", path);
        else if (sibling(N->hpath, N->dpath, PATH_MAX_LEN, ".img") < 0) return SPSW_EINVAL;
        N->datapath = N->dpath;
        int rc = src_open(&N->s, N->dpath, err, errlen);
        if (rc < 0) return rc;
    } else if (N->voff < (uint64_t)(H->version == 2 ? NII2_HDR : NII1_HDR)) {
        spsw__seterr(err, errlen, "%s: vox_offset %llu inside the header", N->hpath,
                     (unsigned long long)N->voff);
        return SPSW_EFORMAT;
    }
    uint64_t cap = src_capacity(&N->s);
    if (!N->s.gz) cap = N->s.size > N->voff ? N->s.size - N->voff : 0;
    return spsw__read_check_cap(N->bytes, cap, N->datapath, "voxel data", err, errlen);
}

/* The header and the data file of path into *out (allocated here; its s
 * open), or a status and *out NULL.  opts->max_bytes bounds the whole
 * volume. */
static int nifti_open(nii_t **out, const char *path, const spsw_read_opts_t *o, char *err, size_t errlen)
{
    nii_t *N = calloc(1, sizeof *N);
    *out = NULL;
    if (!N) return SPSW_ENOMEM;
    int rc = nifti_header(N, path, err, errlen);
    if (rc == SPSW_OK) rc = nifti_shape(N, o, err, errlen);
    if (rc == SPSW_OK) rc = nifti_data(N, path, err, errlen);
    if (rc < 0) {
        src_close(&N->s);
        free(N);
        return rc;
    }
    *out = N;
    return SPSW_OK;
}

/* The voxels as the file stores them (N->bytes from N->voff) into *raw
 * (malloc'ed); closes N->s. */
static int nifti_voxels(nii_t *N, void **raw, char *err, size_t errlen)
{
    *raw = NULL;
    int rc = src_skip_to(&N->s, N->voff, N->datapath, err, errlen);
    void *buf = rc == SPSW_OK ? malloc(N->bytes) : NULL;
    if (rc == SPSW_OK && !buf) rc = SPSW_ENOMEM;
    if (rc < 0) {
        src_close(&N->s);
        return rc;
    }
    int zerr;
    size_t got = src_read(&N->s, buf, N->bytes, &zerr);
    src_close(&N->s);
    if (got != N->bytes) {
        free(buf);
        if (zerr < 0) {
            spsw__seterr(err, errlen, "%s: corrupt gzip data after %zu of %zu bytes", N->datapath, got,
                         N->bytes);
            return SPSW_EFORMAT;
        }
        spsw__seterr(err, errlen, "%s: truncated: expected %zu data bytes, found %zu", N->datapath,
                     N->bytes, got);
        return SPSW_ETRUNC;
    }
    *raw = buf;
    return SPSW_OK;
}

/* What the reader tells about the file in info. */
static void nifti_info(const nii_t *N, const spsw_read_opts_t *o, spsw_dtype_t dt, double sp[3],
                       spsw_read_info_t *info)
{
    for (int i = 0; i < 3; i++) {
        double p = fabs(N->H.pixdim[i + 1]);
        sp[i] = (isfinite(p) && p > 0) ? p : 1.0;
        if (o && o->spacing[i] > 0) sp[i] = o->spacing[i];
    }
    spsw__info_plain(info, N->H.version == 2 ? "nifti-2" : N->H.version == 1 ? "nifti-1" : "analyze",
                     N->ft, dt, N->dims, sp);
    info->scl_slope = N->scaled ? N->slope : 1.0;
    info->scl_inter = N->scaled ? N->inter : 0.0;
    info->scaled = N->scaled;
    info->extra_volumes = (int)(N->extra - 1);
    orient(&N->H, info);
}

int spsw__read_nifti(spsw_volume_t **out, const char *path, const spsw_read_opts_t *o,
                     spsw_read_info_t *info, char *err, size_t errlen)
{
    nii_t *N;
    int rc = nifti_open(&N, path, o, err, errlen);
    if (rc < 0) return rc;
    void *raw, *buf;
    spsw_dtype_t dt;
    rc = nifti_voxels(N, &raw, err, errlen);
    if (rc == SPSW_OK)
        rc = spsw__convert_owned(raw, N->nvox, N->ft, N->H.swap, N->scaled, N->slope, N->inter, &buf, &dt);
    if (rc < 0) {
        free(N);
        return rc;
    }
    double sp[3];
    spsw_read_info_t got_info = info ? *info : (spsw_read_info_t){0};
    nifti_info(N, o, dt, sp, &got_info);
    rc = spsw__read_make_owned(out, dt, N->dims, sp, buf);
    free(N);
    if (rc < 0) return rc;
    if (info) *info = got_info;
    return SPSW_OK;
}

int spsw__nifti_layout(const char *path, const spsw_read_opts_t *o, spsw__layout_t *L,
                       spsw_read_info_t *info, char *err, size_t errlen)
{
    spsw_read_opts_t uncapped;
    if (o) {
        uncapped = *o;
        uncapped.max_bytes = 0; /* the region, not the volume, is bounded by the caller */
        o = &uncapped;
    }
    nii_t *N;
    int rc = nifti_open(&N, path, o, err, errlen);
    if (rc < 0) return rc;
    memset(L, 0, sizeof *L);
    L->gzip = N->s.gz;
    src_close(&N->s);
    snprintf(L->data_path, sizeof L->data_path, "%s", N->datapath);
    L->data_off = L->gzip ? 0 : N->voff;
    L->gz_skip = L->gzip ? N->voff : 0;
    L->ft = N->ft;
    L->swap = N->H.swap;
    L->scaled = N->scaled;
    L->slope = N->slope;
    L->inter = N->inter;
    memcpy(L->dims, N->dims, sizeof L->dims);
    nifti_info(N, o, spsw__stored_dtype(N->ft, N->scaled), L->sp, info);
    snprintf(L->format, sizeof L->format, "%s", info->format);
    free(N);
    return SPSW_OK;
}
