/*
 * spsw_gl.h — warp the final base plane to the screen by OpenGL texture
 * mapping, off-screen through OSMesa (server side only; see docs/GLWARP.md).
 *
 * OVERVIEW
 *   The base plane (premultiplied RGBA float32, full or partial) is uploaded
 *   as a float texture and drawn as one quad whose corners are transformed
 *   by the factor's 3x3 warp matrix into homogeneous clip coordinates, so the
 *   rasteriser interpolates texture coordinates perspective-correctly (an
 *   affine warp under parallel projection, a projective one under
 *   perspective).  Bilinear filtering with a transparent clamp-to-border,
 *   the background composited in the fragment shader, an RGBA8 render
 *   target read back with glReadPixels: the same 8-bit RGBA image, row 0 at
 *   the top, as spsw_warp_cpu, up to a level or two of rounding.
 *
 * USAGE SKETCH
 *     spsw_glwarp_t *g;  char err[256];
 *     if (spsw_glwarp_create(&g, NULL, err, sizeof err) == 0) {
 *         o.warp = spsw_glwarp_warp;  o.warp_user = g;     // spsw_render_opts_t
 *     } else {
 *         fprintf(stderr, "GL warp unavailable (%s); using the CPU warp\n", err);
 *     }
 *     ... spsw_render_image(r, vol, &cam, &o, px, stride, NULL) ...
 *     spsw_glwarp_destroy(g);
 *
 * THREADS AND GL STATE
 *   One spsw_glwarp_t is used by one thread at a time (it may move from
 *   thread to thread between calls); distinct objects may be used from
 *   distinct threads concurrently.  Each call makes the object's OSMesa
 *   context current on the calling thread and releases it before returning,
 *   so afterwards no context is current on that thread (a context of the
 *   caller's own that was current is not restored).  The object owns one
 *   context for its whole life; render target and texture are resized when
 *   the screen or base-plane size changes.
 *
 *   The llvmpipe rasteriser's thread count has one interface, the process
 *   environment variable LP_NUM_THREADS, read once per process when the
 *   first OSMesa context is created.  The library never changes the
 *   environment (setenv is not safe against getenv in other threads): set
 *   LP_NUM_THREADS yourself (export it, or setenv before starting threads
 *   and before the first GL warp).  opts->threads != 0 states the count you
 *   set: spsw_glwarp_create checks LP_NUM_THREADS says so (N, or 0 for < 0)
 *   and fails with SPSW_EINVAL naming the variable otherwise.
 */
#ifndef SPSW_GL_H
#define SPSW_GL_H

#include "spsw.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct spsw_glwarp spsw_glwarp_t;

typedef struct spsw_glwarp_opts {
    int threads;               /* llvmpipe rasteriser threads: 0 = whatever the environment
                                  says; > 0: that many worker threads; < 0: none (rasterise
                                  in the calling thread).  Nonzero is checked against
                                  LP_NUM_THREADS, which the caller sets (THREADS above). */
    int reserved[4];           /* must be 0 */
} spsw_glwarp_opts_t;

/**
 * Create a GL warp: one OSMesa context (compatibility profile, GL >= 2.1 with
 * framebuffer objects), a shader program and a start-up self-test that
 * draws a known texture and checks the pixels read back.  opts NULL = all
 * defaults.  err (may be NULL) receives a one-line message on failure that
 * a caller can print before falling back to spsw_warp_cpu.
 * Errors: SPSW_EINVAL (out NULL, reserved fields set), SPSW_ENOGL (OSMesa
 * cannot create a context, or the GL lacks shaders, framebuffer objects or
 * a usable texture format), SPSW_EGL (shader compile/link failed, self-test
 * gave wrong pixels, any other GL error), SPSW_ENOMEM.
 */
SPSW_API int spsw_glwarp_create(spsw_glwarp_t **out, const spsw_glwarp_opts_t *opts, char *err,
                                size_t errlen);
/** spsw_glwarp_create taking all the object's memory from alloc (NULL =
 *  malloc/free; OSMesa's own memory is the driver's).  Same errors. */
SPSW_API int spsw_glwarp_create_alloc(spsw_glwarp_t **out, const spsw_glwarp_opts_t *opts,
                                      const spsw_allocator_t *alloc, char *err, size_t errlen);
/** Destroy the context and its GL objects.  NULL is a no-op. */
SPSW_API void spsw_glwarp_destroy(spsw_glwarp_t *g);

/**
 * Warp `base` (premultiplied RGBA float32; any rect of the global base plane,
 * an empty rect gives the plain background) to a width x height 8-bit RGBA
 * image over bg (non-premultiplied RGBA in [0,1]; NULL = transparent black),
 * rgba8 holding height rows of stride bytes, row 0 at the top.  Same
 * signature as spsw_warp_fn: pass the spsw_glwarp_t * as user.  Same output
 * as spsw_warp_cpu up to rounding (a difference of at most 2 levels per
 * channel is what the tests require; see docs/GLWARP.md for the measured one).
 * Errors: SPSW_EINVAL (NULL pointers, sizes < 1, stride < 4 * width,
 * singular or non-finite warp matrix), SPSW_ERANGE (base plane larger than
 * the GL texture limit, or screen larger than the render-target limit; the
 * message names both), SPSW_ENOMEM, SPSW_EGL (GL error; the message names it).
 * The details of the last error: spsw_glwarp_errmsg.
 */
SPSW_API int spsw_glwarp_warp(void *user, const spsw_factor_t *f, const spsw_plane_t *base,
                              const float bg[4], uint8_t *rgba8, int width, int height,
                              size_t stride);

/** Details of the last error of g (empty string if none; never NULL). */
SPSW_API const char *spsw_glwarp_errmsg(const spsw_glwarp_t *g);

/** What the context runs on, for logs and --stats; strings owned by g. */
typedef struct spsw_glwarp_info {
    const char *renderer;      /* GL_RENDERER, e.g. "llvmpipe (LLVM 15.0.6, 256 bits)" */
    const char *version;       /* GL_VERSION */
    const char *texture_format;/* "GL_RGBA32F" or the fallback in use ("GL_RGBA16") */
    int max_texture_size;      /* largest base-plane side accepted */
    int max_screen_size;       /* largest screen side accepted */
} spsw_glwarp_info_t;
SPSW_API int spsw_glwarp_get_info(const spsw_glwarp_t *g, spsw_glwarp_info_t *out);

#ifdef __cplusplus
}
#endif
#endif /* SPSW_GL_H */
