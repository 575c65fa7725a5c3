/*
 * Server logging: one line per event on stderr, "2026-12-13T15:30:00.123Z LEVEL message".
 * The logger is a small value held by the server (no global state).
 */
#ifndef TD_SERVER_LOG_H
#define TD_SERVER_LOG_H

#include <stdio.h>

typedef enum { TD_LOG_DEBUG = 0, TD_LOG_INFO = 1, TD_LOG_WARN = 2, TD_LOG_ERROR = 3 } td_log_level;

typedef struct {
    td_log_level min_level;
    FILE *out; /* NULL: stderr */
} srv_logger;

/* Parse "debug", "info", "warn", "error"; returns -1 if unknown. */
int td_log_level_parse(const char *name);

#if defined(__GNUC__)
__attribute__((format(printf, 3, 4)))
#endif
void srv_log(const srv_logger *lg, td_log_level level, const char *fmt, ...);

#endif
