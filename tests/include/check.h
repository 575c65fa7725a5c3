/* A minimal test harness for the C tests: CHECK records a failure and carries on. */
#ifndef TD_CHECK_H
#define TD_CHECK_H

#include <stdio.h>

static int check_failures;

#define CHECK(cond, ...)                                                                   \
    do {                                                                                   \
        if (!(cond)) {                                                                     \
            check_failures++;                                                              \
            fprintf(stderr, "%s:%d: CHECK(%s) failed: ", __FILE__, __LINE__, #cond);       \
            fprintf(stderr, __VA_ARGS__);                                                  \
            fputc('\n', stderr);                                                           \
        }                                                                                  \
    } while (0)

/* CHECK without a message, where the condition's own text says it all. */
#define CHECK_TRUE(cond) CHECK(cond, "%s", "false")

/* The end of a test's main: "NAME: N check(s) failed" on stderr and exit status 1, or
   "NAME: all checks passed" on stdout and 0. */
static inline int check_summary(const char *name)
{
    if (check_failures) {
        fprintf(stderr, "%s: %d check(s) failed\n", name, check_failures);
        return 1;
    }
    printf("%s: all checks passed\n", name);
    return 0;
}

#endif
