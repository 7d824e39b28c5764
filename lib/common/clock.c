/* lib/common: clocks. */
#include <time.h>

#include "common.h"

double spsw__now_ms(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec * 1e3 + (double)t.tv_nsec * 1e-6;
}

void spsw__sleep_ms(double ms)
{
    if (!(ms > 0)) return;
    const time_t sec = (time_t)(ms / 1000);
    struct timespec t = {sec, (long)((ms - 1000.0 * (double)sec) * 1e6)};
    nanosleep(&t, NULL);
}
