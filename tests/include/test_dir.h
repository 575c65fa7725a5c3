/* A scratch directory for a C test: test_dir_make(TEMPLATE) creates it (mkdtemp),
   path_in(name) names a file in it (eight such names in use at once), test_dir_remove()
   deletes it with everything inside. The directory's name is in test_dir. */
#ifndef TD_TEST_DIR_H
#define TD_TEST_DIR_H

#include <stdio.h>
#include <stdlib.h>
#include <unistd.h>

static char test_dir[64];

static inline int test_dir_make(const char *tmpl)
{
    snprintf(test_dir, sizeof test_dir, "%s", tmpl);
    if (!mkdtemp(test_dir)) {
        perror("mkdtemp");
        return -1;
    }
    return 0;
}

static inline const char *path_in(const char *name)
{
    static char buf[8][256];
    static int k;
    k = (k + 1) % 8;
    snprintf(buf[k], sizeof buf[k], "%s/%s", test_dir, name);
    return buf[k];
}

static inline void test_dir_remove(void)
{
    char cmd[128];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", test_dir);
    if (system(cmd) != 0)
        fprintf(stderr, "cleanup of %s failed\n", test_dir);
}

#endif
