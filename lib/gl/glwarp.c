/*
 * glwarp.c — the base-plane warp by texture mapping through OSMesa.
 *
 * How (see docs/GLWARP.md): the base plane becomes a float RGBA texture
 * (GL_LINEAR, clamp to a (0,0,0,0) border); one quad covering the plane's
 * rect grown by one pixel (beyond it every bilinear sample is exactly 0) is
 * sent in clip coordinates computed here in double from the 3x3 warp, so the
 * rasteriser's perspective-correct interpolation reproduces the inverse
 * warp of spsw_warp_cpu exactly; the fragment shader composites the
 * premultiplied background; the RGBA8 framebuffer object quantises with
 * round-to-nearest as the CPU warp does.  The y mapping has none of the
 * usual flip: screen row y is GL window row y, so glReadPixels (bottom row
 * of GL first) returns screen row 0 = top first, with no copy.  Only the
 * part of the plane that can reach the screen is uploaded (glw_visible).
 */
#define GL_GLEXT_PROTOTYPES 1
#include "spsw_gl.h"
#include "../common/common.h"

#include <GL/osmesa.h>
#include <GL/gl.h>
#include <GL/glext.h>

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>


/* OSMesa and GL are loaded when the first warp is created (dlopen), not
 * linked: a program that links libspsw-gl but warps on the CPU never maps
 * libOSMesa and the LLVM it pulls in (about 45 MB of resident pages in every
 * process otherwise).  The table of entry points is process-wide, filled
 * once (pthread_once) and read-only afterwards; every call below goes
 * through it by the macros that follow (the GL headers' prototypes give the
 * pointer types). */
#include <dlfcn.h>
#include <pthread.h>

#define GLW_FUNCS(X) X(OSMesaCreateContextAttribs) X(OSMesaCreateContextExt) X(OSMesaDestroyContext) \
    X(OSMesaGetProcAddress) X(OSMesaMakeCurrent) X(glActiveTexture) X(glAttachShader) \
    X(glBindAttribLocation) X(glBindBuffer) X(glBindFramebuffer) X(glBindRenderbuffer) X(glBindTexture) \
    X(glCheckFramebufferStatus) X(glClear) X(glClearColor) X(glCompileShader) X(glCreateProgram) \
    X(glCreateShader) X(glDeleteFramebuffers) X(glDeleteProgram) X(glDeleteRenderbuffers) X(glDeleteShader) \
    X(glDeleteTextures) X(glDisable) X(glDisableVertexAttribArray) X(glDrawArrays) \
    X(glEnableVertexAttribArray) X(glFinish) X(glFramebufferRenderbuffer) X(glGenFramebuffers) \
    X(glGenRenderbuffers) X(glGenTextures) X(glGetError) X(glGetIntegerv) X(glGetProgramInfoLog) \
    X(glGetProgramiv) X(glGetShaderInfoLog) X(glGetShaderiv) X(glGetString) X(glGetStringi) \
    X(glGetUniformLocation) X(glLinkProgram) X(glPixelStorei) X(glReadBuffer) X(glReadPixels) \
    X(glRenderbufferStorage) X(glShaderSource) X(glTexImage2D) X(glTexParameterfv) X(glTexParameteri) \
    X(glTexSubImage2D) X(glUniform1i) X(glUniform2f) X(glUniform3fv) X(glUniform4f) X(glUseProgram) \
    X(glVertexAttribPointer) X(glViewport)

static struct {
#define X(f) __typeof__(&f) f;
    GLW_FUNCS(X)
#undef X
} glw_fn;
static pthread_once_t glw_once = PTHREAD_ONCE_INIT;
static char glw_load_err[192];   /* set once by glw_load_once; "" = loaded */

static void glw_load_once(void)
{
    static const char *const sonames[] = { "libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so" };
    void *h = NULL;
    for (size_t i = 0; i < sizeof sonames / sizeof sonames[0] && !h; i++)
        h = dlopen(sonames[i], RTLD_NOW | RTLD_LOCAL);
    if (!h) {
        const char *e = dlerror();
        snprintf(glw_load_err, sizeof glw_load_err, "cannot load libOSMesa (%s)", e ? e : "not found");
        return;
    }
    void *p;
#define X(f)                                                                                         \
    p = dlsym(h, #f);                                                                                \
    if (!p && glw_fn.OSMesaGetProcAddress) p = (void *)glw_fn.OSMesaGetProcAddress(#f);              \
    if (!p) {                                                                                        \
        snprintf(glw_load_err, sizeof glw_load_err, "libOSMesa has no %s", #f);                      \
        return;                                                                                      \
    }                                                                                                \
    memcpy(&glw_fn.f, &p, sizeof p);
    GLW_FUNCS(X)
#undef X
    glw_load_err[0] = 0; /* the handle stays open for the process */
}

/* 0, or the reason OSMesa cannot be used. */
static const char *glw_load(void)
{
    pthread_once(&glw_once, glw_load_once);
    return glw_load_err[0] ? glw_load_err : NULL;
}

#define OSMesaCreateContextAttribs (glw_fn.OSMesaCreateContextAttribs)
#define OSMesaCreateContextExt (glw_fn.OSMesaCreateContextExt)
#define OSMesaDestroyContext (glw_fn.OSMesaDestroyContext)
#define OSMesaGetProcAddress (glw_fn.OSMesaGetProcAddress)
#define OSMesaMakeCurrent (glw_fn.OSMesaMakeCurrent)
#define glActiveTexture (glw_fn.glActiveTexture)
#define glAttachShader (glw_fn.glAttachShader)
#define glBindAttribLocation (glw_fn.glBindAttribLocation)
#define glBindBuffer (glw_fn.glBindBuffer)
#define glBindFramebuffer (glw_fn.glBindFramebuffer)
#define glBindRenderbuffer (glw_fn.glBindRenderbuffer)
#define glBindTexture (glw_fn.glBindTexture)
#define glCheckFramebufferStatus (glw_fn.glCheckFramebufferStatus)
#define glClear (glw_fn.glClear)
#define glClearColor (glw_fn.glClearColor)
#define glCompileShader (glw_fn.glCompileShader)
#define glCreateProgram (glw_fn.glCreateProgram)
#define glCreateShader (glw_fn.glCreateShader)
#define glDeleteFramebuffers (glw_fn.glDeleteFramebuffers)
#define glDeleteProgram (glw_fn.glDeleteProgram)
#define glDeleteRenderbuffers (glw_fn.glDeleteRenderbuffers)
#define glDeleteShader (glw_fn.glDeleteShader)
#define glDeleteTextures (glw_fn.glDeleteTextures)
#define glDisable (glw_fn.glDisable)
#define glDisableVertexAttribArray (glw_fn.glDisableVertexAttribArray)
#define glDrawArrays (glw_fn.glDrawArrays)
#define glEnableVertexAttribArray (glw_fn.glEnableVertexAttribArray)
#define glFinish (glw_fn.glFinish)
#define glFramebufferRenderbuffer (glw_fn.glFramebufferRenderbuffer)
#define glGenFramebuffers (glw_fn.glGenFramebuffers)
#define glGenRenderbuffers (glw_fn.glGenRenderbuffers)
#define glGenTextures (glw_fn.glGenTextures)
#define glGetError (glw_fn.glGetError)
#define glGetIntegerv (glw_fn.glGetIntegerv)
#define glGetProgramInfoLog (glw_fn.glGetProgramInfoLog)
#define glGetProgramiv (glw_fn.glGetProgramiv)
#define glGetShaderInfoLog (glw_fn.glGetShaderInfoLog)
#define glGetShaderiv (glw_fn.glGetShaderiv)
#define glGetString (glw_fn.glGetString)
#define glGetStringi (glw_fn.glGetStringi)
#define glGetUniformLocation (glw_fn.glGetUniformLocation)
#define glLinkProgram (glw_fn.glLinkProgram)
#define glPixelStorei (glw_fn.glPixelStorei)
#define glReadBuffer (glw_fn.glReadBuffer)
#define glReadPixels (glw_fn.glReadPixels)
#define glRenderbufferStorage (glw_fn.glRenderbufferStorage)
#define glShaderSource (glw_fn.glShaderSource)
#define glTexImage2D (glw_fn.glTexImage2D)
#define glTexParameterfv (glw_fn.glTexParameterfv)
#define glTexParameteri (glw_fn.glTexParameteri)
#define glTexSubImage2D (glw_fn.glTexSubImage2D)
#define glUniform1i (glw_fn.glUniform1i)
#define glUniform2f (glw_fn.glUniform2f)
#define glUniform3fv (glw_fn.glUniform3fv)
#define glUniform4f (glw_fn.glUniform4f)
#define glUseProgram (glw_fn.glUseProgram)
#define glVertexAttribPointer (glw_fn.glVertexAttribPointer)
#define glViewport (glw_fn.glViewport)

#define GLW_ERRLEN 256

struct spsw_glwarp {
    spsw_allocator_t alloc;     /* all zero: malloc/free */
    OSMesaContext ctx;
    uint8_t dummy[16];          /* OSMesa's own 1x1 colour buffer; we draw into the FBO */
    GLuint prog, tex, fbo, rb;
    GLint loc_tex, loc_bg, loc_map, loc_cov, loc_ncov;
    int ncov;                   /* the frame's silhouette edges (spsw_factor_coverage; 0: none) */
    double cov[SPSW_COVERAGE_EDGES][3];
    int fb_w, fb_h;             /* render-target size (0 = none yet) */
    int tex_w, tex_h;           /* texture size (0 = none yet) */
    GLenum tex_ifmt;            /* GL_RGBA32F or fallback */
    const char *tex_name;
    int max_tex, max_screen;
    float *scratch;             /* repacking rows of odd strides */
    size_t scratch_bytes;
    char renderer[128], version[128];
    char err[GLW_ERRLEN];
};

static void glw_seterr(spsw_glwarp_t *g, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void glw_seterr(spsw_glwarp_t *g, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(g->err, sizeof g->err, fmt, ap);
    va_end(ap);
}

static const char *glw_errname(GLenum e)
{
    switch (e) {
    case GL_NO_ERROR: return "GL_NO_ERROR";
    case GL_INVALID_ENUM: return "GL_INVALID_ENUM";
    case GL_INVALID_VALUE: return "GL_INVALID_VALUE";
    case GL_INVALID_OPERATION: return "GL_INVALID_OPERATION";
    case GL_INVALID_FRAMEBUFFER_OPERATION: return "GL_INVALID_FRAMEBUFFER_OPERATION";
    case GL_OUT_OF_MEMORY: return "GL_OUT_OF_MEMORY";
    case GL_STACK_OVERFLOW: return "GL_STACK_OVERFLOW";
    case GL_STACK_UNDERFLOW: return "GL_STACK_UNDERFLOW";
    default: return "unknown GL error";
    }
}

/* Drain the GL error queue; on an error set the message and return the
 * matching spsw code. */
static int glw_check(spsw_glwarp_t *g, const char *what)
{
    GLenum e = glGetError(), first = e;
    int guard = 0;
    while (e != GL_NO_ERROR && guard++ < 16)
        e = glGetError();
    if (first == GL_NO_ERROR)
        return 0;
    glw_seterr(g, "GL warp: %s failed with %s (0x%04x)", what, glw_errname(first), (unsigned)first);
    return first == GL_OUT_OF_MEMORY ? SPSW_ENOMEM : SPSW_EGL;
}

/* The context is current only inside our calls: made current on entry and
 * released on exit, so it is never left current on a thread that may stop
 * using it while another thread takes over (a server that warps from a
 * worker thread), and it is never current on two threads at once. */
static int glw_make_current(spsw_glwarp_t *g)
{
    if (!OSMesaMakeCurrent(g->ctx, g->dummy, GL_UNSIGNED_BYTE, 1, 1)) {
        glw_seterr(g, "GL warp: OSMesaMakeCurrent failed");
        return SPSW_EGL;
    }
    return 0;
}

static void glw_release(void)
{
    OSMesaMakeCurrent(NULL, NULL, GL_UNSIGNED_BYTE, 0, 0);
}

static const char glw_vs[] =
    "#version 120\n"
    "attribute vec4 pos;\n"
    "attribute vec2 st;\n"
    "varying vec2 tc;\n"
    "void main() { tc = st; gl_Position = pos; }\n";

/* bg is the premultiplied background: out = C + (1 - A) * bg on all four
 * channels is the "over" operator (alpha = A + (1 - A) * bg_a). */
/* The silhouette weight as spsw_warp_cpu's: the minimum of the coverage
 * edges (relative to the texture's first texel) at the fragment's texel
 * position, clamped to [0, 1]; the loop runs to the constant bound. */
static const char glw_fs[] =
    "#version 120\n"
    "uniform sampler2D tex;\n"
    "uniform vec4 bg;\n"
    "uniform vec2 map;\n"
    "uniform vec3 cov[8];\n"
    "uniform int ncov;\n"
    "varying vec2 tc;\n"
    "void main() {\n"
    "  vec4 c = texture2D(tex, tc);\n"
    "  vec3 p = vec3(tc * map - 0.5, 1.0);\n"
    "  float m = 1.0;\n"
    "  for (int i = 0; i < 8; i++) if (i < ncov) m = min(m, dot(cov[i], p));\n"
    "  c *= clamp(m, 0.0, 1.0);\n"
    "  gl_FragColor = c + (1.0 - c.a) * bg;\n"
    "}\n";

static int glw_shader(spsw_glwarp_t *g, GLenum type, const char *src, GLuint *out)
{
    GLuint s = glCreateShader(type);
    GLint ok = 0;
    if (!s) {
        glw_seterr(g, "GL warp: glCreateShader failed");
        return SPSW_EGL;
    }
    glShaderSource(s, 1, &src, NULL);
    glCompileShader(s);
    glGetShaderiv(s, GL_COMPILE_STATUS, &ok);
    if (!ok) {
        char log[160] = "";
        glGetShaderInfoLog(s, sizeof log, NULL, log);
        log[strcspn(log, "\n")] = 0;
        glw_seterr(g, "GL warp: %s shader does not compile: %s",
                   type == GL_VERTEX_SHADER ? "vertex" : "fragment", log);
        glDeleteShader(s);
        return SPSW_EGL;
    }
    *out = s;
    return 0;
}

static int glw_program(spsw_glwarp_t *g)
{
    GLuint vs = 0, fs = 0;
    GLint ok = 0;
    int rc = glw_shader(g, GL_VERTEX_SHADER, glw_vs, &vs);
    if (rc)
        return rc;
    rc = glw_shader(g, GL_FRAGMENT_SHADER, glw_fs, &fs);
    if (rc) {
        glDeleteShader(vs);
        return rc;
    }
    g->prog = glCreateProgram();
    glAttachShader(g->prog, vs);
    glAttachShader(g->prog, fs);
    glBindAttribLocation(g->prog, 0, "pos");
    glBindAttribLocation(g->prog, 1, "st");
    glLinkProgram(g->prog);
    glDeleteShader(vs); /* flagged; freed with the program */
    glDeleteShader(fs);
    glGetProgramiv(g->prog, GL_LINK_STATUS, &ok);
    if (!ok) {
        char log[160] = "";
        glGetProgramInfoLog(g->prog, sizeof log, NULL, log);
        log[strcspn(log, "\n")] = 0;
        glw_seterr(g, "GL warp: shader program does not link: %s", log);
        return SPSW_EGL;
    }
    g->loc_tex = glGetUniformLocation(g->prog, "tex");
    g->loc_bg = glGetUniformLocation(g->prog, "bg");
    g->loc_map = glGetUniformLocation(g->prog, "map");
    g->loc_cov = glGetUniformLocation(g->prog, "cov");
    g->loc_ncov = glGetUniformLocation(g->prog, "ncov");
    glUseProgram(g->prog);
    glUniform1i(g->loc_tex, 0);
    return glw_check(g, "building the shader program");
}

/* Set up the render target for a w x h screen (reallocated on a change). */
static int glw_target(spsw_glwarp_t *g, int w, int h)
{
    if (w > g->max_screen || h > g->max_screen) {
        glw_seterr(g, "GL warp: screen %dx%d exceeds the GL render-target limit %d", w, h,
                   g->max_screen);
        return SPSW_ERANGE;
    }
    if (w == g->fb_w && h == g->fb_h)
        return 0;
    glBindRenderbuffer(GL_RENDERBUFFER, g->rb);
    glRenderbufferStorage(GL_RENDERBUFFER, GL_RGBA8, w, h);
    int rc = glw_check(g, "allocating the render target");
    if (rc) {
        g->fb_w = g->fb_h = 0;
        return rc;
    }
    glBindFramebuffer(GL_FRAMEBUFFER, g->fbo);
    glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, g->rb);
    GLenum st = glCheckFramebufferStatus(GL_FRAMEBUFFER);
    if (st != GL_FRAMEBUFFER_COMPLETE) {
        g->fb_w = g->fb_h = 0;
        glw_seterr(g, "GL warp: %dx%d RGBA8 framebuffer incomplete (status 0x%04x)", w, h,
                   (unsigned)st);
        return SPSW_EGL;
    }
    g->fb_w = w;
    g->fb_h = h;
    return 0;
}

/* Upload a plane as the texture (reallocated when its size changes). */
static int glw_upload(spsw_glwarp_t *g, const spsw_plane_t *p)
{
    if (p->w > g->max_tex || p->h > g->max_tex) {
        glw_seterr(g, "GL warp: base plane %dx%d exceeds the GL texture limit %d", p->w, p->h,
                   g->max_tex);
        return SPSW_ERANGE;
    }
    const float *src = p->rgba;
    GLint row_len = 0;
    if (p->stride % 4 == 0) {
        row_len = (GLint)(p->stride / 4);
        if ((size_t)row_len != p->stride / 4) {
            glw_seterr(g, "GL warp: base plane stride %zu too large", p->stride);
            return SPSW_ERANGE;
        }
    } else {
        /* A row length in pixels cannot express this stride: repack. */
        size_t need = (size_t)p->w * (size_t)p->h * 4 * sizeof(float);
        if (need > g->scratch_bytes) {
            float *n = spsw__alloc(&g->alloc, need);
            if (!n) {
                glw_seterr(g, "GL warp: out of memory repacking a %dx%d base plane", p->w, p->h);
                return SPSW_ENOMEM;
            }
            spsw__free(&g->alloc, g->scratch);
            g->scratch = n;
            g->scratch_bytes = need;
        }
        for (int y = 0; y < p->h; y++)
            memcpy(g->scratch + (size_t)y * 4 * (size_t)p->w, p->rgba + (size_t)y * p->stride,
                   (size_t)p->w * 4 * sizeof(float));
        src = g->scratch;
    }
    glActiveTexture(GL_TEXTURE0);
    glBindTexture(GL_TEXTURE_2D, g->tex);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 4);
    glPixelStorei(GL_UNPACK_ROW_LENGTH, row_len);
    if (p->w != g->tex_w || p->h != g->tex_h) {
        glTexImage2D(GL_TEXTURE_2D, 0, (GLint)g->tex_ifmt, p->w, p->h, 0, GL_RGBA, GL_FLOAT, src);
        g->tex_w = p->w;
        g->tex_h = p->h;
    } else {
        glTexSubImage2D(GL_TEXTURE_2D, 0, 0, 0, p->w, p->h, GL_RGBA, GL_FLOAT, src);
    }
    glPixelStorei(GL_UNPACK_ROW_LENGTH, 0);
    int rc = glw_check(g, "uploading the base-plane texture");
    if (rc)
        g->tex_w = g->tex_h = 0;
    return rc;
}

static int glw_finite_warp(const double m[9])
{
    for (int i = 0; i < 9; i++)
        if (!isfinite(m[i]))
            return 0;
    double det = m[0] * (m[4] * m[8] - m[5] * m[7]) - m[1] * (m[3] * m[8] - m[5] * m[6]) +
                 m[2] * (m[3] * m[7] - m[4] * m[6]);
    return isfinite(det) && det != 0.0;
}

/* The core of a frame: target and texture ready, program bound. */
static int glw_draw(spsw_glwarp_t *g, const double m[9], double sw, double sh,
                    const spsw_plane_t *base, const float bgp[4])
{
    glBindFramebuffer(GL_FRAMEBUFFER, g->fbo);
    glViewport(0, 0, g->fb_w, g->fb_h);
    glDisable(GL_BLEND);
    glDisable(GL_DEPTH_TEST);
    glDisable(GL_CULL_FACE);
    glDisable(GL_SCISSOR_TEST);
    glDisable(GL_DITHER);
    glClearColor(bgp[0], bgp[1], bgp[2], bgp[3]);
    glClear(GL_COLOR_BUFFER_BIT);
    if (base->w <= 0 || base->h <= 0)
        return glw_check(g, "clearing the screen");

    /* The plane's rect grown by one pixel: at local u = -1 or u = w the
     * bilinear weights of every texel are 0, so outside the quad the image
     * is the cleared background, as in the CPU warp. */
    const double lu[4] = { -1.0, (double)base->w, -1.0, (double)base->w };
    const double lv[4] = { -1.0, -1.0, (double)base->h, (double)base->h };
    float vtx[2][4][4], tc[4][2];
    int npos = 0, nneg = 0;
    for (int i = 0; i < 4; i++) {
        double u = base->x + lu[i], v = base->y + lv[i];
        double x = m[0] * u + m[1] * v + m[2];
        double y = m[3] * u + m[4] * v + m[5];
        double w = m[6] * u + m[7] * v + m[8];
        /* screen x -> NDC 2x/sw - 1, and the same for y without the usual
         * flip: screen row r is GL window row r. */
        double cx = 2.0 * x / sw - w, cy = 2.0 * y / sh - w;
        vtx[0][i][0] = (float)cx;
        vtx[0][i][1] = (float)cy;
        vtx[0][i][2] = 0.0f;
        vtx[0][i][3] = (float)w;
        for (int k = 0; k < 4; k++)
            vtx[1][i][k] = -vtx[0][i][k];
        tc[i][0] = (float)((lu[i] + 0.5) / base->w);
        tc[i][1] = (float)((lv[i] + 0.5) / base->h);
        npos += w > 0;
        nneg += w < 0;
    }
    glUniform4f(g->loc_bg, bgp[0], bgp[1], bgp[2], bgp[3]);
    /* the coverage edges relative to the plane's first texel (small
     * numbers in float), and the texture coordinate to texel map */
    GLfloat cov[SPSW_COVERAGE_EDGES][3] = {{0}};
    for (int e = 0; e < g->ncov; e++) {
        cov[e][0] = (GLfloat)g->cov[e][0];
        cov[e][1] = (GLfloat)g->cov[e][1];
        cov[e][2] = (GLfloat)(g->cov[e][2] + g->cov[e][0] * base->x + g->cov[e][1] * base->y);
    }
    glUniform2f(g->loc_map, (GLfloat)base->w, (GLfloat)base->h);
    glUniform3fv(g->loc_cov, SPSW_COVERAGE_EDGES, &cov[0][0]);
    glUniform1i(g->loc_ncov, g->ncov);
    glBindBuffer(GL_ARRAY_BUFFER, 0);
    glEnableVertexAttribArray(0);
    glEnableVertexAttribArray(1);
    glVertexAttribPointer(1, 2, GL_FLOAT, GL_FALSE, 0, tc);
    /* (x, y, w) and (-x, -y, -w) are the same projective point: the copy
     * with negated clip coordinates draws the part of the plane that the
     * warp maps with w < 0 (clipped away in the first copy), so the whole
     * projective map is drawn as spsw_warp_cpu's inverse mapping sees it.
     * With every corner at w > 0 (all ordinary views) only one is drawn. */
    for (int s = 0; s < 2; s++) {
        if ((s == 0 && npos == 0) || (s == 1 && nneg == 0))
            continue;
        glVertexAttribPointer(0, 4, GL_FLOAT, GL_FALSE, 0, vtx[s]);
        glDrawArrays(GL_TRIANGLE_STRIP, 0, 4);
    }
    glDisableVertexAttribArray(0);
    glDisableVertexAttribArray(1);
    return glw_check(g, "drawing the warped quad");
}

static int glw_read(spsw_glwarp_t *g, uint8_t *rgba8, int width, int height, size_t stride)
{
    glBindFramebuffer(GL_READ_FRAMEBUFFER, g->fbo);
    glReadBuffer(GL_COLOR_ATTACHMENT0);
    glPixelStorei(GL_PACK_ALIGNMENT, 1);
    if (stride % 4 == 0 && stride / 4 <= (size_t)0x7fffffff) {
        glPixelStorei(GL_PACK_ROW_LENGTH, (GLint)(stride / 4));
        glReadPixels(0, 0, width, height, GL_RGBA, GL_UNSIGNED_BYTE, rgba8);
    } else {
        glPixelStorei(GL_PACK_ROW_LENGTH, 0);
        for (int y = 0; y < height; y++)
            glReadPixels(0, y, width, 1, GL_RGBA, GL_UNSIGNED_BYTE, rgba8 + (size_t)y * stride);
    }
    glPixelStorei(GL_PACK_ROW_LENGTH, 0);
    return glw_check(g, "reading the screen back");
}

/* The part of `base` that can reach the screen: the bounding box of the
 * inverse-warped screen rectangle, grown by two texels (bilinear support and
 * rounding), clipped to the plane.  Only valid when the screen does not
 * contain the image of the plane's line at infinity (w' of the four screen
 * corners all of one sign); then the screen's preimage is the convex
 * quadrilateral of its corners.  Texels outside it are never sampled by a
 * pixel centre, so uploading the sub-rect gives the same image while a
 * plane much larger than the screen (zoomed-in views) costs only what is
 * seen.  Returns 1 and fills *out when a proper sub-rect applies. */
static int glw_visible(const double m[9], double sw, double sh, const spsw_plane_t *base,
                       spsw_plane_t *out)
{
    double a = m[0], b = m[1], c = m[2], d = m[3], e = m[4], f = m[5], g = m[6], h = m[7],
           i = m[8];
    double inv[9] = { e * i - f * h, c * h - b * i, b * f - c * e,
                      f * g - d * i, a * i - c * g, c * d - a * f,
                      d * h - e * g, b * g - a * h, a * e - b * d }; /* adjugate: scale-free */
    const double cx[4] = { 0, sw, 0, sw }, cy[4] = { 0, 0, sh, sh };
    double umin = INFINITY, umax = -INFINITY, vmin = INFINITY, vmax = -INFINITY;
    int pos = 0, neg = 0;
    for (int k = 0; k < 4; k++) {
        double uh = inv[0] * cx[k] + inv[1] * cy[k] + inv[2];
        double vh = inv[3] * cx[k] + inv[4] * cy[k] + inv[5];
        double wh = inv[6] * cx[k] + inv[7] * cy[k] + inv[8];
        double scale = fabs(inv[6] * cx[k]) + fabs(inv[7] * cy[k]) + fabs(inv[8]);
        if (!(fabs(wh) > 1e-9 * scale))
            return 0; /* a corner near the horizon: keep the whole plane */
        pos += wh > 0;
        neg += wh < 0;
        double u = uh / wh, v = vh / wh;
        umin = u < umin ? u : umin;
        umax = u > umax ? u : umax;
        vmin = v < vmin ? v : vmin;
        vmax = v > vmax ? v : vmax;
    }
    if (pos && neg)
        return 0;
    if (!(umin > -1e15 && umax < 1e15 && vmin > -1e15 && vmax < 1e15))
        return 0;
    double lo_u = floor(umin) - 2, hi_u = floor(umax) + 3; /* half-open */
    double lo_v = floor(vmin) - 2, hi_v = floor(vmax) + 3;
    double px0 = base->x, px1 = (double)base->x + base->w;
    double py0 = base->y, py1 = (double)base->y + base->h;
    lo_u = lo_u > px0 ? lo_u : px0;
    hi_u = hi_u < px1 ? hi_u : px1;
    lo_v = lo_v > py0 ? lo_v : py0;
    hi_v = hi_v < py1 ? hi_v : py1;
    if (lo_u == px0 && hi_u == px1 && lo_v == py0 && hi_v == py1)
        return 0; /* all of it is visible */
    *out = *base;
    if (hi_u <= lo_u || hi_v <= lo_v) {
        out->w = out->h = 0; /* nothing of the plane reaches the screen */
        return 1;
    }
    int ox = (int)lo_u - base->x, oy = (int)lo_v - base->y;
    out->x = (int)lo_u;
    out->y = (int)lo_v;
    out->w = (int)(hi_u - lo_u);
    out->h = (int)(hi_v - lo_v);
    out->rgba = base->rgba + (size_t)oy * base->stride + 4 * (size_t)ox;
    return 1;
}

/* m maps the base plane to a screen of sw x sh pixels; the output image of
 * width x height covers that screen (scaled when the sizes differ). */
static int glw_frame(spsw_glwarp_t *g, const double m[9], double sw, double sh,
                     const spsw_plane_t *base, const float bg[4], uint8_t *rgba8, int width,
                     int height, size_t stride)
{
    /* premultiplied as spsw_warp_cpu does it (no clamping before the final
     * one, which the RGBA8 target does) */
    float bgp[4] = { 0, 0, 0, 0 };
    if (bg) {
        for (int c = 0; c < 3; c++)
            bgp[c] = bg[c] * bg[3];
        bgp[3] = bg[3];
    }
    spsw_plane_t vis;
    if (base->w > 0 && base->h > 0 && glw_visible(m, sw, sh, base, &vis))
        base = &vis;
    int rc = glw_make_current(g);
    if (rc)
        return rc;
    rc = glw_target(g, width, height);
    if (!rc && base->w > 0 && base->h > 0)
        rc = glw_upload(g, base);
    if (!rc) {
        glUseProgram(g->prog);
        rc = glw_draw(g, m, sw, sh, base, bgp);
    }
    if (!rc)
        rc = glw_read(g, rgba8, width, height, stride);
    glw_release();
    return rc;
}

int spsw_glwarp_warp(void *user, const spsw_factor_t *f, const spsw_plane_t *base,
                     const float bg[4], uint8_t *rgba8, int width, int height, size_t stride)
{
    spsw_glwarp_t *g = user;
    if (!g)
        return SPSW_EINVAL;
    g->err[0] = 0;
    if (!f || !base || !rgba8 || width < 1 || height < 1 || stride / 4 < (size_t)width) {
        glw_seterr(g, "GL warp: invalid argument (NULL pointer, size < 1 or stride < 4*width)");
        return SPSW_EINVAL;
    }
    if (base->w < 0 || base->h < 0 ||
        (base->w > 0 && base->h > 0 && (!base->rgba || base->stride < 4 * (size_t)base->w))) {
        glw_seterr(g, "GL warp: invalid base plane (%dx%d, stride %zu%s)", base->w, base->h,
                   base->stride, base->rgba ? "" : ", no pixels");
        return SPSW_EINVAL;
    }
    if (!glw_finite_warp(f->warp)) {
        glw_seterr(g, "GL warp: warp matrix is singular or not finite");
        return SPSW_EINVAL;
    }
    /* f->warp maps to the camera's screen; like spsw_warp_cpu, an output of
     * another size shows that screen scaled. */
    double sw = f->camera.width > 0 ? f->camera.width : width;
    double sh = f->camera.height > 0 ? f->camera.height : height;
    g->ncov = spsw_factor_coverage(f, g->cov); /* nothing beyond the silhouette, as spsw_warp_cpu */
    return glw_frame(g, f->warp, sw, sh, base, bg, rgba8, width, height, stride);
}

/* Start-up self-test on a 2x2 screen: a 1x2 texture (opaque red over a
 * half-transparent premultiplied blue) placed so that screen column 0 hits
 * the texel centres and column 1 lies on the transparent border; opaque
 * green background.  Checks the texture format, sampling, the border, the
 * "over" of the shader, the 8-bit rounding and the row order. */
static int glw_selftest(spsw_glwarp_t *g)
{
    float texels[8] = { 1, 0, 0, 1, 0, 0, 0.5f, 0.5f };
    spsw_plane_t p = { 0, 0, 1, 2, 4, texels };
    g->ncov = 0; /* a bare warp: no silhouette */
    const double m[9] = { 1, 0, 0.5, 0, 1, 0.5, 0, 0, 1 };
    const float bg[4] = { 0, 1, 0, 1 };
    const uint8_t want[16] = { 255, 0, 0, 255, 0, 255, 0, 255, 0, 128, 128, 255, 0, 255, 0, 255 };
    uint8_t got[16];
    memset(got, 0x5a, sizeof got);
    int rc = glw_frame(g, m, 2, 2, &p, bg, got, 2, 2, 8);
    if (rc)
        return rc;
    for (int i = 0; i < 16; i++) {
        if (abs((int)got[i] - (int)want[i]) > 1) {
            glw_seterr(g,
                       "GL warp: self-test with %s textures gave wrong pixels (byte %d: %d, "
                       "expected %d)",
                       g->tex_name, i, got[i], want[i]);
            return SPSW_EGL;
        }
    }
    return 0;
}

static int glw_has_ext(const char *ext)
{
    GLint n = 0;
    glGetIntegerv(GL_NUM_EXTENSIONS, &n);
    for (GLint i = 0; i < n; i++) {
        const char *e = (const char *)glGetStringi(GL_EXTENSIONS, (GLuint)i);
        if (e && !strcmp(e, ext))
            return 1;
    }
    glGetError(); /* GL_NUM_EXTENSIONS is GL 3.0; ignore on older */
    const char *all = (const char *)glGetString(GL_EXTENSIONS);
    if (!all)
        return 0;
    size_t len = strlen(ext);
    for (const char *s = strstr(all, ext); s; s = strstr(s + 1, ext))
        if ((s == all || s[-1] == ' ') && (s[len] == ' ' || s[len] == 0))
            return 1;
    return 0;
}

/* Program, texture and framebuffer objects of a fresh, current context. */
static int glw_objects(spsw_glwarp_t *g)
{
    int rc = glw_program(g);
    if (rc)
        return rc;
    glGenTextures(1, &g->tex);
    glGenFramebuffers(1, &g->fbo);
    glGenRenderbuffers(1, &g->rb);
    glActiveTexture(GL_TEXTURE0);
    glBindTexture(GL_TEXTURE_2D, g->tex);
    const float border[4] = { 0, 0, 0, 0 };
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_BORDER);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_BORDER);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAX_LEVEL, 0);
    glTexParameterfv(GL_TEXTURE_2D, GL_TEXTURE_BORDER_COLOR, border);
    return glw_check(g, "creating the texture and framebuffer objects");

}

static int glw_init(spsw_glwarp_t *g)
{
    const char *why = glw_load();
    if (why) {
        glw_seterr(g, "GL warp: %s", why);
        return SPSW_ENOGL;
    }
    static const int attribs[] = {
        OSMESA_FORMAT, OSMESA_RGBA, OSMESA_DEPTH_BITS, 0, OSMESA_STENCIL_BITS, 0,
        OSMESA_ACCUM_BITS, 0, OSMESA_PROFILE, OSMESA_COMPAT_PROFILE,
        OSMESA_CONTEXT_MAJOR_VERSION, 2, OSMESA_CONTEXT_MINOR_VERSION, 1, 0
    };
    g->ctx = OSMesaCreateContextAttribs(attribs, NULL);
    if (!g->ctx)
        g->ctx = OSMesaCreateContextExt(OSMESA_RGBA, 0, 0, 0, NULL);
    if (!g->ctx) {
        glw_seterr(g, "GL warp: OSMesa could not create a GL 2.1 context (no usable software "
                      "GL driver)");
        return SPSW_ENOGL;
    }
    if (!OSMesaMakeCurrent(g->ctx, g->dummy, GL_UNSIGNED_BYTE, 1, 1)) {
        glw_seterr(g, "GL warp: OSMesaMakeCurrent failed on a new context");
        return SPSW_ENOGL;
    }
    const char *ver = (const char *)glGetString(GL_VERSION);
    const char *ren = (const char *)glGetString(GL_RENDERER);
    snprintf(g->version, sizeof g->version, "%s", ver ? ver : "?");
    snprintf(g->renderer, sizeof g->renderer, "%s", ren ? ren : "?");
    int major = 0, minor = 0;
    if (!ver || sscanf(ver, "%d.%d", &major, &minor) != 2 || major < 2) {
        glw_seterr(g, "GL warp: OSMesa gives GL %s (%s); shaders need GL 2.0", g->version,
                   g->renderer);
        return SPSW_ENOGL;
    }
    if (major < 3 && !glw_has_ext("GL_ARB_framebuffer_object")) {
        glw_seterr(g, "GL warp: GL %s (%s) lacks framebuffer objects", g->version, g->renderer);
        return SPSW_ENOGL;
    }
    int have_float = major >= 3 || glw_has_ext("GL_ARB_texture_float");
    GLint mt = 0, mr = 0, vp[2] = { 0, 0 };
    glGetIntegerv(GL_MAX_TEXTURE_SIZE, &mt);
    glGetIntegerv(GL_MAX_RENDERBUFFER_SIZE, &mr);
    glGetIntegerv(GL_MAX_VIEWPORT_DIMS, vp);
    g->max_tex = mt;
    g->max_screen = mr;
    if (vp[0] < g->max_screen)
        g->max_screen = vp[0];
    if (vp[1] < g->max_screen)
        g->max_screen = vp[1];
    int rc = glw_check(g, "querying the context");
    if (!rc)
        rc = glw_objects(g);
    glw_release();
    if (rc)
        return rc;
    /* Texture format: float if the GL has it, else 16-bit normalised
     * (premultiplied values lie in [0,1]); the self-test decides. */
    static const struct { GLenum ifmt; const char *name; int needs_float; } fmts[] = {
        { GL_RGBA32F, "GL_RGBA32F", 1 },
        { GL_RGBA16, "GL_RGBA16", 0 },
    };
    char first_err[GLW_ERRLEN] = "";
    rc = SPSW_ENOGL;
    for (size_t i = 0; i < sizeof fmts / sizeof fmts[0]; i++) {
        if (fmts[i].needs_float && !have_float)
            continue;
        g->tex_ifmt = fmts[i].ifmt;
        g->tex_name = fmts[i].name;
        g->tex_w = g->tex_h = 0;
        rc = glw_selftest(g);
        if (rc == 0)
            return 0;
        if (!first_err[0])
            memcpy(first_err, g->err, sizeof first_err);
    }
    if (first_err[0])
        memcpy(g->err, first_err, sizeof g->err);
    else
        glw_seterr(g, "GL warp: no usable texture format");
    return rc;
}

int spsw_glwarp_create(spsw_glwarp_t **out, const spsw_glwarp_opts_t *opts, char *err,
                       size_t errlen)
{
    return spsw_glwarp_create_alloc(out, opts, NULL, err, errlen);
}

int spsw_glwarp_create_alloc(spsw_glwarp_t **out, const spsw_glwarp_opts_t *opts,
                             const spsw_allocator_t *alloc, char *err, size_t errlen)
{
    if (err && errlen)
        err[0] = 0;
    if (!out) {
        if (err && errlen)
            snprintf(err, errlen, "GL warp: out is NULL");
        return SPSW_EINVAL;
    }
    *out = NULL;
    spsw_glwarp_opts_t o = { 0, { 0, 0, 0, 0 } };
    if (opts)
        o = *opts;
    for (int i = 0; i < 4; i++) {
        if (o.reserved[i]) {
            if (err && errlen)
                snprintf(err, errlen, "GL warp: opts.reserved[%d] must be 0", i);
            return SPSW_EINVAL;
        }
    }
    if (o.threads > 1024) {
        if (err && errlen)
            snprintf(err, errlen, "GL warp: %d rasteriser threads is too many", o.threads);
        return SPSW_EINVAL;
    }
    spsw_glwarp_t *g = spsw__calloc(alloc, 1, sizeof *g);
    if (!g) {
        if (err && errlen)
            snprintf(err, errlen, "GL warp: out of memory");
        return SPSW_ENOMEM;
    }
    spsw__alloc_copy(&g->alloc, alloc);
    if (o.threads != 0) {
        /* llvmpipe reads its thread count only from the environment, when
         * the process's first OSMesa context creates the driver screen.  The
         * library never changes the environment (setenv races with getenv
         * in the caller's other threads): it checks that the caller did. */
        const int want = o.threads < 0 ? 0 : o.threads;
        const char *env = getenv("LP_NUM_THREADS");
        char *end = NULL;
        long have = env ? strtol(env, &end, 10) : -1;
        if (!env || end == env || *end != '\0' || have != want) {
            if (err && errlen)
                snprintf(err, errlen,
                         "GL warp: opts.threads = %d needs LP_NUM_THREADS=%d in the environment before the "
                         "process's first GL context (it is %s%s%s; the library does not change the "
                         "environment)", o.threads, want, env ? "\"" : "unset", env ? env : "", env ? "\"" : "");
            spsw_glwarp_destroy(g);
            return SPSW_EINVAL;
        }
    }
    int rc = glw_init(g);
    if (rc) {
        if (err && errlen)
            snprintf(err, errlen, "%s", g->err);
        spsw_glwarp_destroy(g);
        return rc;
    }
    g->err[0] = 0;
    *out = g;
    return 0;
}

void spsw_glwarp_destroy(spsw_glwarp_t *g)
{
    if (!g)
        return;
    if (g->ctx) {
        if (OSMesaMakeCurrent(g->ctx, g->dummy, GL_UNSIGNED_BYTE, 1, 1)) {
            if (g->prog)
                glDeleteProgram(g->prog);
            if (g->tex)
                glDeleteTextures(1, &g->tex);
            if (g->rb)
                glDeleteRenderbuffers(1, &g->rb);
            if (g->fbo)
                glDeleteFramebuffers(1, &g->fbo);
            glFinish();
            OSMesaMakeCurrent(NULL, NULL, GL_UNSIGNED_BYTE, 0, 0); /* release */
        }
        OSMesaDestroyContext(g->ctx);
    }
    spsw_allocator_t a = g->alloc;
    spsw__free(&a, g->scratch);
    spsw__free(&a, g);
}

const char *spsw_glwarp_errmsg(const spsw_glwarp_t *g)
{
    return g ? g->err : "GL warp: no GL warp object";
}

int spsw_glwarp_get_info(const spsw_glwarp_t *g, spsw_glwarp_info_t *out)
{
    if (!g || !out)
        return SPSW_EINVAL;
    out->renderer = g->renderer;
    out->version = g->version;
    out->texture_format = g->tex_name;
    out->max_texture_size = g->max_tex;
    out->max_screen_size = g->max_screen;
    return 0;
}
