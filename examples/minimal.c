/* Render brainsmall.den from 8 boxes to head.png (the README's example).
 *   cc minimal.c -o minimal $(pkg-config --cflags --libs spsw) && ./minimal brainsmall.den */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include "spsw.h"

int main(int argc, char **argv)
{
    const char *path = argc > 1 ? argv[1] : "/usr/share/doc/libvolpack1-dev/examples/brainsmall.den";
    char err[256];
    spsw_volume_t *vol;
    if (spsw_volume_read(&vol, path, NULL, err, sizeof err) < 0) { fprintf(stderr, "%s\n", err); return 1; }
    spsw_volume_desc_t d;
    spsw_volume_get_desc(vol, &d);
    spsw_tf_t *tf = NULL;
    spsw_renderer_t *r = NULL;
    uint8_t *px = malloc(512 * 512 * 4);
    spsw_camera_t cam;                                         /* face on, -y is up in this scan */
    int rc = px ? 0 : SPSW_ENOMEM;
    if (rc == 0) rc = spsw_tf_create_default(&tf, 0.0, 255.0, NULL); /* 8-bit MRI/CT preset */
    if (rc == 0) rc = spsw_camera_orbit_axis(&cam, d.domain, d.spacing, SPSW_AXIS_NEG_Y, 30, 10, 0, 0, 512, 512);
    if (rc == 0) rc = spsw_renderer_create(&r, NULL);
    if (rc == 0) rc = spsw_renderer_set_tf(r, tf);
    spsw_render_opts_t o;
    spsw_render_opts_default(&o);
    o.parts = 8;                                               /* 8 subvolumes, composited in BSP order */
    if (rc == 0) rc = spsw_render_image(r, vol, &cam, &o, px, 512 * 4, NULL);
    if (rc == 0) rc = spsw_write_png("head.png", px, 512, 512, 512 * 4);
    if (rc < 0) fprintf(stderr, "spsw: %s (%s)\n", spsw_strerror(rc), r ? spsw_renderer_errmsg(r) : "");
    free(px);
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(vol);
    return rc < 0;
}
