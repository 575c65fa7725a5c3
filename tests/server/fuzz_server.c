/*
 * Fuzz target for the server's request parser and dispatcher.
 *
 * Each input is split at newlines; every line is handed to the server as one
 * request frame (td_server_handle_frame), and the simulation is advanced a
 * few steps after each, so sequences of commands are explored too. No
 * sockets: replies are checked to be valid JSON and freed.
 *
 * With -DTISSUED_LIBFUZZER it is a libFuzzer target (tests/server/fuzz_short.sh
 * builds and runs it with clang); without, main() replays the files named on
 * the command line (and every prefix of each), which the meson suite runs.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cjson/cJSON.h>

#include "server.h"

static const char *scene =
    "{\"tissue\": {\"cells\": 16, \"seed\": 5, \"prepare\": {\"time\": 0, \"relax_time\": 0}},"
    " \"protocol\": [{\"for\": {\"time\": 1e9}}]}";

static td_server *server(void)
{
    static td_server *srv = NULL;
    if (srv && td_server_stop_requested(srv)) {
        td_server_free(srv);
        srv = NULL;
    }
    if (!srv) {
        td_server_config cfg = {.scene_json = scene, .log_level = TD_LOG_ERROR + 1, .max_reset_cells = 64};
        td_error err = {0};
        srv = td_server_create(&cfg, &err);
        if (!srv) {
            fprintf(stderr, "fuzz_server: %s\n", err.msg);
            abort();
        }
    }
    return srv;
}

static void one_frame(const char *data, size_t len)
{
    td_server *srv = server();
    char *reply = td_server_handle_frame(srv, data, len);
    if (reply) {
        cJSON *doc = cJSON_Parse(reply);
        if (!doc || !(cJSON_IsObject(doc) || cJSON_IsArray(doc))) {
            fprintf(stderr, "fuzz_server: reply is not a JSON object or array: %s\n", reply);
            abort();
        }
        cJSON_Delete(doc);
        free(reply);
    }
    td_server_advance(srv, 20);
}

int LLVMFuzzerTestOneInput(const unsigned char *data, size_t size);
int LLVMFuzzerTestOneInput(const unsigned char *data, size_t size)
{
    const char *p = (const char *)data, *end = p + size;
    while (p < end) {
        const char *nl = memchr(p, '\n', (size_t)(end - p));
        size_t len = nl ? (size_t)(nl - p) : (size_t)(end - p);
        one_frame(p, len);
        p += len + (nl ? 1 : 0);
    }
    return 0;
}

#ifndef TISSUED_LIBFUZZER
#include "fuzz_replay.h"
int main(int argc, char **argv)
{
    return fuzz_replay_main("fuzz_server", argc, argv);
}
#endif
