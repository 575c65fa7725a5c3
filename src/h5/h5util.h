/*
 * Small HDF5 helpers shared by the recorder and the checkpoint code
 * (internal to src/h5; not installed).
 */
#ifndef TD_H5UTIL_H
#define TD_H5UTIL_H

#include <hdf5.h>
#include <stdbool.h>
#include <stdint.h>
#include <stddef.h>

#include "tissued/engine.h"

/* Silence HDF5's automatic error printing for the duration of one public call
   (saved and restored, so a caller's own handler survives). */
typedef struct {
    H5E_auto2_t func;
    void *data;
} td_h5_quiet;

void td_h5_quiet_begin(td_h5_quiet *q);
void td_h5_quiet_end(const td_h5_quiet *q);

/* Fill err with code and a printf message, followed by HDF5's innermost error
   description when its error stack holds one ("...: HDF5: <desc>"). */
void td_h5_fail(td_error *err, td_status code, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

/* Attributes on an object (file, group or dataset). Return 0 on success, -1 on failure. */
int td_h5_attr_str(hid_t loc, const char *name, const char *value);
int td_h5_attr_f64(hid_t loc, const char *name, const double *v, hsize_t n);
int td_h5_attr_i64(hid_t loc, const char *name, const int64_t *v, hsize_t n);
int td_h5_attr_u64(hid_t loc, const char *name, const uint64_t *v, hsize_t n);
int td_h5_attr_i32(hid_t loc, const char *name, const int32_t *v, hsize_t n);
/* Strings as datasets (scalar, fixed-length UTF-8, NUL-terminated). */
int td_h5_write_str_dataset(hid_t loc, const char *name, const char *value);
/* Read a string attribute or scalar string dataset (fixed length only) into a malloc'ed
   copy; NULL if missing or not a string. */
char *td_h5_read_str_attr(hid_t loc, const char *name);
char *td_h5_read_str_dataset(hid_t loc, const char *name);

/* Create a group path (intermediate groups too). Returns the group or -1. */
hid_t td_h5_group(hid_t loc, const char *path);

/*
 * An appendable (extendible, chunked) dataset of rank 1-3: the first
 * dimension grows, the others (inner) are fixed.
 */
typedef struct {
    hid_t ds;
    hid_t memtype;    /* in-memory element type (not owned: a predefined type) */
    int rank;
    hsize_t inner[2]; /* fixed trailing dimensions (rank-1 of them) */
    hsize_t n;        /* current length of the first dimension */
} td_h5_ext;

/* Chunks smaller than this are never compressed (see td_h5_ext_create). */
#define TD_H5_MIN_DEFLATE_CHUNK 16384

/* deflate < 0: no compression; else gzip level with the shuffle filter, for chunks of at
   least TD_H5_MIN_DEFLATE_CHUNK bytes. */
int td_h5_ext_create(td_h5_ext *e, hid_t loc, const char *name, hid_t filetype, hid_t memtype,
                     int rank, const hsize_t *inner, hsize_t chunk_rows, int deflate);
int td_h5_ext_append(td_h5_ext *e, const void *buf, hsize_t nrows);
void td_h5_ext_close(td_h5_ext *e);

/* The /h5md group of H5MD 1.1: version, creator (tissued + version), author. */
int td_h5_write_h5md(hid_t file, const char *author);

#endif

/*
 * Compound type for td_params, one member per field (named as in engine.h;
 * integrator as a 32-bit int), laid out at base_offset inside a larger
 * struct of size total_size (pass 0, sizeof(td_params) for a bare td_params).
 * Add members to a compound being built with td_h5_params_insert.
 */
int td_h5_params_insert(hid_t compound, size_t base_offset);
/* Names of the td_params members (NULL-terminated) for checking a file's type. */
/* The HDF5 type of one live row of the parameter table (a native type, not to be closed). */
hid_t td_h5_param_type(const td_param_info *info);

/* One row of the parameter-change log. */
typedef struct {
    int64_t step;
    double time;
    char source[48];
    td_params p;
} td_h5_param_row;
/* Compound type of td_h5_param_row (caller closes). */
hid_t td_h5_param_row_type(void);

/*
 * Files are never written in place: a new file is created under a fresh
 * temporary name next to its final one, exclusively (H5F_ACC_EXCL is
 * open(O_CREAT | O_EXCL), which never follows a symbolic link and never
 * reuses an existing file), then renamed over the final name. So a link
 * planted at a predictable name leads nowhere, a hard link to a file outside
 * the directory is replaced rather than truncated, and a failed write leaves
 * nothing behind.
 *
 * td_h5_create_temp: create "DIR/.BASE.XXXXXX.tmp" for final_path; returns the
 * file id (tmp receives its name) or -1 with err filled (errno text included).
 * td_h5_commit_temp: rename tmp to final_path (replace: an existing file is
 * replaced; else it is refused, atomically); on failure tmp is removed.
 */
hid_t td_h5_create_temp(const char *final_path, hid_t fapl, char *tmp, size_t tmp_size,
                        const char *what, td_error *err);
int td_h5_commit_temp(const char *tmp, const char *final_path, bool replace, const char *what,
                      td_error *err);

/*
 * Close a file that is being written. When its data cannot reach the disk (disk full, a
 * file-size limit), HDF5 would fail inside H5Fclose and leave a half-closed file behind that
 * crashes or loops ("infinite loop closing library") when the library shuts down at exit; so
 * a failed flush first points the file's descriptor at a scratch memory file (what HDF5 still
 * writes is thrown away, what reached the disk stays) and the close then completes.
 * Returns 0 when everything reached the file, -1 otherwise (errno kept from the failure).
 */
int td_h5_close_file(hid_t file);
