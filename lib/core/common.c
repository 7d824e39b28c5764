/* Versions, status codes, allocation, small maths and threading helpers. */
#include <errno.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "internal.h"

SPSW_API const char *spsw_version_string(void) { return SPSW_VERSION_STRING; }

SPSW_API int spsw_version_number(void) { return SPSW_VERSION_NUMBER; }

SPSW_API const char *spsw_strerror(int code)
{
    switch (code) {
    case SPSW_OK: return "success";
#define SPSW__ERR_TEXT(name, value, text) case value: return text;
    SPSW_ERRNO_MAP(SPSW__ERR_TEXT)
#undef SPSW__ERR_TEXT
    default: return "unknown error";
    }
}

SPSW_API const char *spsw_errname(int code)
{
    switch (code) {
    case SPSW_OK: return "SPSW_OK";
#define SPSW__ERR_NAME(name, value, text) case value: return "SPSW_" #name;
    SPSW_ERRNO_MAP(SPSW__ERR_NAME)
#undef SPSW__ERR_NAME
    default: return "SPSW_UNKNOWN";
    }
}

SPSW_API size_t spsw_dtype_size(spsw_dtype_t dtype)
{
    switch (dtype) {
    case SPSW_U8: case SPSW_I8: return 1;
    case SPSW_U16: case SPSW_I16: return 2;
    case SPSW_F32: case SPSW_I32: case SPSW_U32: return 4;
    case SPSW_F64: return 8;
    default: return 0;
    }
}

void spsw__renderer_error(spsw_renderer_t *r, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(r->errmsg, sizeof r->errmsg, fmt, ap);
    va_end(ap);
}

void spsw__mat4_mul(const double a[16], const double b[16], double out[16])
{
    double t[16];
    for (int i = 0; i < 4; i++)
        for (int j = 0; j < 4; j++) {
            double s = 0.0;
            for (int k = 0; k < 4; k++) s += a[4 * i + k] * b[4 * k + j];
            t[4 * i + j] = s;
        }
    memcpy(out, t, sizeof t);
}

void spsw__mat4_apply(const double m[16], const double p[4], double out[4])
{
    double t[4];
    for (int i = 0; i < 4; i++)
        t[i] = m[4 * i] * p[0] + m[4 * i + 1] * p[1] + m[4 * i + 2] * p[2] + m[4 * i + 3] * p[3];
    memcpy(out, t, sizeof t);
}

int spsw__mat4_invert(const double m[16], double out[16])
{
    /* Gauss-Jordan with partial pivoting. */
    double a[4][8];
    for (int i = 0; i < 4; i++)
        for (int j = 0; j < 8; j++) a[i][j] = j < 4 ? m[4 * i + j] : (j - 4 == i ? 1.0 : 0.0);
    for (int c = 0; c < 4; c++) {
        int p = c;
        for (int r = c + 1; r < 4; r++)
            if (fabs(a[r][c]) > fabs(a[p][c])) p = r;
        if (fabs(a[p][c]) < 1e-300) return SPSW_EINVAL;
        if (p != c)
            for (int j = 0; j < 8; j++) { double t = a[c][j]; a[c][j] = a[p][j]; a[p][j] = t; }
        double inv = 1.0 / a[c][c];
        for (int j = 0; j < 8; j++) a[c][j] *= inv;
        for (int r = 0; r < 4; r++)
            if (r != c) {
                double fct = a[r][c];
                if (fct != 0.0)
                    for (int j = 0; j < 8; j++) a[r][j] -= fct * a[c][j];
            }
    }
    for (int i = 0; i < 4; i++)
        for (int j = 0; j < 4; j++) out[4 * i + j] = a[i][j + 4];
    return SPSW_OK;
}

