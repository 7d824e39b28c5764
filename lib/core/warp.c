/* CPU warp of the base plane to the screen; screen-plane conversion. */
#include <math.h>
#include <string.h>

#include "internal.h"

static int invert3(const double m[9], double o[9])
{
    double a = m[0], b = m[1], c = m[2], d = m[3], e = m[4], f = m[5], g = m[6], h = m[7], i = m[8];
    double A = e * i - f * h, B = -(d * i - f * g), C = d * h - e * g;
    double det = a * A + b * B + c * C;
    if (!(fabs(det) > 1e-300)) return -1;
    double id = 1.0 / det;
    o[0] = A * id; o[1] = -(b * i - c * h) * id; o[2] = (b * f - c * e) * id;
    o[3] = B * id; o[4] = (a * i - c * g) * id;  o[5] = -(a * f - c * d) * id;
    o[6] = C * id; o[7] = -(a * h - b * g) * id; o[8] = (a * e - b * d) * id;
    return 0;
}

static inline uint8_t to8(float x)
{
    if (!(x > 0.0f)) return 0;
    if (x >= 1.0f) return 255;
    return (uint8_t)(x * 255.0f + 0.5f);
}

static inline void texel(const spsw_plane_t *p, int x, int y, float out[4])
{
    if (x < 0 || y < 0 || x >= p->w || y >= p->h) {
        out[0] = out[1] = out[2] = out[3] = 0.0f;
        return;
    }
    memcpy(out, p->rgba + (size_t)y * p->stride + 4 * (size_t)x, sizeof(float) * 4);
}

SPSW_API int spsw_warp_cpu(const spsw_factor_t *f, const spsw_plane_t *base, const float bg[4],
                           uint8_t *rgba8, int width, int height, size_t stride)
{
    if (!f || !base || !rgba8 || width < 1 || height < 1 || stride < 4 * (size_t)width) return SPSW_EINVAL;
    if (base->w < 0 || base->h < 0 || (base->w > 0 && base->h > 0 && (!base->rgba || base->stride < 4 * (size_t)base->w)))
        return SPSW_EINVAL;
    double Hi[9];
    if (invert3(f->warp, Hi) < 0) return SPSW_EINVAL;
    /* the warp maps the camera's screen; scale if the output size differs */
    const double sx = f->camera.width > 0 ? (double)f->camera.width / width : 1.0;
    const double sy = f->camera.height > 0 ? (double)f->camera.height / height : 1.0;
    const float b0 = bg ? bg[0] * bg[3] : 0, b1 = bg ? bg[1] * bg[3] : 0, b2 = bg ? bg[2] * bg[3] : 0,
                b3 = bg ? bg[3] : 0;
    const int empty = base->w == 0 || base->h == 0;
    for (int py = 0; py < height; py++) {
        uint8_t *o = rgba8 + (size_t)py * stride;
        const double Y = (py + 0.5) * sy;
        for (int px = 0; px < width; px++, o += 4) {
            float c[4] = {0, 0, 0, 0};
            if (!empty) {
                const double X = (px + 0.5) * sx;
                double w = Hi[6] * X + Hi[7] * Y + Hi[8];
                if (w > 0 || w < 0) {
                    double u = (Hi[0] * X + Hi[1] * Y + Hi[2]) / w - base->x;
                    double v = (Hi[3] * X + Hi[4] * Y + Hi[5]) / w - base->y;
                    if (u > -1.0 && v > -1.0 && u < base->w && v < base->h) {
                        int x0 = (int)floor(u), y0 = (int)floor(v);
                        float fx = (float)(u - x0), fy = (float)(v - y0);
                        float t00[4], t10[4], t01[4], t11[4];
                        texel(base, x0, y0, t00);
                        texel(base, x0 + 1, y0, t10);
                        texel(base, x0, y0 + 1, t01);
                        texel(base, x0 + 1, y0 + 1, t11);
                        for (int ch = 0; ch < 4; ch++)
                            c[ch] = (1 - fy) * ((1 - fx) * t00[ch] + fx * t10[ch]) +
                                    fy * ((1 - fx) * t01[ch] + fx * t11[ch]);
                    }
                }
            }
            const float t = 1.0f - c[3];
            o[0] = to8(c[0] + t * b0);
            o[1] = to8(c[1] + t * b1);
            o[2] = to8(c[2] + t * b2);
            o[3] = to8(c[3] + t * b3);
        }
    }
    return SPSW_OK;
}

SPSW_API int spsw_plane_to_rgba8(const spsw_plane_t *s, const float bg[4], uint8_t *rgba8, int width,
                                 int height, size_t stride)
{
    if (!s || !rgba8 || width < 1 || height < 1 || stride < 4 * (size_t)width) return SPSW_EINVAL;
    const float b0 = bg ? bg[0] * bg[3] : 0, b1 = bg ? bg[1] * bg[3] : 0, b2 = bg ? bg[2] * bg[3] : 0,
                b3 = bg ? bg[3] : 0;
    for (int py = 0; py < height; py++) {
        uint8_t *o = rgba8 + (size_t)py * stride;
        for (int px = 0; px < width; px++, o += 4) {
            float c[4];
            texel(s, px - s->x, py - s->y, c);
            const float t = 1.0f - c[3];
            o[0] = to8(c[0] + t * b0);
            o[1] = to8(c[1] + t * b1);
            o[2] = to8(c[2] + t * b2);
            o[3] = to8(c[3] + t * b3);
        }
    }
    return SPSW_OK;
}
