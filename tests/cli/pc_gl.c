/* Built by tests/cli/install.sh with `pkg-config --cflags --libs spsw-gl`
 * against an installed prefix: a GL warp context comes up (OSMesa, no
 * display) and says what it runs on. */
#include <stdio.h>
#include "spsw_gl.h"

int main(void)
{
    spsw_glwarp_t *g = NULL;
    char err[256] = "";
    int rc = spsw_glwarp_create(&g, NULL, err, sizeof err);
    if (rc < 0) {
        fprintf(stderr, "gl: %s (%s)\n", spsw_strerror(rc), err);
        return 1;
    }
    spsw_glwarp_info_t in;
    rc = spsw_glwarp_get_info(g, &in);
    if (rc == 0) printf("gl: libspsw %s, %s, GL %s\n", spsw_version_string(), in.renderer, in.version);
    spsw_glwarp_destroy(g);
    return rc != 0;
}
