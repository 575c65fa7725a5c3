/*
 * Hostile file handling through the server's record / checkpoint / reset, in
 * process (issue 13's findings): every case here wrote outside the data
 * directory, destroyed a file or leaked one before the exclusive temporaries.
 *   - a link planted at a checkpoint's old temporary name (NAME.tmp) leads nowhere,
 *     and a file there is left alone;
 *   - record/checkpoint with overwrite replace a hard-linked file, never truncate it;
 *   - a checkpoint (or a second record) onto the file being recorded is refused;
 *   - failed record/checkpoint calls leave no file behind;
 *   - reset's scene_file is confined to the data directory and its content never
 *     comes back in an error;
 *   - errors never show the data directory's absolute path.
 */
#define _XOPEN_SOURCE 700
#include <dirent.h>
#include <hdf5.h>
#include <limits.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cjson/cJSON.h>

#include "check.h"
#include "server.h"
#include "server_call.h"

static char root[64], dir[96], outside[96];

static const char *scene_json =
    "{\"tissue\": {\"cells\": 36, \"seed\": 9, \"prepare\": {\"time\": 0.2, \"relax_time\": 0}},"
    " \"protocol\": [{\"for\": {\"time\": 1e9}}], \"observe\": {\"every\": 10}}";

static void expect_ok(td_server *srv, const char *method, const char *params)
{
    cJSON *r = call(srv, method, params);
    CHECK(r && cJSON_GetObjectItem(r, "result"), "%s %s: %s", method, params, error_msg(r));
    cJSON_Delete(r);
}

/* An error whose message holds `why` and never the data directory's absolute path. */
static void expect_error(td_server *srv, const char *method, const char *params, const char *why)
{
    cJSON *r = call(srv, method, params);
    CHECK(r && cJSON_GetObjectItem(r, "error"), "%s %s: accepted", method, params);
    CHECK(strstr(error_msg(r), why) != NULL, "%s %s: message '%s' lacks '%s'", method, params,
          error_msg(r), why);
    /* (a client that named an absolute path may see it quoted back, nothing else) */
    CHECK(strstr(params, root) || strstr(error_msg(r), root) == NULL,
          "%s %s: message '%s' shows the absolute path", method, params, error_msg(r));
    fprintf(stderr, "%-10s %-50s -> %s\n", method, params, error_msg(r));
    cJSON_Delete(r);
}

static void write_text(const char *path, const char *text)
{
    FILE *f = fopen(path, "w");
    CHECK(f != NULL, "cannot write %s", path);
    if (f) {
        fputs(text, f);
        fclose(f);
    }
}

static bool has_text(const char *path, const char *text)
{
    char buf[256] = "";
    FILE *f = fopen(path, "r");
    if (!f)
        return false;
    size_t n = fread(buf, 1, sizeof buf - 1, f);
    buf[n] = '\0';
    fclose(f);
    return strcmp(buf, text) == 0;
}

static const char *in(const char *d, const char *name)
{
    static char b[8][256];
    static int k;
    k = (k + 1) % 8;
    snprintf(b[k], sizeof b[k], "%s/%s", d, name);
    return b[k];
}

static bool is_hdf5(const char *path)
{
    return H5Fis_hdf5(path) > 0;
}

/* Files in the data dir whose name contains `part` (temporaries, leftovers). */
static int count_named(const char *part)
{
    int n = 0;
    DIR *d = opendir(dir);
    for (struct dirent *e; d && (e = readdir(d));)
        if (strstr(e->d_name, part)) {
            fprintf(stderr, "  found %s\n", e->d_name);
            n++;
        }
    if (d)
        closedir(d);
    return n;
}

static double result_number(cJSON *r, const char *name)
{
    cJSON *res = cJSON_GetObjectItem(r, "result");
    cJSON *v = res ? cJSON_GetObjectItem(res, name) : NULL;
    return cJSON_IsNumber(v) ? v->valuedouble : -1;
}

int main(void)
{
    snprintf(root, sizeof root, "/tmp/td_files_XXXXXX");
    if (!mkdtemp(root))
        return 1;
    snprintf(dir, sizeof dir, "%s/data", root);
    snprintf(outside, sizeof outside, "%s/outside", root);
    mkdir(dir, 0755);
    mkdir(outside, 0755);

    td_server *srv = make_data_server(scene_json, dir);
    if (!srv)
        return 1;

    /* 3: a link at the old temporary name leads nowhere; a file there is not destroyed */
    write_text(in(outside, "victim"), "precious");
    CHECK(symlink(in(outside, "victim"), in(dir, "c.h5.tmp")) == 0, "symlink");
    expect_ok(srv, "checkpoint", "{\"file\": \"c.h5\"}");
    CHECK(has_text(in(outside, "victim"), "precious"), "the checkpoint wrote through c.h5.tmp");
    CHECK(is_hdf5(in(dir, "c.h5")), "c.h5 is not a checkpoint");
    write_text(in(dir, "notes.h5.tmp"), "my notes");
    expect_ok(srv, "checkpoint", "{\"file\": \"notes.h5\"}");
    CHECK(has_text(in(dir, "notes.h5.tmp"), "my notes"), "notes.h5.tmp was destroyed");

    /* 7: overwrite through a hard link replaces the name, the other file keeps its bytes */
    write_text(in(outside, "hard"), "keep me");
    CHECK(link(in(outside, "hard"), in(dir, "h.h5")) == 0, "link");
    expect_ok(srv, "record", "{\"action\": \"start\", \"file\": \"h.h5\", \"overwrite\": true}");
    expect_ok(srv, "record", "{\"action\": \"stop\"}");
    CHECK(has_text(in(outside, "hard"), "keep me"), "record truncated a hard-linked file");
    CHECK(is_hdf5(in(dir, "h.h5")), "h.h5 is not a recording");
    write_text(in(outside, "hard2"), "keep me too");
    CHECK(link(in(outside, "hard2"), in(dir, "k.h5")) == 0, "link");
    expect_ok(srv, "checkpoint", "{\"file\": \"k.h5\", \"overwrite\": true}");
    CHECK(has_text(in(outside, "hard2"), "keep me too"), "checkpoint changed a hard-linked file");

    /* 6: a checkpoint over the file being recorded is refused; the recording survives */
    expect_ok(srv, "record", "{\"action\": \"start\", \"file\": \"run.h5\", \"every\": 10}");
    expect_ok(srv, "step", "{\"n\": 200}");
    td_server_advance(srv, 200);
    expect_error(srv, "checkpoint", "{\"file\": \"run.h5\", \"overwrite\": true}", "being recorded");
    expect_error(srv, "checkpoint", "{\"file\": \"./run.h5\", \"overwrite\": true}", "being recorded");
    cJSON *r = call(srv, "record", "{\"action\": \"stop\"}");
    CHECK(result_number(r, "samples") == 21, "samples %g (want 21)", result_number(r, "samples"));
    cJSON_Delete(r);
    CHECK(is_hdf5(in(dir, "run.h5")), "run.h5 was replaced");

    /* 8: failed calls leave nothing (here: the file-size limit makes writing fail) */
    struct rlimit old, small;
    getrlimit(RLIMIT_FSIZE, &old);
    small.rlim_cur = 2048;
    small.rlim_max = old.rlim_max;
    signal(SIGXFSZ, SIG_IGN);
    CHECK(setrlimit(RLIMIT_FSIZE, &small) == 0, "setrlimit");
    expect_error(srv, "record", "{\"action\": \"start\", \"file\": \"full.h5\"}", "full.h5");
    expect_error(srv, "checkpoint", "{\"file\": \"fullc.h5\"}", "fullc.h5");
    setrlimit(RLIMIT_FSIZE, &old);
    CHECK(access(in(dir, "full.h5"), F_OK) != 0, "a failed record left full.h5");
    CHECK(access(in(dir, "fullc.h5"), F_OK) != 0, "a failed checkpoint left fullc.h5");
    CHECK(count_named("full") == 0, "a failed call left a temporary file");
    /* the name is free afterwards */
    expect_ok(srv, "record", "{\"action\": \"start\", \"file\": \"full.h5\"}");
    expect_ok(srv, "record", "{\"action\": \"stop\"}");

    /* 5: reset's scene_file stays in the data directory, and its content is not echoed */
    write_text(in(outside, "secret.json"), "{\"tissue\": \"hunter2\"}");
    char p[512];
    snprintf(p, sizeof p, "{\"scene_file\": \"%s\"}", in(outside, "secret.json"));
    expect_error(srv, "reset", p, "absolute");
    expect_error(srv, "reset", "{\"scene_file\": \"../outside/secret.json\"}", "'..'");
    CHECK(symlink(in(outside, "secret.json"), in(dir, "s.json")) == 0, "symlink");
    expect_error(srv, "reset", "{\"scene_file\": \"s.json\"}", "symbolic link");
    write_text(in(dir, "bad.json"), "{\"tissue\": \"hunter2\"}");
    r = call(srv, "reset", "{\"scene_file\": \"bad.json\"}");
    CHECK(cJSON_GetObjectItem(r, "error") && !strstr(error_msg(r), "hunter2"),
          "reset echoed the file: %s", error_msg(r));
    fprintf(stderr, "reset bad.json -> %s\n", error_msg(r));
    cJSON_Delete(r);
    write_text(in(dir, "good.json"), "{\"tissue\": {\"cells\": 16, \"prepare\": {\"time\": 0}}}");
    expect_ok(srv, "reset", "{\"scene_file\": \"good.json\"}");
    expect_error(srv, "reset", "{\"scene_file\": \"missing.json\"}", "no such file");

    td_server_free(srv);
    char cmd[200];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", root);
    if (system(cmd) != 0)
        fprintf(stderr, "could not remove %s\n", root);
    return check_summary("server files");
}
