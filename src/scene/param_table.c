/*
 * The engine's parameter table (TD_PARAM_ROWS, engine.h) in JSON: a value is
 * read with its row's type and range and reported with the key's path; the
 * engine's td_params_validate stays the final word on cross-field rules.
 */
#include "tissued/scene.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "scene_json.h"

static const char *integrator_names[] = {"euler", "heun"};

td_status td_param_from_json(const td_param_info *info, const cJSON *value, const char *path,
                             void *base, td_error *err)
{
    if (info->type == TD_PTYPE_INTEGRATOR) {
        char got[64];
        if (cJSON_IsString(value)) {
            for (int i = 0; i < (int)(sizeof integrator_names / sizeof *integrator_names); i++) {
                if (strcmp(value->valuestring, integrator_names[i]) == 0) {
                    td_param_put(info, base, i);
                    return TD_OK;
                }
            }
        }
        sj_describe(value, got, sizeof got);
        return sj_fail(err, path, "must be \"euler\" or \"heun\" (got %s)", got);
    }
    if (info->type == TD_PTYPE_INT || info->type == TD_PTYPE_UINT64) {
        int64_t v;
        td_status st = sj_integer(value, path, (int64_t)info->min, (int64_t)info->max, &v, err);
        if (st != TD_OK)
            return st;
        td_param_put(info, base, (double)v);
        return TD_OK;
    }
    double v;
    td_status st = sj_number_range(value, path, info->min, info->min_open, info->max,
                                   info->max_open, &v, err);
    if (st != TD_OK)
        return st;
    td_param_put(info, base, v);
    return TD_OK;
}

cJSON *td_param_to_json(const td_param_info *info, const void *p)
{
    if (info->type == TD_PTYPE_INTEGRATOR) {
        int i = (int)td_param_get(info, p);
        if (i < 0 || i > 1)
            return cJSON_CreateNull();
        return cJSON_CreateString(integrator_names[i]);
    }
    return cJSON_CreateNumber(td_param_get(info, p));
}

cJSON *td_params_to_json(const td_params *p)
{
    cJSON *obj = cJSON_CreateObject();
    if (!obj)
        return NULL;
    const td_param_info *table = td_param_table(NULL);
    for (int i = 0; i < td_param_n_live(); i++) {
        cJSON *item = td_param_to_json(&table[i], p);
        if (!item || !cJSON_AddItemToObject(obj, table[i].name, item)) {
            cJSON_Delete(item);
            cJSON_Delete(obj);
            return NULL;
        }
    }
    return obj;
}

cJSON *td_param_info_json(const td_param_info *info)
{
    static const char *types[] = {"number", "integer", "string", "integer"};
    cJSON *p = cJSON_CreateObject();
    if (!p)
        return NULL;
    cJSON_AddStringToObject(p, "name", info->name);
    cJSON_AddStringToObject(p, "type", types[info->type]);
    if (info->type == TD_PTYPE_INTEGRATOR) {
        cJSON *e = cJSON_AddArrayToObject(p, "enum");
        for (int i = 0; e && i < (int)(sizeof integrator_names / sizeof *integrator_names); i++)
            cJSON_AddItemToArray(e, cJSON_CreateString(integrator_names[i]));
    } else {
        cJSON_AddNumberToObject(p, "min", info->min);
        cJSON_AddNumberToObject(p, "max", info->max);
        cJSON_AddBoolToObject(p, "min_open", info->min_open);
        cJSON_AddBoolToObject(p, "max_open", info->max_open);
    }
    cJSON_AddBoolToObject(p, "live", info->live);
    cJSON_AddStringToObject(p, "section", info->section);
    cJSON_AddItemToObject(p, "default", info->type == TD_PTYPE_INTEGRATOR
                                            ? cJSON_CreateString(integrator_names[info->def != 0])
                                            : cJSON_CreateNumber(info->def));
    cJSON_AddStringToObject(p, "doc", info->doc);
    return p;
}
