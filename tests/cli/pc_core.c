/* Built by tests/cli/install.sh with `pkg-config --cflags --libs spsw`
 * against an installed prefix: the header and the loaded library agree on
 * the version, and a synthetic volume renders. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "spsw.h"

int main(void)
{
    char want[32];
    snprintf(want, sizeof want, "%d.%d.%d", SPSW_VERSION_MAJOR, SPSW_VERSION_MINOR, SPSW_VERSION_PATCH);
    if (strcmp(want, spsw_version_string()) != 0) {
        fprintf(stderr, "header %s, library %s\n", want, spsw_version_string());
        return 1;
    }
    spsw_volume_t *vol = NULL;
    spsw_tf_t *tf = NULL;
    spsw_renderer_t *r = NULL;
    spsw_camera_t cam;
    spsw_volume_desc_t d;
    static uint8_t px[64 * 64 * 4];
    int rc = spsw_volume_synthetic(&vol, "sphere", 24, NULL);
    if (rc == 0) {
        spsw_volume_get_desc(vol, &d);
        rc = spsw_tf_create_default(&tf, 0, 255, NULL);
    }
    if (rc == 0) rc = spsw_camera_orbit_axis(&cam, d.domain, d.spacing, SPSW_AXIS_POS_Z, 30, 20, 0, 0, 64, 64);
    if (rc == 0) rc = spsw_renderer_create(&r, NULL);
    if (rc == 0) rc = spsw_renderer_set_tf(r, tf);
    spsw_render_opts_t o;
    spsw_render_opts_default(&o);
    if (rc == 0) rc = spsw_render_image(r, vol, &cam, &o, px, 64 * 4, NULL);
    printf("core: libspsw %s, render %s\n", spsw_version_string(), spsw_strerror(rc));
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(vol);
    return rc != 0;
}
