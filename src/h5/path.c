/*
 * File names from protocol commands, confined to a data directory.
 *
 * A client may only name files below the server's data directory. The name
 * is checked lexically first (no absolute path, no "..", no control
 * characters), then its parent directory is resolved with realpath so that a
 * symlinked directory leading outside is caught, and a final component that
 * is a symlink is refused outright (a dangling link would otherwise let
 * H5Fcreate write wherever it points). There is an unavoidable window
 * between this check and the open; the data directory is assumed not to be
 * writable by hostile local users.
 */
/* realpath is XSI */
#define _XOPEN_SOURCE 700
#include <errno.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "tissued/h5.h"

static td_status refuse(td_error *err, const char *name, const char *why)
{
    if (err) {
        td_fail(err, TD_ERR_INVALID, "file name '%.200s' refused: %s", name, why);
    }
    return TD_ERR_INVALID;
}

/* true if path equals root or lies below it (both canonical). */
static bool inside(const char *root, const char *path)
{
    size_t n = strlen(root);
    if (strncmp(root, path, n) != 0)
        return false;
    if (n == 1 && root[0] == '/')
        return true;
    return path[n] == '\0' || path[n] == '/';
}

td_status td_h5_safe_path(const char *data_dir, const char *name, bool must_exist,
                          bool overwrite, char *out, size_t out_size, td_error *err)
{
    if (!name || !name[0])
        return refuse(err, "", "empty file name");
    if (strlen(name) >= PATH_MAX / 2)
        return refuse(err, name, "name too long");
    if (name[0] == '/')
        return refuse(err, name, "absolute paths are not allowed; give a name inside the data "
                                 "directory");
    for (const char *c = name; *c; c++)
        if ((unsigned char)*c < 0x20 || *c == 0x7f)
            return refuse(err, name, "control characters are not allowed");
    /* lexical check of every component */
    const char *s = name;
    while (*s) {
        const char *e = strchr(s, '/');
        size_t len = e ? (size_t)(e - s) : strlen(s);
        if (len == 2 && s[0] == '.' && s[1] == '.')
            return refuse(err, name, "'..' is not allowed");
        if (!e)
            break;
        s = e + 1;
    }
    size_t nlen = strlen(name);
    if (name[nlen - 1] == '/')
        return refuse(err, name, "names a directory");

    char root[PATH_MAX];
    if (!realpath(data_dir && data_dir[0] ? data_dir : ".", root)) {
        if (err) {
            td_fail(err, TD_ERR_INVALID, "data directory '%.200s': %s", data_dir ? data_dir : ".", strerror(errno));
        }
        return TD_ERR_INVALID;
    }
    /* parent directory of the target, resolved */
    char joined[PATH_MAX];
    const char *slash = strrchr(name, '/');
    const char *base = slash ? slash + 1 : name;
    size_t rlen = strlen(root), dlen = slash ? (size_t)(slash - name) : 0;
    if (rlen + 1 + dlen + 1 > sizeof joined)
        return refuse(err, name, "name too long");
    memcpy(joined, root, rlen);
    joined[rlen] = '/';
    memcpy(joined + rlen + 1, name, dlen);
    joined[rlen + 1 + dlen] = '\0';
    char parent[PATH_MAX];
    if (!realpath(joined, parent))
        return refuse(err, name, "its directory does not exist in the data directory");
    if (!inside(root, parent))
        return refuse(err, name, "it leads outside the data directory (through a symlink)");
    if (strcmp(base, ".") == 0)
        return refuse(err, name, "names a directory");
    char full[PATH_MAX];
    if ((size_t)snprintf(full, sizeof full, "%s/%s", parent, base) >= sizeof full)
        return refuse(err, name, "name too long");

    struct stat sb;
    if (lstat(full, &sb) == 0) {
        if (S_ISLNK(sb.st_mode))
            return refuse(err, name, "it is a symbolic link");
        if (S_ISDIR(sb.st_mode))
            return refuse(err, name, "it is a directory");
        if (!S_ISREG(sb.st_mode))
            return refuse(err, name, "not a regular file");
        if (!must_exist && !overwrite)
            return refuse(err, name, "the file exists (ask for overwrite to replace it)");
    } else if (must_exist) {
        return refuse(err, name, "no such file in the data directory");
    }
    if (strlen(full) + 1 > out_size)
        return refuse(err, name, "name too long");
    memcpy(out, full, strlen(full) + 1);
    return TD_OK;
}
