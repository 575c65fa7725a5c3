/* td_h5_safe_path: names from clients stay inside the data directory. */
/* realpath and mkdtemp are XSI */
#define _XOPEN_SOURCE 700
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "check.h"
#include "tissued/h5.h"

static char out[PATH_MAX];
static td_error err;

static td_status try(const char *dir, const char *name, bool must_exist, bool overwrite)
{
    memset(&err, 0, sizeof err);
    out[0] = '\0';
    return td_h5_safe_path(dir, name, must_exist, overwrite, out, sizeof out, &err);
}

static void refused(const char *dir, const char *name, bool must_exist, bool overwrite,
                    const char *why)
{
    td_status s = try(dir, name, must_exist, overwrite);
    CHECK(s == TD_ERR_INVALID, "'%s' should be refused", name);
    CHECK(strstr(err.msg, why) != NULL, "'%s': message '%s' lacks '%s'", name, err.msg, why);
}

static void touch(const char *p)
{
    FILE *f = fopen(p, "w");
    if (f)
        fclose(f);
}

int main(void)
{
    char tmpl[] = "/tmp/td_h5_path_XXXXXX";
    char *base = mkdtemp(tmpl);
    if (!base) {
        perror("mkdtemp");
        return 1;
    }
    char data[PATH_MAX], outside[PATH_MAX], p[PATH_MAX + 64], q[PATH_MAX + 64];
    snprintf(data, sizeof data, "%s/data", base);
    snprintf(outside, sizeof outside, "%s/outside", base);
    mkdir(data, 0755);
    mkdir(outside, 0755);
    snprintf(p, sizeof p, "%s/sub", data);
    mkdir(p, 0755);
    snprintf(p, sizeof p, "%s/existing.h5", data);
    touch(p);
    snprintf(p, sizeof p, "%s/secret.h5", outside);
    touch(p);
    /* a symlinked directory leading out, a symlinked file leading out, a dangling link */
    snprintf(p, sizeof p, "%s/escape", data);
    CHECK(symlink(outside, p) == 0, "symlink dir");
    snprintf(p, sizeof p, "%s/link.h5", data);
    snprintf(q, sizeof q, "%s/secret.h5", outside);
    CHECK(symlink(q, p) == 0, "symlink file");
    snprintf(p, sizeof p, "%s/dangling.h5", data);
    snprintf(q, sizeof q, "%s/new.h5", outside);
    CHECK(symlink(q, p) == 0, "symlink dangling");
    /* a symlinked directory that stays inside is fine */
    snprintf(p, sizeof p, "%s/alias", data);
    snprintf(q, sizeof q, "%s/sub", data);
    CHECK(symlink(q, p) == 0, "symlink inside");

    /* accepted */
    CHECK(try(data, "run.h5", false, false) == TD_OK, "plain name: %s", err.msg);
    snprintf(p, sizeof p, "%s/run.h5", data);
    char real_p[PATH_MAX];
    CHECK(realpath(data, real_p) != NULL, "realpath");
    snprintf(q, sizeof q, "%s/run.h5", real_p);
    CHECK(strcmp(out, q) == 0, "resolved to '%s', expected '%s'", out, q);
    CHECK(try(data, "sub/run.h5", false, false) == TD_OK, "subdir: %s", err.msg);
    CHECK(try(data, "./sub/./run.h5", false, false) == TD_OK, "dots: %s", err.msg);
    CHECK(try(data, "alias/run.h5", false, false) == TD_OK, "inside link: %s", err.msg);
    CHECK(try(data, "existing.h5", false, true) == TD_OK, "overwrite asked: %s", err.msg);
    CHECK(try(data, "existing.h5", true, false) == TD_OK, "read existing: %s", err.msg);

    /* refused, each with its reason */
    refused(data, "", false, false, "empty");
    refused(data, "/etc/passwd", true, false, "absolute");
    refused(data, q, false, false, "absolute");
    refused(data, "../outside/secret.h5", true, false, "'..'");
    refused(data, "sub/../../outside/x.h5", false, false, "'..'");
    refused(data, "..", false, false, "'..'");
    refused(data, "escape/secret.h5", true, false, "outside the data directory");
    refused(data, "escape/new.h5", false, false, "outside the data directory");
    refused(data, "link.h5", true, false, "symbolic link");
    refused(data, "dangling.h5", false, true, "symbolic link");
    refused(data, "existing.h5", false, false, "exists");
    refused(data, "missing.h5", true, false, "no such file");
    refused(data, "nodir/run.h5", false, false, "does not exist");
    refused(data, "sub", false, true, "directory");
    refused(data, "sub/", false, false, "directory");
    refused(data, "bad\nname.h5", false, false, "control");
    /* the data directory itself must exist */
    snprintf(p, sizeof p, "%s/nope", base);
    CHECK(try(p, "run.h5", false, false) == TD_ERR_INVALID, "missing data dir accepted");
    /* nothing was created by the checks */
    snprintf(p, sizeof p, "%s/run.h5", data);
    CHECK(access(p, F_OK) != 0, "the check must not create files");

    char cmd[PATH_MAX + 32];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", base);
    if (system(cmd) != 0)
        fprintf(stderr, "cleanup failed\n");
    return check_summary("h5 paths");
}
