/*
 * Compact JSON printing for replies and stream headers.
 *
 * cJSON prints a double with 15 significant digits when that reads back
 * within a relative epsilon, so the last bits can be lost, and it pays a
 * sprintf + sscanf for every number. Here numbers round-trip exactly:
 * integers (|v| < 2^53) as integers, others either in the shortest of 15 or
 * 17 digits that reads back bit for bit (replies: readable), or always in 17
 * digits (stream headers: one snprintf per number, the hot path).
 * Non-finite numbers print as null, as in cJSON.
 */
#ifndef TD_SERVER_JSONPRINT_H
#define TD_SERVER_JSONPRINT_H

#include <stdbool.h>

#include <cjson/cJSON.h>

/* Returns a malloc'd string (free() it), NULL when out of memory. */
char *srv_json_print(const cJSON *item, bool shortest);

#endif
