/*
 * A command whose param has "choices" (protocol/commands/) relies on the dispatcher to refuse
 * anything else. Checked here for record's action: every choice of the spec reaches a branch
 * of srv_cmd_record (no internal error), the dispatcher refuses another value with the
 * spec's list, and a value that reaches the handler all the same (a choice added to the spec
 * without a branch) is an internal error, not a second, hand-written invalid-params message.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cjson/cJSON.h>

#include "cmd_h5.h"
#include "commands.h"
#include "server.h"

#include "check.h"

static const char *scene = "{\"tissue\": {\"cells\": 16, \"seed\": 5, \"prepare\": "
                           "{\"time\": 0, \"relax_time\": 0}}}";

static int call_record(td_server *srv, const char *action, srv_rpc_error *err)
{
    cJSON *params = cJSON_CreateObject();
    cJSON_AddStringToObject(params, "action", action);
    srv_call call = {.peer = NULL, .id = NULL};
    cJSON *result = NULL;
    memset(err, 0, sizeof *err);
    int rc = srv_cmd_record(srv, params, &call, &result, err);
    cJSON_Delete(result);
    cJSON_Delete(err->data);
    err->data = NULL;
    cJSON_Delete(params);
    return rc;
}

int main(void)
{
    td_server_config cfg = {.scene_json = scene, .log_level = TD_LOG_ERROR + 1};
    td_error e = {0};
    td_server *srv = td_server_create(&cfg, &e);
    if (!srv) {
        fprintf(stderr, "test_command_choices: %s\n", e.msg);
        return 1;
    }
    const srv_command *cmd = srv_command_find("record");
    CHECK(cmd != NULL, "no record command");
    const srv_arg *action = NULL;
    for (const srv_arg *a = cmd ? cmd->args : NULL; a && a->name; a++)
        if (strcmp(a->name, "action") == 0)
            action = a;
    CHECK(action && action->required && action->choices, "record's action: required, with choices");
    int n_choices = 0;
    for (const char *const *c = action ? action->choices : NULL; c && *c; c++, n_choices++) {
        srv_rpc_error err;
        /* start without "file" stops at its own check (invalid params), writing nothing */
        int rc = call_record(srv, *c, &err);
        CHECK(rc == 0 || err.code != JR_INTERNAL_ERROR, "action %s has no branch: %s", *c,
              err.message);
    }
    CHECK(n_choices == 3, "record's action has %d choices; this test knows start, stop, status",
          n_choices);

    /* the dispatcher: the spec's list, invalid params */
    const char *req = "{\"jsonrpc\": \"2.0\", \"id\": 1, \"method\": \"record\", "
                      "\"params\": {\"action\": \"pause\"}}";
    char *reply = td_server_handle_frame(srv, req, strlen(req));
    cJSON *doc = reply ? cJSON_Parse(reply) : NULL;
    const cJSON *error = cJSON_GetObjectItemCaseSensitive(doc, "error");
    const cJSON *code = cJSON_GetObjectItemCaseSensitive(error, "code");
    const cJSON *msg = cJSON_GetObjectItemCaseSensitive(error, "message");
    CHECK(cJSON_IsNumber(code) && code->valueint == JR_INVALID_PARAMS, "dispatcher: %s",
          reply ? reply : "(no reply)");
    CHECK(cJSON_IsString(msg) &&
              strstr(msg->valuestring, "\"action\" must be one of start, stop, status (got \"pause\")"),
          "dispatcher's message: %s", reply ? reply : "(no reply)");
    cJSON_Delete(doc);
    free(reply);

    /* past the dispatcher: an internal error naming the action */
    srv_rpc_error err;
    int rc = call_record(srv, "pause", &err);
    CHECK(rc == -1 && err.code == JR_INTERNAL_ERROR && strstr(err.message, "\"pause\""),
          "an action without a branch: rc %d, code %d, %s", rc, err.code, err.message);

    td_server_free(srv);
    return check_summary("command choices");
}
