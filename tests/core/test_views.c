/* Named views and fitting (lib/core/views.c).  The orientation is proved on
 * images: a volume whose axes are permuted and flipped against RAS+ holds a
 * marker blob in its left-anterior-superior corner, and each named view must
 * show the marker in the screen quadrant that the view's convention (worked
 * out by hand below, not by the library) puts it in.  Then the axis names,
 * the frames' algebra, the errors, the visible box and the fit. */
#include "testutil.h"

#define NX 32
#define NY 24
#define NZ 20
#define S 64

/* array x points Posterior, y Inferior, z Left: an orientation in which no
 * array axis is its RAS axis and all three are reversed, left-handed (the
 * array is the mirror image of the anatomy, as in LAS-stored files) */
static const double AXES[3][3] = {{0, -1, 0}, {0, 0, -1}, {-1, 0, 0}};
/* x Superior, y Right, z Anterior: a right-handed permutation */
static const double AXES_RH[3][3] = {{0, 0, 1}, {1, 0, 0}, {0, 1, 0}};

static double view_det(const spsw_camera_t *c)
{
    const double *V = c->view;
    return V[0] * (V[5] * V[10] - V[6] * V[9]) - V[1] * (V[4] * V[10] - V[6] * V[8]) +
           V[2] * (V[4] * V[9] - V[5] * V[8]);
}

static uint8_t data[NX * NY * NZ];

/* A volume of zeros with a 5-voxel blob of 255 around (cx, cy, cz). */
static spsw_volume_t *marker_volume(int cx, int cy, int cz)
{
    memset(data, 0, sizeof data);
    for (int z = cz - 2; z <= cz + 2; z++)
        for (int y = cy - 2; y <= cy + 2; y++)
            for (int x = cx - 2; x <= cx + 2; x++) data[((size_t)z * NY + y) * NX + x] = 255;
    spsw_volume_desc_t d = {.dtype = SPSW_U8, .dims = {NX, NY, NZ}, .data = data, .spacing = {1, 1.25, 1.5}};
    spsw_volume_t *v = NULL;
    assert_int_equal(spsw_volume_create(&v, &d, NULL), 0);
    return v;
}

static spsw_tf_t *marker_tf(void)
{
    spsw_tf_t *tf = NULL;
    assert_int_equal(spsw_tf_create(&tf, 256, 0, 255, NULL), 0);
    const spsw_tf_point_t pts[] = {{0, 0, 0, 0, 0}, {100, 0, 0, 0, 0}, {200, 1, 1, 1, 1}, {255, 1, 1, 1, 1}};
    assert_int_equal(spsw_tf_set_points(tf, pts, 4), 0);
    return tf;
}

typedef struct shot {
    int n;             /* pixels not background */
    double cx, cy;     /* their centroid, pixels (row 0 at the top) */
    int x0, y0, x1, y1;/* their bounding box, inclusive */
} shot_t;

static shot_t render(const spsw_volume_t *v, const spsw_tf_t *tf, const spsw_camera_t *cam)
{
    spsw_renderer_t *r = NULL;
    assert_int_equal(spsw_renderer_create(&r, NULL), 0);
    spsw_renderer_set_tf(r, tf);
    spsw_render_opts_t o;
    spsw_render_opts_default(&o);
    const int w = cam->width, h = cam->height;
    uint8_t *px = calloc((size_t)w * h, 4);
    assert_non_null(px);
    assert_int_equal(spsw_render_image(r, v, cam, &o, px, (size_t)w * 4, NULL), 0);
    shot_t s = {0, 0, 0, w, h, -1, -1};
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            const uint8_t *p = px + ((size_t)y * w + x) * 4;
            if (p[0] + p[1] + p[2] < 30) continue;
            s.n++;
            s.cx += x + 0.5;
            s.cy += y + 0.5;
            if (x < s.x0) s.x0 = x;
            if (y < s.y0) s.y0 = y;
            if (x > s.x1) s.x1 = x;
            if (y > s.y1) s.y1 = y;
        }
    if (s.n) {
        s.cx /= s.n;
        s.cy /= s.n;
    }
    free(px);
    spsw_renderer_destroy(r);
    return s;
}

/* Expected quadrants: +1 = right / top, -1 = left / bottom. */
typedef struct expect {
    const char *name;
    int right, top;
} expect_t;

/* The marker is at the patient's Left, Anterior, Superior.  For each view
 * the screen's right is (view direction) x (up):
 *   anterior  looks -A, up S, right = L  -> marker right, top
 *   posterior looks +A, up S, right = R  -> left, top
 *   left      looks +R, up S, right = P  -> (A) left, top
 *   right     looks -R, up S, right = A  -> right, top
 *   superior  looks -S, up A, right = R  -> (L) left, (A) top
 *   inferior  looks +S, up A, right = L  -> right, top  (the radiological view from the feet) */
static const expect_t ANAT[] = {{"anterior", 1, 1}, {"posterior", -1, 1}, {"left", -1, 1},
                                {"right", 1, 1},    {"superior", -1, 1}, {"inferior", 1, 1}};

/* The marker at the volume's +x, +y, +z corner, identity frame:
 *   +x looks -x, up z, right = +y -> right, top;  -x: right = -y -> left
 *   +y looks -y, up z, right = -x -> left;        -y: right = +x -> right
 *   +z looks -z, up y, right = +x -> right, top;  -z: right = -x -> left, top */
static const expect_t AXIS[] = {{"+x", 1, 1}, {"-x", -1, 1}, {"+y", -1, 1},
                                {"-y", 1, 1}, {"+z", 1, 1},  {"-z", -1, 1}};

static void check_quadrant(const shot_t *s, const expect_t *e, const char *what)
{
    if (s->n == 0) fail_msg("%s %s: the marker is not in the image", what, e->name);
    const double dx = s->cx - S / 2.0, dy = S / 2.0 - s->cy;
    if (!(dx * e->right > 3 && dy * e->top > 3))
        fail_msg("%s view %s: marker centroid at (%.1f, %.1f) of %dx%d, expected %s %s", what, e->name, s->cx,
                 s->cy, S, S, e->top > 0 ? "top" : "bottom", e->right > 0 ? "right" : "left");
}

static void test_anatomical_views_put_the_marker_where_the_convention_says(void **st)
{
    (void)st;
    /* LAS corner in array indices: Left = high z, Anterior = low x (x is P),
     * Superior = low y (y is I) */
    spsw_volume_t *v = marker_volume(4, 4, NZ - 5);
    spsw_tf_t *tf = marker_tf();
    spsw_volume_desc_t d;
    spsw_volume_get_desc(v, &d);
    for (size_t k = 0; k < sizeof ANAT / sizeof ANAT[0]; k++)
        for (int persp = 0; persp < 2; persp++) {
            spsw_camera_t cam;
            assert_int_equal(spsw_camera_view(&cam, ANAT[k].name, AXES, d.domain, d.spacing, 0, persp ? 30 : 0, S, S), 0);
            shot_t s = render(v, tf, &cam);
            check_quadrant(&s, &ANAT[k], persp ? "perspective" : "parallel");
        }
    spsw_volume_destroy(v);
    /* the right-handed orientation: LAS is low y (R), high z (A), high x (S) */
    v = marker_volume(NX - 5, 4, NZ - 5);
    for (size_t k = 0; k < sizeof ANAT / sizeof ANAT[0]; k++) {
        spsw_camera_t cam;
        assert_int_equal(spsw_camera_view(&cam, ANAT[k].name, AXES_RH, d.domain, d.spacing, 0, 0, S, S), 0);
        assert_true(view_det(&cam) > 0.999); /* no mirror */
        shot_t s = render(v, tf, &cam);
        check_quadrant(&s, &ANAT[k], "right-handed");
    }
    /* the left-handed one mirrors */
    spsw_camera_t m;
    assert_int_equal(spsw_camera_view(&m, "left", AXES, d.domain, d.spacing, 0, 0, S, S), 0);
    assert_true(view_det(&m) < -0.999);
    /* upper case names, and a view without the orientation differs */
    spsw_camera_t a, b;
    assert_int_equal(spsw_camera_view(&a, "ANTERIOR", AXES, d.domain, d.spacing, 0, 0, S, S), 0);
    assert_int_equal(spsw_camera_view(&b, "anterior", NULL, d.domain, d.spacing, 0, 0, S, S), 0);
    assert_true(memcmp(a.view, b.view, sizeof a.view) != 0);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

static void test_axis_views(void **st)
{
    (void)st;
    spsw_volume_t *v = marker_volume(NX - 5, NY - 5, NZ - 5);
    spsw_tf_t *tf = marker_tf();
    spsw_volume_desc_t d;
    spsw_volume_get_desc(v, &d);
    for (size_t k = 0; k < sizeof AXIS / sizeof AXIS[0]; k++) {
        spsw_camera_t cam, same;
        /* the axis names ignore the orientation */
        assert_int_equal(spsw_camera_view(&cam, AXIS[k].name, AXES, d.domain, d.spacing, 0, 0, S, S), 0);
        assert_int_equal(spsw_camera_view(&same, AXIS[k].name, NULL, d.domain, d.spacing, 0, 0, S, S), 0);
        assert_memory_equal(cam.view, same.view, sizeof cam.view);
        shot_t s = render(v, tf, &cam);
        check_quadrant(&s, &AXIS[k], "axis");
    }
    /* "x" is "+x"; with the identity, "anterior" is "+y" and "superior" "+z" */
    double e1[3], u1[3], e2[3], u2[3], r[3];
    assert_int_equal(spsw_view_frame("x", NULL, e1, u1, r), 0);
    assert_int_equal(spsw_view_frame("+X", NULL, e2, u2, r), 0);
    assert_memory_equal(e1, e2, sizeof e1);
    assert_int_equal(spsw_view_frame("anterior", NULL, e1, u1, r), 0);
    assert_int_equal(spsw_view_frame("+y", NULL, e2, u2, r), 0);
    assert_memory_equal(e1, e2, sizeof e1);
    assert_memory_equal(u1, u2, sizeof u1);
    assert_int_equal(spsw_view_frame("superior", NULL, e1, u1, r), 0);
    assert_int_equal(spsw_view_frame("+z", NULL, e2, u2, r), 0);
    assert_memory_equal(e1, e2, sizeof e1);
    assert_memory_equal(u1, u2, sizeof u1);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

static void test_frames_of_oblique_axes(void **st)
{
    (void)st;
    /* a rotation by 30 degrees about S: x -> (c, s, 0), y -> (-s, c, 0) */
    const double c = cos(M_PI / 6), s = sin(M_PI / 6);
    const double rot[3][3] = {{c, s, 0}, {-s, c, 0}, {0, 0, 1}};
    double e[3], u[3], r[3];
    assert_int_equal(spsw_view_frame("anterior", rot, e, u, r), 0);
    /* the eye is at A = (0, 1, 0) in RAS: in the volume frame (s, c, 0) */
    assert_float_equal(e[0], s, 1e-12);
    assert_float_equal(e[1], c, 1e-12);
    assert_float_equal(e[2], 0, 1e-12);
    assert_float_equal(u[2], 1, 1e-12);
    /* sheared axes: up is made perpendicular to the view */
    const double shear[3][3] = {{1, 0, 0}, {0, 1, 0}, {0.3, 0, 0.9539392014169456}};
    assert_int_equal(spsw_view_frame("left", shear, e, u, r), 0);
    assert_float_equal(e[0] * u[0] + e[1] * u[1] + e[2] * u[2], 0, 1e-12);
    assert_float_equal(sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]), 1, 1e-12);
}

static void assert_view_near(const spsw_camera_t *a, const spsw_camera_t *b)
{
    for (int i = 0; i < 16; i++)
        if (fabs(a->view[i] - b->view[i]) > 1e-9) fail_msg("view[%d]: %.17g vs %.17g", i, a->view[i], b->view[i]);
    assert_float_equal(a->ortho_height, b->ortho_height, 1e-12);
}

/* --up superior: the orbit in the patient's frame passes through the named
 * side views, for both handednesses; with the identity it is the plain
 * orbit turned by 180 degrees (azimuth 0 looks from -y there, from +y =
 * anterior here). */
static void test_orbit_superior(void **st)
{
    (void)st;
    const int dom[3] = {NX, NY, NZ};
    const double sp[3] = {1, 1.25, 1.5};
    const struct { double az; const char *name; } ring[] = {{0, "anterior"}, {90, "left"}, {180, "posterior"},
                                                          {270, "right"}, {-90, "right"}};
    const double (*orients[3])[3] = {AXES, AXES_RH, NULL};
    for (int o = 0; o < 3; o++)
        for (size_t k = 0; k < sizeof ring / sizeof ring[0]; k++) {
            spsw_camera_t a, b;
            assert_int_equal(spsw_camera_orbit_superior(&a, orients[o], dom, sp, ring[k].az, 0, 0, 0, S, S), 0);
            assert_int_equal(spsw_camera_view(&b, ring[k].name, orients[o], dom, sp, 0, 0, S, S), 0);
            assert_view_near(&a, &b);
        }
    for (double az = -170; az < 360; az += 37.5)
        for (double el = -60; el <= 80; el += 35) {
            spsw_camera_t a, b;
            assert_int_equal(spsw_camera_orbit_superior(&a, NULL, dom, sp, az, el, 0, 25, S, 2 * S), 0);
            assert_int_equal(spsw_camera_orbit(&b, dom, sp, az + 180, el, 0, 25, S, 2 * S), 0);
            assert_view_near(&a, &b);
        }
    /* the marker (LAS) seen at azimuth 45: between anterior (right, top) and
     * left (left, top): top, near the middle; renders like any camera */
    spsw_volume_t *v = marker_volume(4, 4, NZ - 5);
    spsw_tf_t *tf = marker_tf();
    spsw_camera_t c;
    assert_int_equal(spsw_camera_orbit_superior(&c, AXES, dom, sp, 45, 10, 0, 0, S, S), 0);
    shot_t s = render(v, tf, &c);
    assert_true(s.n > 0 && S / 2.0 - s.cy > 3);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
    spsw_camera_t e;
    assert_int_equal(spsw_camera_orbit_superior(&e, AXES, dom, sp, NAN, 0, 0, 0, S, S), SPSW_EINVAL);
    const double flat[3][3] = {{1, 0, 0}, {1, 0, 0}, {0, 0, 1}};
    assert_int_equal(spsw_camera_orbit_superior(&e, flat, dom, sp, 0, 0, 0, 0, S, S), SPSW_EINVAL);
    assert_int_equal(spsw_camera_orbit_superior(NULL, AXES, dom, sp, 0, 0, 0, 0, S, S), SPSW_EINVAL);
}

/* Screen position (pixels, x right, y down) of world point w; 0 when it is
 * behind a perspective eye. */
static int project(const spsw_camera_t *c, const double w[3], double *sx, double *sy)
{
    const double *V = c->view;
    double e[3];
    for (int r = 0; r < 3; r++) e[r] = V[4 * r] * w[0] + V[4 * r + 1] * w[1] + V[4 * r + 2] * w[2] + V[4 * r + 3];
    double hx, hy;
    if (c->projection == SPSW_PARALLEL) {
        hy = 0.5 * c->ortho_height;
        hx = hy * c->width / c->height;
        *sx = (e[0] / hx + 1) * 0.5 * c->width;
        *sy = (1 - e[1] / hy) * 0.5 * c->height;
        return 1;
    }
    if (!(e[2] < 0)) return 0;
    const double t = tan(0.5 * c->fov_deg * M_PI / 180.0);
    hy = t * -e[2];
    hx = hy * c->width / c->height;
    *sx = (e[0] / hx + 1) * 0.5 * c->width;
    *sy = (1 - e[1] / hy) * 0.5 * c->height;
    return 1;
}

static int rnd(unsigned *s, int n)
{
    *s = *s * 1103515245u + 12345u;
    return (int)((*s >> 8) % (unsigned)n);
}

/* The fit's geometry for random boxes, views and screens: every corner of
 * the framed region is on the screen, the region fills the screen up to
 * the margin along its tighter side, and the camera factors. */
static void test_fit_geometry_random(void **st)
{
    (void)st;
    unsigned seed = 99;
#define RND(n) rnd(&seed, n)
    const char *const *names = spsw_view_names();
    for (int it = 0; it < 400; it++) {
        int dom[3];
        double sp[3];
        for (int d = 0; d < 3; d++) {
            dom[d] = 2 + RND(90);
            sp[d] = 0.5 + RND(100) / 50.0;
        }
        spsw_box_t b;
        for (int d = 0; d < 3; d++) {
            b.lo[d] = RND(dom[d]);
            b.hi[d] = b.lo[d] + 1 + RND(dom[d] - b.lo[d]);
        }
        const int w = 16 + RND(300), h = 16 + RND(300);
        const double fov = RND(2) ? 10 + RND(60) : 0;
        spsw_camera_t c;
        if (it % 3 == 0)
            assert_int_equal(spsw_camera_orbit(&c, dom, sp, RND(360), RND(170) - 85, 0, fov, w, h), 0);
        else
            assert_int_equal(spsw_camera_view(&c, names[RND(12)], AXES, dom, sp, 0, fov, w, h), 0);
        const double margin = RND(3) * 0.05;
        int rc = spsw_camera_fit_box(&c, dom, sp, &b, margin);
        assert_int_equal(rc, 0);
        spsw_factor_t f;
        assert_int_equal(spsw_factor_compute(&f, &c, dom, sp), 0);
        double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
        for (int k = 0; k < 8; k++) {
            double wp[3];
            for (int d = 0; d < 3; d++) {
                double a = fmax(b.lo[d] - 2.0, -1.0), z = fmin(b.hi[d] + 1.0, (double)dom[d]);
                wp[d] = sp[d] * (((k >> d) & 1 ? z : a) - 0.5 * (dom[d] - 1));
            }
            double sx = 0, sy = 0;
            assert_true(project(&c, wp, &sx, &sy));
            x0 = fmin(x0, sx); x1 = fmax(x1, sx); y0 = fmin(y0, sy); y1 = fmax(y1, sy);
        }
        const double tol = 1e-6 * (w + h);
        if (!(x0 >= -tol && y0 >= -tol && x1 <= w + tol && y1 <= h + tol))
            fail_msg("it %d: framed region x %.3f..%.3f y %.3f..%.3f outside %dx%d", it, x0, x1, y0, y1, w, h);
        /* tight: the larger relative extent fills the screen up to the margin */
        const double fill = fmax((x1 - x0) / w, (y1 - y0) / h) * (1 + margin);
        if (!(fill > 1 - 1e-6 && fill < 1 + 1e-6))
            fail_msg("it %d (%s): the framed region fills %.4f of the screen", it, fov > 0 ? "persp" : "par", fill);
    }
#undef RND
}

static void test_view_errors(void **st)
{
    (void)st;
    double e[3], u[3], r[3];
    const int dom[3] = {8, 8, 8};
    spsw_camera_t cam;
    assert_int_equal(spsw_view_frame("front", NULL, e, u, r), SPSW_EINVAL);
    assert_int_equal(spsw_view_frame(NULL, NULL, e, u, r), SPSW_EINVAL);
    assert_int_equal(spsw_view_frame("", NULL, e, u, r), SPSW_EINVAL);
    assert_int_equal(spsw_view_frame("anterior-and-more-than-sixteen", NULL, e, u, r), SPSW_EINVAL);
    assert_int_equal(spsw_view_frame("left", NULL, NULL, u, r), SPSW_EINVAL);
    const double flat[3][3] = {{1, 0, 0}, {1, 0, 0}, {0, 0, 1}};
    assert_int_equal(spsw_view_frame("left", flat, e, u, r), SPSW_EINVAL);
    const double bad[3][3] = {{NAN, 0, 0}, {0, 1, 0}, {0, 0, 1}};
    assert_int_equal(spsw_view_frame("left", bad, e, u, r), SPSW_EINVAL);
    assert_int_equal(spsw_camera_view(&cam, "nope", NULL, dom, NULL, 0, 0, S, S), SPSW_EINVAL);
    assert_int_equal(spsw_camera_view(NULL, "left", NULL, dom, NULL, 0, 0, S, S), SPSW_EINVAL);
    const int thin[3] = {8, 1, 8};
    assert_int_equal(spsw_camera_view(&cam, "left", NULL, thin, NULL, 0, 0, S, S), SPSW_EINVAL);
    assert_int_equal(spsw_camera_view(&cam, "left", NULL, dom, NULL, 0, 175, S, S), SPSW_EINVAL);
    assert_int_equal(spsw_camera_view(&cam, "left", NULL, dom, NULL, 0, 0, 0, S), SPSW_EINVAL);
    assert_int_equal(spsw_view_is_anatomical("Superior"), 1);
    assert_int_equal(spsw_view_is_anatomical("-z"), 0);
    assert_int_equal(spsw_view_is_anatomical("up"), -1);
    /* the list: 12 names, each accepted */
    const char *const *names = spsw_view_names();
    int n = 0;
    for (; names[n]; n++) assert_int_equal(spsw_view_frame(names[n], NULL, e, u, r), 0);
    assert_int_equal(n, 12);
}

static void test_visible_box(void **st)
{
    (void)st;
    spsw_volume_t *v = marker_volume(10, 7, 12);
    spsw_tf_t *tf = marker_tf();
    spsw_box_t b;
    assert_int_equal(spsw_volume_visible_box(v, tf, &b), 0);
    const int lo[3] = {8, 5, 10}, hi[3] = {13, 10, 15};
    assert_memory_equal(b.lo, lo, sizeof lo);
    assert_memory_equal(b.hi, hi, sizeof hi);
    /* below the opacity threshold: nothing visible */
    memset(data, 0, sizeof data);
    data[((size_t)3 * NY + 2) * NX + 30] = 90; /* opacity 0 at 90 */
    assert_int_equal(spsw_volume_visible_box(v, tf, &b), SPSW_ERANGE);
    assert_int_equal(b.hi[0], NX);
    data[((size_t)3 * NY + 2) * NX + 30] = 101; /* just above 100: visible */
    assert_int_equal(spsw_volume_visible_box(v, tf, &b), 0);
    assert_int_equal(b.lo[0], 30);
    assert_int_equal(b.hi[0], 31);
    assert_int_equal(b.lo[1], 2);
    assert_int_equal(b.lo[2], 3);
    assert_int_equal(spsw_volume_visible_box(NULL, tf, &b), SPSW_EINVAL);
    assert_int_equal(spsw_volume_visible_box(v, NULL, &b), SPSW_EINVAL);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);

    /* f32 with NaN and inf: never visible; a strided block with an offset */
    float f[6 * 5 * 4];
    for (int i = 0; i < 6 * 5 * 4; i++) f[i] = (i % 3) ? NAN : INFINITY;
    f[(2 * 5 + 3) * 6 + 1] = 250.0f;
    spsw_volume_desc_t d = {.dtype = SPSW_F32, .dims = {6, 5, 4}, .data = f, .offset = {10, 20, 30},
                            .domain = {40, 40, 40}};
    assert_int_equal(spsw_volume_create(&v, &d, NULL), 0);
    tf = marker_tf();
    assert_int_equal(spsw_volume_visible_box(v, tf, &b), 0);
    assert_int_equal(b.lo[0], 11);
    assert_int_equal(b.lo[1], 23);
    assert_int_equal(b.lo[2], 32);
    assert_int_equal(b.hi[0], 12);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

static void test_fit_frames_the_visible_box(void **st)
{
    (void)st;
    spsw_volume_t *v = marker_volume(NX - 8, 6, 7);
    spsw_tf_t *tf = marker_tf();
    spsw_volume_desc_t d;
    spsw_volume_get_desc(v, &d);
    spsw_box_t b;
    assert_int_equal(spsw_volume_visible_box(v, tf, &b), 0);
    const char *names[] = {"anterior", "left", "superior", "-z"};
    for (int persp = 0; persp < 2; persp++)
        for (size_t k = 0; k < 4; k++) {
            spsw_camera_t cam;
            assert_int_equal(spsw_camera_view(&cam, names[k], AXES, d.domain, d.spacing, 0, persp ? 30 : 0, S, S), 0);
            shot_t before = render(v, tf, &cam);
            assert_int_equal(spsw_camera_fit_box(&cam, d.domain, d.spacing, &b, 0.05), 0);
            shot_t after = render(v, tf, &cam);
            assert_true(before.n > 0);
            /* larger, inside the image, and centred */
            const int wb = before.x1 - before.x0 + 1, hb = before.y1 - before.y0 + 1;
            const int wa = after.x1 - after.x0 + 1, ha = after.y1 - after.y0 + 1;
            if (!(wa > 2 * wb && ha > 2 * hb && (wa > S * 0.6 || ha > S * 0.6)))
                fail_msg("%s %s: box %dx%d before, %dx%d after", names[k], persp ? "persp" : "par", wb, hb, wa, ha);
            if (!(after.x0 >= 1 && after.y0 >= 1 && after.x1 <= S - 2 && after.y1 <= S - 2))
                fail_msg("%s %s: the fitted image touches the border: x %d..%d, y %d..%d of %d", names[k],
                         persp ? "persp" : "par", after.x0, after.x1, after.y0, after.y1, S);
            assert_true(fabs(after.cx - S / 2.0) < S * 0.15 && fabs(after.cy - S / 2.0) < S * 0.15);
        }
    /* non-square screen */
    spsw_camera_t cam;
    assert_int_equal(spsw_camera_view(&cam, "+x", NULL, d.domain, d.spacing, 0, 0, 2 * S, S), 0);
    assert_int_equal(spsw_camera_fit_box(&cam, d.domain, d.spacing, &b, 0.0), 0);
    shot_t s = render(v, tf, &cam);
    assert_true(s.x0 >= 0 && s.x1 < 2 * S && s.y0 >= 0 && s.y1 < S && s.n > 0);
    /* errors */
    spsw_box_t empty = {{3, 3, 3}, {3, 4, 4}};
    assert_int_equal(spsw_camera_fit_box(&cam, d.domain, d.spacing, &empty, 0.05), SPSW_EINVAL);
    assert_int_equal(spsw_camera_fit_box(&cam, d.domain, d.spacing, &b, -1), SPSW_EINVAL);
    assert_int_equal(spsw_camera_fit_box(NULL, d.domain, d.spacing, &b, 0), SPSW_EINVAL);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_anatomical_views_put_the_marker_where_the_convention_says),
        cmocka_unit_test(test_axis_views),
        cmocka_unit_test(test_frames_of_oblique_axes),
        cmocka_unit_test(test_orbit_superior),
        cmocka_unit_test(test_fit_geometry_random),
        cmocka_unit_test(test_view_errors),
        cmocka_unit_test(test_visible_box),
        cmocka_unit_test(test_fit_frames_the_visible_box),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
