/* The pictures of docs/TF.md: one 256x24 PNG strip per colormap, opacity
 * preset and whole preset, drawn from the library's own tables
 * (spsw_tf_create_preset, 256 entries, one entry per pixel column).
 *   colormap and whole-preset strips: top half the colour, bottom half the
 *     colour with its opacity over a checkerboard (opacity of one unit of
 *     length: the table's alpha);
 *   opacity strips: the opacity curve, the area under it filled.
 * Usage: spsw-tf-strips OUTDIR   (make tf-strips: OUTDIR = docs/img) */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "spsw.h"

enum { W = 256, H = 24 };

static int checker(int x, int y) { return ((x / 6) + (y / 6)) % 2 ? 96 : 160; }

static int strip(const char *dir, const char *file, const char *name, const char *opacity, double lo, double hi,
                 int curve)
{
    spsw_tf_t *tf;
    char err[512] = "";
    int rc = spsw_tf_create_preset(&tf, name, opacity, lo, hi, W, NULL, err, sizeof err);
    if (rc < 0) {
        fprintf(stderr, "spsw-tf-strips: %s: %s\n", name, err);
        return rc;
    }
    spsw_tf_info_t info;
    spsw_tf_get_info(tf, &info);
    static uint8_t px[W * H * 4];
    for (int y = 0; y < H; y++)
        for (int x = 0; x < W; x++) {
            const float *t = info.table + 4 * x;
            uint8_t *p = px + 4 * (y * W + x);
            double c[3];
            for (int k = 0; k < 3; k++) {
                double bg = checker(x, y) / 255.0;
                if (curve) c[k] = (H - 1 - y) + 0.5 < t[3] * H ? (k == 2 ? 0.35 : 0.9) : bg * 0.5;
                else if (y < H / 2) c[k] = t[k];
                else c[k] = t[k] * t[3] + bg * (1 - t[3]);
                p[k] = (uint8_t)(c[k] * 255.0 + 0.5);
            }
            p[3] = 255;
        }
    spsw_tf_destroy(tf);
    char path[1024];
    snprintf(path, sizeof path, "%s/%s.png", dir, file);
    rc = spsw_write_png(path, px, W, H, W * 4);
    if (rc < 0) fprintf(stderr, "spsw-tf-strips: cannot write %s: %s\n", path, spsw_strerror(rc));
    else printf("%s\n", path);
    return rc;
}

int main(int argc, char **argv)
{
    if (argc != 2) {
        fprintf(stderr, "usage: spsw-tf-strips OUTDIR\n");
        return 2;
    }
    const char *dir = argv[1];
    char file[128];
    int bad = 0;
    for (const char *const *n = spsw_tf_colormap_names(); *n; n++) {
        snprintf(file, sizeof file, "tf-colormap-%s", *n);
        bad |= strip(dir, file, *n, "linear", 0, 1, 0) < 0;
    }
    static const char *const op[][2] = {{"linear", "linear"},
                                        {"sigmoid", "sigmoid:0.5,0.1"},
                                        {"ramp", "ramp:0.2,0.6"},
                                        {"step", "step:0.5"},
                                        {"amax", "sigmoid:0.5,0.05*0.5"}};
    for (int i = 0; i < 5; i++) {
        snprintf(file, sizeof file, "tf-opacity-%s", op[i][0]);
        bad |= strip(dir, file, "gray", op[i][1], 0, 1, 1) < 0;
    }
    for (const char *const *n = spsw_tf_preset_names(); *n; n++) {
        int ct = !strncmp(*n, "ct-", 3);
        snprintf(file, sizeof file, "tf-preset-%s", *n);
        bad |= strip(dir, file, *n, NULL, ct ? -1024 : 0, ct ? 3071 : 255, 0) < 0;
    }
    return bad ? 1 : 0;
}
