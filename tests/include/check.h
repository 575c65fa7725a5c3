/* A minimal test harness for the C tests: CHECK records a failure and carries on. */
#ifndef TD_CHECK_H
#define TD_CHECK_H

#include <stdio.h>
#include <string.h>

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

/* A test program's named tests: check_run runs the one named by argv[1] (all without one)
   and ends as check_summary does; a name it does not know exits 2, so a misspelt meson test
   argument fails instead of passing having run nothing. */
typedef struct {
    const char *name;
    void (*fn)(void);
} check_test;

static inline int check_run(const char *name, const check_test *tests, size_t n, int argc, char **argv)
{
    int ran = 0;
    for (size_t i = 0; i < n; i++)
        if (argc < 2 || strcmp(argv[1], tests[i].name) == 0) {
            tests[i].fn();
            ran++;
        }
    if (!ran) {
        fprintf(stderr, "%s: no test named %s\n", name, argv[1]);
        return 2;
    }
    return check_summary(name);
}

#endif
