/* Small HDF5 helpers: quiet error handling, attributes, strings, appendable datasets. */
/* renameat2 and RENAME_NOREPLACE */
#define _GNU_SOURCE
#include "h5util.h"

#include <errno.h>
#include <fcntl.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/random.h>
#include <sys/stat.h>
#include <unistd.h>

#include "tissued/h5.h"
#include "tissued_build.h"

void td_h5_quiet_begin(td_h5_quiet *q)
{
    H5Eget_auto2(H5E_DEFAULT, &q->func, &q->data);
    H5Eset_auto2(H5E_DEFAULT, NULL, NULL);
}

void td_h5_quiet_end(const td_h5_quiet *q)
{
    H5Eset_auto2(H5E_DEFAULT, q->func, q->data);
}

/* H5Ewalk2 callback: keep the first (innermost, walking upward) description. */
static herr_t keep_innermost(unsigned n, const H5E_error2_t *e, void *client)
{
    char *buf = client;
    if (n == 0 && e->desc)
        snprintf(buf, 160, "%s", e->desc);
    return 0;
}

void td_h5_fail(td_error *err, td_status code, const char *fmt, ...)
{
    if (!err)
        return;
    err->code = code;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err->msg, sizeof err->msg, fmt, ap);
    va_end(ap);
    char inner[160] = "";
    H5Ewalk2(H5E_DEFAULT, H5E_WALK_UPWARD, keep_innermost, inner);
    H5Eclear2(H5E_DEFAULT);
    /* HDF5's file-driver messages go on with the time, the absolute file name and the errno
       (", filename = '/abs/...'"): the name a client gave and the errno text say it better */
    static const char *const cut_at[] = {": time = ", ", filename = ", ", name = "};
    for (size_t i = 0; i < sizeof cut_at / sizeof cut_at[0]; i++) {
        char *c = strstr(inner, cut_at[i]);
        if (c)
            *c = '\0';
    }
    if (inner[0]) {
        size_t len = strlen(err->msg);
        if (len + 10 < sizeof err->msg)
            snprintf(err->msg + len, sizeof err->msg - len, " (HDF5: %s)", inner);
    }
}

static int attr_write(hid_t loc, const char *name, hid_t filetype, hid_t memtype,
                      const void *v, hsize_t n)
{
    hid_t sp = n == 0 ? H5Screate(H5S_SCALAR) : H5Screate_simple(1, &n, NULL);
    if (sp < 0)
        return -1;
    hid_t a = H5Acreate2(loc, name, filetype, sp, H5P_DEFAULT, H5P_DEFAULT);
    int rc = -1;
    if (a >= 0 && H5Awrite(a, memtype, v) >= 0)
        rc = 0;
    if (a >= 0)
        H5Aclose(a);
    H5Sclose(sp);
    return rc;
}

/* n == 1 writes a scalar attribute (what h5py shows as a plain number). */
static hsize_t scalar_if_one(hsize_t n) { return n == 1 ? 0 : n; }

int td_h5_attr_f64(hid_t loc, const char *name, const double *v, hsize_t n)
{
    return attr_write(loc, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, v, scalar_if_one(n));
}

int td_h5_attr_i64(hid_t loc, const char *name, const int64_t *v, hsize_t n)
{
    return attr_write(loc, name, H5T_STD_I64LE, H5T_NATIVE_INT64, v, scalar_if_one(n));
}

int td_h5_attr_u64(hid_t loc, const char *name, const uint64_t *v, hsize_t n)
{
    return attr_write(loc, name, H5T_STD_U64LE, H5T_NATIVE_UINT64, v, scalar_if_one(n));
}

int td_h5_attr_i32(hid_t loc, const char *name, const int32_t *v, hsize_t n)
{
    return attr_write(loc, name, H5T_STD_I32LE, H5T_NATIVE_INT32, v, scalar_if_one(n));
}

/* Fixed-length, NUL-terminated UTF-8 string type just large enough for value (H5MD asks for
   fixed-length strings; they live in the checksummed object header or raw data, not in the
   unchecksummed global heap, so a damaged file cannot make a length point anywhere). */
static hid_t fixed_utf8(const char *value)
{
    hid_t t = H5Tcopy(H5T_C_S1);
    if (t < 0)
        return -1;
    size_t n = strlen(value) + 1;
    if (H5Tset_size(t, n) < 0 || H5Tset_strpad(t, H5T_STR_NULLTERM) < 0 ||
        H5Tset_cset(t, H5T_CSET_UTF8) < 0) {
        H5Tclose(t);
        return -1;
    }
    return t;
}

int td_h5_attr_str(hid_t loc, const char *name, const char *value)
{
    const char *v = value ? value : "";
    hid_t t = fixed_utf8(v);
    if (t < 0)
        return -1;
    int rc = attr_write(loc, name, t, t, v, 0);
    H5Tclose(t);
    return rc;
}

int td_h5_write_str_dataset(hid_t loc, const char *name, const char *value)
{
    const char *v = value ? value : "";
    hid_t t = fixed_utf8(v);
    hid_t sp = H5Screate(H5S_SCALAR);
    int rc = -1;
    if (t >= 0 && sp >= 0) {
        hid_t d = H5Dcreate2(loc, name, t, sp, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
        if (d >= 0 && H5Dwrite(d, t, H5S_ALL, H5S_ALL, H5P_DEFAULT, v) >= 0)
            rc = 0;
        if (d >= 0)
            H5Dclose(d);
    }
    if (sp >= 0)
        H5Sclose(sp);
    if (t >= 0)
        H5Tclose(t);
    return rc;
}

/* Read a string from an attribute (is_attr) or a dataset; both must be scalar strings. */
static char *read_str(hid_t obj, bool is_attr)
{
    hid_t ft = is_attr ? H5Aget_type(obj) : H5Dget_type(obj);
    hid_t sp = is_attr ? H5Aget_space(obj) : H5Dget_space(obj);
    char *out = NULL;
    if (ft < 0 || sp < 0 || H5Tget_class(ft) != H5T_STRING ||
        H5Sget_simple_extent_type(sp) != H5S_SCALAR)
        goto done;
    /* only fixed-length strings: a variable-length one lives in the global heap, whose
       lengths are not checksummed (a damaged one can make HDF5 loop) */
    if (H5Tis_variable_str(ft) != 0)
        goto done;
    {
        size_t size = H5Tget_size(ft);
        if (size == 0 || size > (1u << 26))
            goto done;
        hid_t mt = H5Tcopy(H5T_C_S1);
        H5Tset_size(mt, size + 1);
        H5Tset_cset(mt, H5Tget_cset(ft)); /* HDF5 does not convert between charsets */
        out = calloc(size + 2, 1);
        herr_t r = -1;
        if (out)
            r = is_attr ? H5Aread(obj, mt, out) : H5Dread(obj, mt, H5S_ALL, H5S_ALL,
                                                         H5P_DEFAULT, out);
        if (r < 0) {
            free(out);
            out = NULL;
        }
        H5Tclose(mt);
    }
done:
    if (sp >= 0)
        H5Sclose(sp);
    if (ft >= 0)
        H5Tclose(ft);
    return out;
}

char *td_h5_read_str_attr(hid_t loc, const char *name)
{
    if (H5Aexists(loc, name) <= 0)
        return NULL;
    hid_t a = H5Aopen(loc, name, H5P_DEFAULT);
    if (a < 0)
        return NULL;
    char *s = read_str(a, true);
    H5Aclose(a);
    return s;
}

char *td_h5_read_str_dataset(hid_t loc, const char *name)
{
    if (H5Lexists(loc, name, H5P_DEFAULT) <= 0)
        return NULL;
    hid_t d = H5Dopen2(loc, name, H5P_DEFAULT);
    if (d < 0)
        return NULL;
    char *s = read_str(d, false);
    H5Dclose(d);
    return s;
}

hid_t td_h5_group(hid_t loc, const char *path)
{
    hid_t lcpl = H5Pcreate(H5P_LINK_CREATE);
    if (lcpl < 0)
        return -1;
    H5Pset_create_intermediate_group(lcpl, 1);
    hid_t g = H5Gcreate2(loc, path, lcpl, H5P_DEFAULT, H5P_DEFAULT);
    H5Pclose(lcpl);
    return g;
}

int td_h5_ext_create(td_h5_ext *e, hid_t loc, const char *name, hid_t filetype, hid_t memtype,
                     int rank, const hsize_t *inner, hsize_t chunk_rows, int deflate)
{
    memset(e, 0, sizeof *e);
    e->ds = -1;
    if (rank < 1 || rank > 3 || chunk_rows == 0)
        return -1;
    hsize_t dims[3] = {0, 0, 0}, maxd[3] = {H5S_UNLIMITED, 0, 0}, chunk[3] = {chunk_rows, 0, 0};
    for (int i = 1; i < rank; i++) {
        dims[i] = maxd[i] = chunk[i] = inner[i - 1];
        e->inner[i - 1] = inner[i - 1];
    }
    hid_t sp = H5Screate_simple(rank, dims, maxd);
    hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
    hid_t lcpl = H5Pcreate(H5P_LINK_CREATE);
    int rc = -1;
    if (sp < 0 || dcpl < 0 || lcpl < 0)
        goto done;
    H5Pset_create_intermediate_group(lcpl, 1);
    if (H5Pset_chunk(dcpl, rank, chunk) < 0)
        goto done;
    /* Small chunks stay uncompressed: zlib's per-chunk setup (a quarter megabyte of state)
       costs far more than it saves there (16 ms per 100-cell snapshot, measured). */
    size_t chunk_bytes = H5Tget_size(filetype);
    for (int i = 0; i < rank; i++)
        chunk_bytes *= (size_t)chunk[i];
    if (deflate >= 0 && chunk_bytes >= TD_H5_MIN_DEFLATE_CHUNK) {
        if (H5Pset_shuffle(dcpl) < 0 || H5Pset_deflate(dcpl, (unsigned)deflate) < 0)
            goto done;
    }
    e->ds = H5Dcreate2(loc, name, filetype, sp, lcpl, dcpl, H5P_DEFAULT);
    if (e->ds < 0)
        goto done;
    e->memtype = memtype;
    e->rank = rank;
    rc = 0;
done:
    if (lcpl >= 0)
        H5Pclose(lcpl);
    if (dcpl >= 0)
        H5Pclose(dcpl);
    if (sp >= 0)
        H5Sclose(sp);
    return rc;
}

int td_h5_ext_append(td_h5_ext *e, const void *buf, hsize_t nrows)
{
    if (e->ds < 0)
        return -1;
    if (nrows == 0)
        return 0;
    hsize_t dims[3] = {e->n + nrows, e->inner[0], e->inner[1]};
    hsize_t start[3] = {e->n, 0, 0};
    hsize_t count[3] = {nrows, e->inner[0], e->inner[1]};
    if (H5Dset_extent(e->ds, dims) < 0)
        return -1;
    hid_t fs = H5Dget_space(e->ds);
    hid_t ms = H5Screate_simple(e->rank, count, NULL);
    int rc = -1;
    if (fs >= 0 && ms >= 0 &&
        H5Sselect_hyperslab(fs, H5S_SELECT_SET, start, NULL, count, NULL) >= 0 &&
        H5Dwrite(e->ds, e->memtype, ms, fs, H5P_DEFAULT, buf) >= 0) {
        e->n += nrows;
        rc = 0;
    }
    if (ms >= 0)
        H5Sclose(ms);
    if (fs >= 0)
        H5Sclose(fs);
    return rc;
}

void td_h5_ext_close(td_h5_ext *e)
{
    if (e->ds >= 0)
        H5Dclose(e->ds);
    e->ds = -1;
}

/* /h5md metadata group (H5MD 1.1). */
int td_h5_write_h5md(hid_t f, const char *author)
{
    hid_t g = td_h5_group(f, "h5md");
    if (g < 0)
        return -1;
    int32_t ver[2] = {1, 1};
    int rc = td_h5_attr_i32(g, "version", ver, 2);
    hid_t c = td_h5_group(g, "creator");
    hid_t a = td_h5_group(g, "author");
    if (c < 0 || a < 0)
        rc = -1;
    if (rc == 0)
        rc = td_h5_attr_str(c, "name", "tissued") | td_h5_attr_str(c, "version", TISSUED_VERSION) |
             td_h5_attr_str(a, "name", author);
    if (c >= 0)
        H5Gclose(c);
    if (a >= 0)
        H5Gclose(a);
    H5Gclose(g);
    return rc;
}


/*
 * HDF5 1.10.8 crashes in its own atexit handler (H5F__close_cb) when a file
 * could not be closed because its last flush failed (disk full, file-size
 * limit). Executables therefore turn that handler off and end the library
 * themselves, skipping the shutdown when a file is still open: the run has
 * already reported the failed write, and the OS reclaims the rest.
 */
void td_h5_process_begin(void)
{
    H5dont_atexit();
}

void td_h5_process_end(void)
{
    if (H5Fget_obj_count(H5F_OBJ_ALL, H5F_OBJ_FILE) == 0)
        H5close();
}

hid_t td_h5_create_temp(const char *final_path, hid_t fapl, char *tmp, size_t tmp_size,
                        const char *what, td_error *err)
{
    const char *slash = strrchr(final_path, '/');
    int dlen = slash ? (int)(slash - final_path + 1) : 0;
    const char *base = slash ? slash + 1 : final_path;
    static const char digits[] = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789";
    for (int attempt = 0; attempt < 64; attempt++) {
        unsigned char rnd[8];
        if (getrandom(rnd, sizeof rnd, 0) != (ssize_t)sizeof rnd) {
            td_h5_fail(err, TD_ERR_INVALID, "%s: no random bytes for a temporary name: %s", what,
                       strerror(errno));
            return -1;
        }
        char suffix[9];
        for (int i = 0; i < 8; i++)
            suffix[i] = digits[rnd[i] % (sizeof digits - 1)];
        suffix[8] = '\0';
        if ((size_t)snprintf(tmp, tmp_size, "%.*s.%s.%s.tmp", dlen, final_path, base, suffix) >=
            tmp_size) {
            td_h5_fail(err, TD_ERR_INVALID, "%s: file name too long", what);
            return -1;
        }
        errno = 0;
        hid_t f = H5Fcreate(tmp, H5F_ACC_EXCL, H5P_DEFAULT, fapl);
        if (f >= 0)
            return f;
        int e = errno;
        struct stat sb;
        if (lstat(tmp, &sb) == 0)
            continue; /* the name was taken (by anything, a link included): draw another */
        td_h5_fail(err, TD_ERR_INVALID, "%s: cannot create a file in the directory of '%s': %s",
                   what, base, e ? strerror(e) : "HDF5 refused");
        return -1;
    }
    td_h5_fail(err, TD_ERR_INVALID, "%s: no free temporary name next to '%s'", what, base);
    return -1;
}

int td_h5_commit_temp(const char *tmp, const char *final_path, bool replace, const char *what,
                      td_error *err)
{
    int rc = replace ? rename(tmp, final_path)
                     : renameat2(AT_FDCWD, tmp, AT_FDCWD, final_path, RENAME_NOREPLACE);
    if (rc != 0 && !replace && errno == EINVAL) {
        /* a file system without RENAME_NOREPLACE: link() refuses an existing name too */
        rc = link(tmp, final_path);
        if (rc == 0)
            unlink(tmp);
    }
    if (rc != 0) {
        int e = errno;
        const char *slash = strrchr(final_path, '/');
        td_h5_fail(err, TD_ERR_INVALID, "%s: cannot put '%s' in place: %s", what,
                   slash ? slash + 1 : final_path, strerror(e));
        unlink(tmp);
        return -1;
    }
    return 0;
}

/* Set once a file could not be closed: HDF5's own shutdown at exit would then walk a
   half-closed file and crash or print "infinite loop closing library". */
static volatile int broken_files;

static void skip_hdf5_shutdown(int status, void *arg)
{
    (void)arg;
    if (!broken_files)
        return;
    /* on_exit handlers run in reverse order of registration: this one, registered after
       HDF5's, runs first; stdio is flushed by hand since exit's own flush is skipped too */
    fflush(NULL);
    _exit(status);
}

int td_h5_close_file(hid_t file)
{
    if (file < 0)
        return 0;
    errno = 0;
    if (H5Fflush(file, H5F_SCOPE_LOCAL) >= 0 && H5Fclose(file) >= 0)
        return 0;
    int saved = errno;
    /* The file is broken for HDF5 (1.10 cannot close a file after a failed flush). Point its
       descriptor at a scratch memory file, so that nothing more reaches the disk file and the
       descriptor no longer holds it, and try the close once more. */
    if (H5Iis_valid(file) > 0) {
        void *handle = NULL;
        if (H5Fget_vfd_handle(file, H5P_DEFAULT, &handle) >= 0 && handle) {
            int fd = *(int *)handle;
            int scratch = memfd_create("tissued-discard", MFD_CLOEXEC);
            if (scratch >= 0) {
                dup2(scratch, fd);
                close(scratch);
            }
        }
        H5Fclose(file);
    }
    if (H5Iis_valid(file) > 0 && !broken_files) {
        broken_files = 1;
        on_exit(skip_hdf5_shutdown, NULL);
    }
    errno = saved;
    return -1;
}
