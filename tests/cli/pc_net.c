/* Built by tests/cli/install.sh with `pkg-config --cflags --libs spsw-net`
 * against an installed prefix: a server binds a free loopback port. */
#include <stdio.h>
#include "spsw_net.h"

int main(void)
{
    spsw_volume_t *vol = NULL;
    spsw_server_t *s = NULL;
    char err[256] = "";
    int rc = spsw_volume_synthetic(&vol, "sphere", 16, NULL);
    spsw_server_opts_t o;
    spsw_server_opts_default(&o);
    o.bind = "tcp://127.0.0.1:0";
    o.nodes = 1;
    o.volume = vol;
    if (rc == 0) rc = spsw_server_create(&s, &o, err, sizeof err);
    if (rc < 0) fprintf(stderr, "net: %s (%s)\n", spsw_strerror(rc), err);
    else printf("net: libspsw %s, server at %s\n", spsw_version_string(), spsw_server_endpoint(s));
    spsw_server_destroy(s);
    spsw_volume_destroy(vol);
    return rc != 0;
}
