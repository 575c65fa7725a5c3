#include "log.h"

#include <stdarg.h>
#include <string.h>
#include <time.h>

static const char *level_names[] = {"DEBUG", "INFO", "WARN", "ERROR"};

int td_log_level_parse(const char *name)
{
    static const char *lower[] = {"debug", "info", "warn", "error"};
    for (int i = 0; i < 4; i++)
        if (strcmp(name, lower[i]) == 0)
            return i;
    return -1;
}

void srv_log(const srv_logger *lg, td_log_level level, const char *fmt, ...)
{
    if (lg && level < lg->min_level)
        return;
    FILE *out = (lg && lg->out) ? lg->out : stderr;
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    struct tm tm;
    gmtime_r(&ts.tv_sec, &tm);
    char stamp[32];
    strftime(stamp, sizeof stamp, "%Y-%m-%dT%H:%M:%S", &tm);
    /* Build the whole line first so concurrent writers never interleave mid-line. */
    char line[1024];
    int n = snprintf(line, sizeof line, "%s.%03ldZ %-5s ", stamp, ts.tv_nsec / 1000000L,
                     level_names[level]);
    va_list ap;
    va_start(ap, fmt);
    if (n > 0 && (size_t)n < sizeof line)
        vsnprintf(line + n, sizeof line - (size_t)n, fmt, ap);
    va_end(ap);
    fprintf(out, "%s\n", line);
    fflush(out);
}
