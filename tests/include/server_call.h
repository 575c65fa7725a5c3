/* In-process requests to a td_server for the C tests (include after check.h and server.h). */
#ifndef TD_SERVER_CALL_H
#define TD_SERVER_CALL_H

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cjson/cJSON.h>

/* Send one request; returns the parsed reply (caller frees). */
static cJSON *call(td_server *srv, const char *method, const char *params)
{
    static int id;
    char req[2048];
    snprintf(req, sizeof req, "{\"jsonrpc\": \"2.0\", \"id\": %d, \"method\": \"%s\", \"params\": %s}",
             ++id, method, params ? params : "{}");
    char *rep = td_server_handle_frame(srv, req, strlen(req));
    cJSON *r = rep ? cJSON_Parse(rep) : NULL;
    free(rep);
    CHECK(r != NULL, "%s: no reply", method);
    return r;
}

/* A paused, quiet in-process server on scene_json with its data dir; NULL (checked) on failure. */
static td_server *make_data_server(const char *scene_json, const char *data_dir)
{
    td_server_config cfg;
    memset(&cfg, 0, sizeof cfg);
    cfg.scene_json = scene_json;
    cfg.log_level = TD_LOG_ERROR;
    cfg.start_paused = true;
    cfg.data_dir = data_dir;
    td_error err;
    td_server *srv = td_server_create(&cfg, &err);
    CHECK(srv != NULL, "server: %s", err.msg);
    return srv;
}

/* The error message of a reply ("" when none). */
static const char *error_msg(cJSON *r)
{
    cJSON *e = r ? cJSON_GetObjectItem(r, "error") : NULL;
    cJSON *m = e ? cJSON_GetObjectItem(e, "message") : NULL;
    return cJSON_IsString(m) ? m->valuestring : "";
}

#endif
