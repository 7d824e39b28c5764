/* lib/common: error buffers. */
#include <stdio.h>
#include <string.h>

#include "common.h"

void spsw__seterr(char *err, size_t errlen, const char *fmt, ...)
{
    if (!err || errlen == 0) return;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err, errlen, fmt, ap);
    va_end(ap);
}

void spsw__vsetmsg(char *buf, size_t cap, const char *fmt, va_list ap)
{
    char tmp[1024];
    if (!buf || cap == 0) return;
    vsnprintf(tmp, sizeof tmp, fmt, ap);
    snprintf(buf, cap, "%s", tmp);
}
