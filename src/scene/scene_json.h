/*
 * Internal helpers of the scene layer: strict JSON reading with the key's
 * path in every message. Not installed; not part of the public API.
 */
#ifndef TISSUED_SCENE_JSON_H
#define TISSUED_SCENE_JSON_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include <cjson/cJSON.h>

#include "tissued/engine.h"

/* Paths such as "protocol[1].set.dt" fit easily; longer ones are truncated. */
#define SJ_PATH_MAX 160

/* Set err to TD_ERR_INVALID with "PATH: message"; returns TD_ERR_INVALID. */
td_status sj_fail(td_error *err, const char *path, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

/* Short description of a JSON value for "(got ...)" in messages. */
void sj_describe(const cJSON *item, char *buf, size_t size);

/* Join a parent path and a key: "tissue" + "p0" -> "tissue.p0" ("" + "x" -> "x"). */
void sj_join(char *out, const char *parent, const char *key);
/* Parent path and an index: "protocol" + 2 -> "protocol[2]". */
void sj_index(char *out, const char *parent, int index);

/* obj must be an object; every key must be in allowed (NULL-terminated) and
   appear once. hint(key) may return extra text for an unknown key, or NULL. */
td_status sj_check_object(const cJSON *obj, const char *path, const char *const *allowed,
                          const char *(*hint)(const char *key), td_error *err);

/* The closest of the candidates to key (a likely typo: edit distance <= 2 and
   less than half the key's length), or NULL. */
const char *sj_suggest(const char *key, const char *const *candidates);

/* A finite number. */
td_status sj_number(const cJSON *item, const char *path, double *out, td_error *err);
/* A finite number within [min, max] (open ends if min_open/max_open). */
td_status sj_number_range(const cJSON *item, const char *path, double min, bool min_open,
                          double max, bool max_open, double *out, td_error *err);
/* An integer value within [min, max] (|values| up to 2^53). */
td_status sj_integer(const cJSON *item, const char *path, int64_t min, int64_t max,
                     int64_t *out, td_error *err);
td_status sj_bool(const cJSON *item, const char *path, bool *out, td_error *err);

#endif
