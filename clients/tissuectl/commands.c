/* The subcommands: each builds params, makes one call (watch: a stream), prints. */
#include "ctl.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

bool ctl_wants_help(const ctl_command *cmd, int argc, char **argv)
{
    for (int i = 1; i < argc; i++)
        if (strcmp(argv[i], "--help") == 0 || strcmp(argv[i], "-h") == 0) {
            printf("usage: tissuectl [OPTIONS] %s\n%s\n%s", cmd->usage, cmd->summary, cmd->help);
            return true;
        }
    return false;
}

int ctl_usage_error(const ctl_command *cmd, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "tissuectl %s: ", cmd->name);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fprintf(stderr, "\nusage: tissuectl [OPTIONS] %s  (tissuectl %s --help)\n", cmd->usage, cmd->name);
    return CTL_USAGE;
}

static const ctl_command *self(const char *name)
{
    int n;
    const ctl_command *t = ctl_commands(&n);
    for (int i = 0; i < n; i++)
        if (strcmp(t[i].name, name) == 0)
            return &t[i];
    return NULL;
}

/* Print a result: --json as JSON, else with the given printer (NULL: key/value lines). */
static int finish(ctl *c, cJSON *result, void (*human)(const cJSON *))
{
    if (c->json)
        ctl_print_json(result);
    else if (human)
        human(result);
    else
        ctl_print_object(result, "");
    cJSON_Delete(result);
    return CTL_OK;
}

/* A command-line value: a JSON literal (number, true/false, null, [..], {..}, "..") or a bare string. */
static cJSON *parse_value(const char *s)
{
    cJSON *v = cJSON_Parse(s);
    if (v)
        return v;
    return cJSON_CreateString(s);
}

static bool parse_int(const char *s, double *out)
{
    char *end;
    errno = 0;
    double v = strtod(s, &end);
    if (errno || end == s || *end || v != floor(v) || !isfinite(v))
        return false;
    *out = v;
    return true;
}

/* ---- simple commands ---- */

static int cmd_status(ctl *c, int argc, char **argv)
{
    if (argc > 1)
        return ctl_usage_error(self("status"), "takes no arguments");
    cJSON *r;
    int rc = ctl_call(c, "status", NULL, -1, &r);
    return rc ? rc : finish(c, r, ctl_print_status);
}

static int cmd_hello(ctl *c, int argc, char **argv)
{
    if (argc > 1)
        return ctl_usage_error(self("hello"), "takes no arguments");
    cJSON *r;
    int rc = ctl_call(c, "hello", NULL, -1, &r);
    return rc ? rc : finish(c, r, NULL);
}

static void print_server_help(const cJSON *r)
{
    const cJSON *one = cJSON_GetObjectItemCaseSensitive(r, "command");
    const cJSON *cmds = cJSON_GetObjectItemCaseSensitive(r, "commands");
    if (one) {
        printf("%s: %s\n", cJSON_GetObjectItemCaseSensitive(one, "name")->valuestring,
               cJSON_GetObjectItemCaseSensitive(one, "help")->valuestring);
        const cJSON *role = cJSON_GetObjectItemCaseSensitive(one, "role");
        const cJSON *defers = cJSON_GetObjectItemCaseSensitive(one, "defers");
        printf("  role: %s; reply: %s\n", cJSON_IsString(role) ? role->valuestring : "?",
               cJSON_IsString(defers) && strcmp(defers->valuestring, "with_wait") == 0
                   ? "when done if wait is true"
                   : cJSON_IsString(defers) && strcmp(defers->valuestring, "always") == 0 ? "when done"
                                                                                          : "at once");
        const cJSON *ps = cJSON_GetObjectItemCaseSensitive(one, "params");
        for (const cJSON *p = ps ? ps->child : NULL; p; p = p->next) {
            /* the accepted values: a range for numbers, the choices for words */
            char accepts[160] = "";
            const cJSON *mn = cJSON_GetObjectItemCaseSensitive(p, "min");
            const cJSON *mx = cJSON_GetObjectItemCaseSensitive(p, "max");
            const cJSON *ch = cJSON_GetObjectItemCaseSensitive(p, "choices");
            if (cJSON_IsNumber(mn) && cJSON_IsNumber(mx))
                snprintf(accepts, sizeof accepts, "[%g, %g] ", mn->valuedouble, mx->valuedouble);
            for (const cJSON *w = ch ? ch->child : NULL; w; w = w->next)
                if (cJSON_IsString(w))
                    snprintf(accepts + strlen(accepts), sizeof accepts - strlen(accepts), "%s%s",
                             w->valuestring, w->next ? "|" : " ");
            printf("  %-14s %-8s %s%s%s\n", cJSON_GetObjectItemCaseSensitive(p, "name")->valuestring,
                   cJSON_GetObjectItemCaseSensitive(p, "type")->valuestring,
                   cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(p, "required")) ? "(required) " : "",
                   accepts, cJSON_GetObjectItemCaseSensitive(p, "help")->valuestring);
        }
        const cJSON *note = cJSON_GetObjectItemCaseSensitive(one, "params_note");
        if (cJSON_IsString(note))
            printf("  params: %s\n", note->valuestring);
        return;
    }
    printf("server commands:\n");
    for (const cJSON *m = cmds ? cmds->child : NULL; m; m = m->next)
        printf("  %-10s %s\n", cJSON_GetObjectItemCaseSensitive(m, "name")->valuestring,
               cJSON_GetObjectItemCaseSensitive(m, "help")->valuestring);
    const cJSON *ps = cJSON_GetObjectItemCaseSensitive(r, "parameters");
    printf("parameters (live ones can be set):\n");
    for (const cJSON *p = ps ? ps->child : NULL; p; p = p->next) {
        const cJSON *mn = cJSON_GetObjectItemCaseSensitive(p, "min");
        const cJSON *mx = cJSON_GetObjectItemCaseSensitive(p, "max");
        char range[96] = "";
        if (cJSON_IsNumber(mn) && cJSON_IsNumber(mx))
            snprintf(range, sizeof range, "[%g, %g]", mn->valuedouble, mx->valuedouble);
        printf("  %-20s %-5s %-18s %s\n", cJSON_GetObjectItemCaseSensitive(p, "name")->valuestring,
               cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(p, "live")) ? "live" : "fixed", range,
               cJSON_GetObjectItemCaseSensitive(p, "doc")->valuestring);
    }
}

static int cmd_server_help(ctl *c, int argc, char **argv)
{
    if (argc > 2)
        return ctl_usage_error(self("server-help"), "takes at most one command name");
    cJSON *params = NULL;
    if (argc == 2) {
        params = cJSON_CreateObject();
        cJSON_AddStringToObject(params, "command", argv[1]);
    }
    cJSON *r;
    int rc = ctl_call(c, "help", params, -1, &r);
    return rc ? rc : finish(c, r, print_server_help);
}

static int cmd_get(ctl *c, int argc, char **argv)
{
    cJSON *params = NULL;
    if (argc > 1) {
        params = cJSON_CreateObject();
        cJSON *names = cJSON_AddArrayToObject(params, "names");
        for (int i = 1; i < argc; i++)
            cJSON_AddItemToArray(names, cJSON_CreateString(argv[i]));
    }
    cJSON *r;
    int rc = ctl_call(c, "get", params, -1, &r);
    if (rc)
        return rc;
    if (c->json)
        return finish(c, r, NULL);
    const cJSON *p = cJSON_GetObjectItemCaseSensitive(r, "params");
    const cJSON *f = cJSON_GetObjectItemCaseSensitive(r, "fixed");
    cJSON *flat = cJSON_CreateObject();
    for (const cJSON *m = p ? p->child : NULL; m; m = m->next)
        cJSON_AddItemToObject(flat, m->string, cJSON_Duplicate(m, 1));
    for (const cJSON *m = f ? f->child : NULL; m; m = m->next)
        cJSON_AddItemToObject(flat, m->string, cJSON_Duplicate(m, 1));
    ctl_print_object(flat, "");
    cJSON_Delete(flat);
    cJSON_Delete(r);
    return CTL_OK;
}

static int cmd_set(ctl *c, int argc, char **argv)
{
    const ctl_command *me = self("set");
    if (argc < 2)
        return ctl_usage_error(me, "needs at least one NAME=VALUE");
    cJSON *params = cJSON_CreateObject();
    for (int i = 1; i < argc; i++) {
        const char *eq = strchr(argv[i], '=');
        if (!eq || eq == argv[i] || !eq[1]) {
            cJSON_Delete(params);
            return ctl_usage_error(me, "\"%s\" is not NAME=VALUE", argv[i]);
        }
        char name[128];
        size_t n = (size_t)(eq - argv[i]);
        if (n >= sizeof name) {
            cJSON_Delete(params);
            return ctl_usage_error(me, "parameter name too long");
        }
        memcpy(name, argv[i], n);
        name[n] = '\0';
        if (cJSON_GetObjectItemCaseSensitive(params, name)) {
            cJSON_Delete(params);
            return ctl_usage_error(me, "%s given twice", name);
        }
        cJSON_AddItemToObject(params, name, parse_value(eq + 1));
    }
    cJSON *r;
    int rc = ctl_call(c, "set", params, -1, &r);
    if (rc)
        return rc;
    if (c->json)
        return finish(c, r, NULL);
    const cJSON *ch = cJSON_GetObjectItemCaseSensitive(r, "changed");
    const cJSON *prev = cJSON_GetObjectItemCaseSensitive(r, "previous");
    const cJSON *at = cJSON_GetObjectItemCaseSensitive(r, "applied_at_step");
    for (const cJSON *m = ch ? ch->child : NULL; m; m = m->next) {
        char *a = cJSON_PrintUnformatted(cJSON_GetObjectItemCaseSensitive(prev, m->string));
        char *b = cJSON_PrintUnformatted(m);
        printf("%s: %s -> %s\n", m->string, a ? a : "?", b ? b : "?");
        free(a);
        free(b);
    }
    printf("from step %.0f\n", cJSON_IsNumber(at) ? at->valuedouble : -1.0);
    cJSON_Delete(r);
    return CTL_OK;
}

static void print_state_line(const cJSON *r)
{
    const cJSON *st = cJSON_GetObjectItemCaseSensitive(r, "state");
    const cJSON *reached = cJSON_GetObjectItemCaseSensitive(r, "reached");
    printf("%s%sstep %.0f  time %.6g  strain %.6g\n", cJSON_IsString(st) ? st->valuestring : "",
           cJSON_IsString(st) ? "  " : "",
           cJSON_GetNumberValue(cJSON_GetObjectItemCaseSensitive(r, "step")),
           cJSON_GetNumberValue(cJSON_GetObjectItemCaseSensitive(r, "time")),
           cJSON_GetNumberValue(cJSON_GetObjectItemCaseSensitive(r, "strain")));
    if (cJSON_IsBool(reached))
        printf("%s\n", cJSON_IsTrue(reached) ? "goal reached, paused" : "running towards the goal");
}

static int simple(ctl *c, const char *name, int argc)
{
    if (argc > 1)
        return ctl_usage_error(self(name), "takes no arguments");
    cJSON *r;
    int rc = ctl_call(c, name, NULL, -1, &r);
    return rc ? rc : finish(c, r, print_state_line);
}

static int cmd_pause(ctl *c, int argc, char **argv) { return simple(c, "pause", argc); }
static int cmd_resume(ctl *c, int argc, char **argv) { return simple(c, "resume", argc); }
static int cmd_shutdown(ctl *c, int argc, char **argv) { return simple(c, "shutdown", argc); }

/* --wait: the reply comes when the goal is reached, so no timeout unless one was given. */
static double wait_timeout(const ctl *c, bool wait)
{
    return wait ? (c->timeout_given ? c->timeout_s : 0) : -1;
}

static int cmd_step(ctl *c, int argc, char **argv)
{
    const ctl_command *me = self("step");
    bool wait = false;
    double n = 1;
    bool have_n = false;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--wait") == 0 || strcmp(argv[i], "-w") == 0)
            wait = true;
        else if (!have_n && parse_int(argv[i], &n) && n >= 1)
            have_n = true;
        else
            return ctl_usage_error(me, "unexpected argument \"%s\" (N must be an integer >= 1)", argv[i]);
    }
    cJSON *params = cJSON_CreateObject();
    cJSON_AddNumberToObject(params, "n", n);
    if (wait)
        cJSON_AddBoolToObject(params, "wait", true);
    cJSON *r;
    int rc = ctl_call(c, "step", params, wait_timeout(c, wait), &r);
    return rc ? rc : finish(c, r, print_state_line);
}

static int cmd_run_until(ctl *c, int argc, char **argv)
{
    const ctl_command *me = self("run-until");
    bool wait = false;
    cJSON *params = cJSON_CreateObject();
    int targets = 0;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--wait") == 0 || strcmp(argv[i], "-w") == 0) {
            wait = true;
            continue;
        }
        const char *eq = strchr(argv[i], '=');
        char *end = NULL;
        double v = eq ? strtod(eq + 1, &end) : 0;
        bool ok = eq && end != eq + 1 && !*end;
        size_t kl = eq ? (size_t)(eq - argv[i]) : 0;
        const char *keys[] = {"time", "strain", "steps"};
        int k = -1;
        for (int j = 0; ok && j < 3; j++)
            if (kl == strlen(keys[j]) && strncmp(argv[i], keys[j], kl) == 0)
                k = j;
        if (k < 0) {
            cJSON_Delete(params);
            return ctl_usage_error(me, "\"%s\" is not time=T, strain=S or steps=N", argv[i]);
        }
        cJSON_AddNumberToObject(params, keys[k], v);
        targets++;
    }
    if (targets != 1) {
        cJSON_Delete(params);
        return ctl_usage_error(me, "give exactly one of time=T, strain=S, steps=N");
    }
    if (wait)
        cJSON_AddBoolToObject(params, "wait", true);
    cJSON *r;
    int rc = ctl_call(c, "run_until", params, wait_timeout(c, wait), &r);
    return rc ? rc : finish(c, r, print_state_line);
}

/* run-for: run-until with the target computed from the status now (steps: the step command). */
static int cmd_run_for(ctl *c, int argc, char **argv)
{
    const ctl_command *me = self("run-for");
    bool wait = false;
    const char *key = NULL;
    double amount = 0;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--wait") == 0 || strcmp(argv[i], "-w") == 0) {
            wait = true;
            continue;
        }
        const char *eq = strchr(argv[i], '=');
        char *end = NULL;
        double v = eq ? strtod(eq + 1, &end) : 0;
        size_t kl = eq ? (size_t)(eq - argv[i]) : 0;
        const char *k = NULL;
        if (eq && end != eq + 1 && !*end && isfinite(v) && v > 0) {
            if (kl == 4 && strncmp(argv[i], "time", 4) == 0)
                k = "time";
            else if (kl == 6 && strncmp(argv[i], "strain", 6) == 0)
                k = "strain";
            else if (kl == 5 && strncmp(argv[i], "steps", 5) == 0 && v == floor(v))
                k = "steps";
        }
        if (!k || key)
            return ctl_usage_error(me, key ? "give exactly one of time=T, strain=S, steps=N"
                                           : "\"%s\" is not time=T, strain=S or steps=N (> 0)", argv[i]);
        key = k;
        amount = v;
    }
    if (!key)
        return ctl_usage_error(me, "give one of time=T, strain=S, steps=N");
    cJSON *params = cJSON_CreateObject();
    const char *method = "run_until";
    if (strcmp(key, "steps") == 0) {
        method = "step";
        cJSON_AddNumberToObject(params, "n", amount);
    } else {
        cJSON *st;
        int rc = ctl_call(c, "status", NULL, -1, &st);
        if (rc) {
            cJSON_Delete(params);
            return rc;
        }
        double now = cJSON_GetNumberValue(cJSON_GetObjectItemCaseSensitive(st, strcmp(key, "time") == 0 ? "time" : "strain"));
        double rate = cJSON_GetNumberValue(cJSON_GetObjectItemCaseSensitive(cJSON_GetObjectItemCaseSensitive(st, "params"), "shear_rate"));
        cJSON_Delete(st);
        double target = now + ((strcmp(key, "strain") == 0 && rate < 0) ? -amount : amount);
        cJSON_AddNumberToObject(params, key, target);
    }
    if (wait)
        cJSON_AddBoolToObject(params, "wait", true);
    cJSON *r;
    int rc = ctl_call(c, method, params, wait_timeout(c, wait), &r);
    return rc ? rc : finish(c, r, print_state_line);
}

/* ---- protocol ---- */

static void print_protocol(const cJSON *r)
{
    const cJSON *p = cJSON_GetObjectItemCaseSensitive(r, "protocol");
    if (!p)
        p = r;
    if (cJSON_GetObjectItemCaseSensitive(r, "cleared")) {
        printf("%s\n", cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(r, "cleared")) ? "protocol cleared"
                                                                                   : "no protocol was loaded");
        return;
    }
    if (!cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(p, "loaded"))) {
        printf("no protocol loaded\n");
        return;
    }
    printf("protocol: %.0f stage(s), in stage %.0f%s, %.0f steps left\n",
           cJSON_GetNumberValue(cJSON_GetObjectItemCaseSensitive(p, "n_stages")),
           cJSON_GetNumberValue(cJSON_GetObjectItemCaseSensitive(p, "stage")),
           cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(p, "active")) ? "" : " (finished)",
           cJSON_GetNumberValue(cJSON_GetObjectItemCaseSensitive(p, "steps_left")));
    const cJSON *st = cJSON_GetObjectItemCaseSensitive(p, "stages");
    int i = 0;
    for (const cJSON *s = st ? st->child : NULL; s; s = s->next, i++) {
        char *t = cJSON_PrintUnformatted(s);
        printf("  [%d] %s\n", i, t ? t : "?");
        free(t);
    }
}

/* The stages in a file: a JSON array, {"stages": [...]}, or a scene with "protocol". */
static cJSON *load_stages(const char *path, int *rc)
{
    char *text = ctl_read_file(path);
    if (!text) {
        *rc = CTL_FILE_ERROR;
        return NULL;
    }
    const char *errp = NULL;
    cJSON *doc = cJSON_ParseWithOpts(text, &errp, 1);
    if (!doc) {
        long off = errp ? (long)(errp - text) : -1;
        fprintf(stderr, "tissuectl: %s is not valid JSON (near byte %ld)\n", path, off);
        free(text);
        *rc = CTL_FILE_ERROR;
        return NULL;
    }
    free(text);
    if (cJSON_IsArray(doc))
        return doc;
    cJSON *st = cJSON_IsObject(doc) ? cJSON_DetachItemFromObjectCaseSensitive(doc, "stages") : NULL;
    if (!st && cJSON_IsObject(doc))
        st = cJSON_DetachItemFromObjectCaseSensitive(doc, "protocol");
    cJSON_Delete(doc);
    if (!cJSON_IsArray(st)) {
        cJSON_Delete(st);
        fprintf(stderr, "tissuectl: %s: expected a list of stages, {\"stages\": [...]} or a scene with "
                        "\"protocol\"\n", path);
        *rc = CTL_FILE_ERROR;
        return NULL;
    }
    return st;
}

static int cmd_protocol(ctl *c, int argc, char **argv)
{
    const ctl_command *me = self("protocol");
    if (argc < 2)
        return ctl_usage_error(me, "needs an action: load FILE, get or clear");
    const char *action = argv[1];
    cJSON *params = cJSON_CreateObject();
    if (strcmp(action, "load") == 0) {
        const char *file = NULL;
        bool replace = false, pae = false;
        for (int i = 2; i < argc; i++) {
            if (strcmp(argv[i], "--replace") == 0)
                replace = true;
            else if (strcmp(argv[i], "--pause-at-end") == 0)
                pae = true;
            else if (!file)
                file = argv[i];
            else {
                cJSON_Delete(params);
                return ctl_usage_error(me, "unexpected argument \"%s\"", argv[i]);
            }
        }
        if (!file) {
            cJSON_Delete(params);
            return ctl_usage_error(me, "load needs a FILE (\"-\" for stdin)");
        }
        int rc = CTL_OK;
        cJSON *stages = load_stages(file, &rc);
        if (!stages) {
            cJSON_Delete(params);
            return rc;
        }
        cJSON_AddStringToObject(params, "action", replace ? "replace" : "load");
        cJSON_AddItemToObject(params, "stages", stages);
        if (pae)
            cJSON_AddBoolToObject(params, "pause_at_end", true);
    } else if (strcmp(action, "get") == 0 || strcmp(action, "clear") == 0) {
        if (argc > 2) {
            cJSON_Delete(params);
            return ctl_usage_error(me, "%s takes no arguments", action);
        }
        cJSON_AddStringToObject(params, "action", action);
    } else {
        cJSON_Delete(params);
        return ctl_usage_error(me, "unknown action \"%s\" (load, get, clear)", action);
    }
    cJSON *r;
    int rc = ctl_call(c, "protocol", params, -1, &r);
    return rc ? rc : finish(c, r, print_protocol);
}

/* ---- snapshot, checkpoint, reset, stream, call ---- */

static int cmd_snapshot(ctl *c, int argc, char **argv)
{
    const ctl_command *me = self("snapshot");
    const char *out = NULL;
    bool arrays = true;
    for (int i = 1; i < argc; i++) {
        if ((strcmp(argv[i], "-o") == 0 || strcmp(argv[i], "--output") == 0) && i + 1 < argc)
            out = argv[++i];
        else if (strcmp(argv[i], "--no-arrays") == 0)
            arrays = false;
        else
            return ctl_usage_error(me, "unexpected argument \"%s\"", argv[i]);
    }
    cJSON *params = cJSON_CreateObject();
    cJSON_AddBoolToObject(params, "arrays", arrays && out != NULL);
    cJSON *r;
    int rc = ctl_call(c, "snapshot", params, -1, &r);
    if (rc)
        return rc;
    if (out) {
        char *text = cJSON_PrintUnformatted(r);
        FILE *f = strcmp(out, "-") == 0 ? stdout : fopen(out, "w");
        bool ok = text && f && fputs(text, f) >= 0 && fputc('\n', f) != EOF;
        if (f && f != stdout)
            ok = (fclose(f) == 0) && ok;
        free(text);
        if (!ok) {
            fprintf(stderr, "tissuectl: cannot write %s: %s\n", out, strerror(errno));
            cJSON_Delete(r);
            return CTL_FILE_ERROR;
        }
        if (strcmp(out, "-") != 0 && !c->json)
            printf("wrote %s: step %.0f, %.0f cells, %.0f vertices\n", out,
                   cJSON_GetNumberValue(cJSON_GetObjectItemCaseSensitive(r, "step")),
                   cJSON_GetNumberValue(cJSON_GetObjectItemCaseSensitive(r, "n_cells")),
                   cJSON_GetNumberValue(cJSON_GetObjectItemCaseSensitive(r, "n_vertices")));
        else if (c->json && strcmp(out, "-") != 0) {
            cJSON *o = cJSON_CreateObject();
            cJSON_AddStringToObject(o, "written", out);
            cJSON_AddNumberToObject(o, "step", cJSON_GetNumberValue(cJSON_GetObjectItemCaseSensitive(r, "step")));
            ctl_print_json(o);
            cJSON_Delete(o);
        }
        cJSON_Delete(r);
        return CTL_OK;
    }
    return finish(c, r, NULL);
}

static int cmd_checkpoint(ctl *c, int argc, char **argv)
{
    const ctl_command *me = self("checkpoint");
    const char *file = NULL;
    bool overwrite = false;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--overwrite") == 0)
            overwrite = true;
        else if (!file)
            file = argv[i];
        else
            return ctl_usage_error(me, "unexpected argument \"%s\"", argv[i]);
    }
    if (!file)
        return ctl_usage_error(me, "needs a FILE name (inside the server's data directory)");
    cJSON *params = cJSON_CreateObject();
    cJSON_AddStringToObject(params, "file", file);
    if (overwrite)
        cJSON_AddBoolToObject(params, "overwrite", true);
    cJSON *r;
    int rc = ctl_call(c, "checkpoint", params, -1, &r);
    return rc ? rc : finish(c, r, NULL);
}

static int cmd_restore(ctl *c, int argc, char **argv)
{
    const ctl_command *me = self("restore");
    if (argc != 2)
        return ctl_usage_error(me, "needs exactly one FILE");
    cJSON *params = cJSON_CreateObject();
    cJSON_AddStringToObject(params, "file", argv[1]);
    cJSON *r;
    int rc = ctl_call(c, "restore", params, -1, &r);
    return rc ? rc : finish(c, r, NULL);
}

static int cmd_record(ctl *c, int argc, char **argv)
{
    const ctl_command *me = self("record");
    if (argc < 2)
        return ctl_usage_error(me, "needs start FILE, stop or status");
    const char *action = argv[1];
    cJSON *params = cJSON_CreateObject();
    cJSON_AddStringToObject(params, "action", action);
    if (strcmp(action, "start") == 0) {
        const char *file = NULL;
        for (int i = 2; i < argc; i++) {
            double v;
            if (strcmp(argv[i], "--overwrite") == 0) {
                cJSON_AddBoolToObject(params, "overwrite", true);
            } else if (strncmp(argv[i], "every=", 6) == 0 && parse_int(argv[i] + 6, &v)) {
                cJSON_AddNumberToObject(params, "every", v);
            } else if (strncmp(argv[i], "snapshot_every=", 15) == 0 && parse_int(argv[i] + 15, &v)) {
                cJSON_AddNumberToObject(params, "snapshot_every", v);
            } else if (!file && argv[i][0] != '-' && !strchr(argv[i], '=')) {
                file = argv[i];
            } else {
                cJSON_Delete(params);
                return ctl_usage_error(me, "unexpected argument \"%s\"", argv[i]);
            }
        }
        if (!file) {
            cJSON_Delete(params);
            return ctl_usage_error(me, "start needs a FILE name");
        }
        cJSON_AddStringToObject(params, "file", file);
    } else if (strcmp(action, "stop") == 0 || strcmp(action, "status") == 0) {
        if (argc > 2) {
            cJSON_Delete(params);
            return ctl_usage_error(me, "%s takes no arguments", action);
        }
    } else {
        cJSON_Delete(params);
        return ctl_usage_error(me, "unknown action \"%s\" (start, stop, status)", action);
    }
    cJSON *r;
    int rc = ctl_call(c, "record", params, -1, &r);
    return rc ? rc : finish(c, r, NULL);
}

/* The server's present tissue and parameters as a scene (from get): what reset --cells or
   --p0 changes when no --scene is given. Preparation and protocol: the scene defaults. */
static int scene_from_server(ctl *c, cJSON **scene)
{
    cJSON *r;
    int rc = ctl_call(c, "get", NULL, -1, &r);
    if (rc)
        return rc;
    const cJSON *params = cJSON_GetObjectItemCaseSensitive(r, "params");
    const cJSON *fixed = cJSON_GetObjectItemCaseSensitive(r, "fixed");
    cJSON *sc = cJSON_CreateObject(), *tissue = cJSON_AddObjectToObject(sc, "tissue"),
          *dyn = cJSON_AddObjectToObject(sc, "dynamics");
    cJSON *lat = cJSON_AddObjectToObject(tissue, "lattice");
    cJSON_AddItemToObject(lat, "cols", cJSON_Duplicate(cJSON_GetObjectItemCaseSensitive(fixed, "cols"), 1));
    cJSON_AddItemToObject(lat, "rows", cJSON_Duplicate(cJSON_GetObjectItemCaseSensitive(fixed, "rows"), 1));
    static const char *from_fixed[] = {"bidispersity", "seed"};
    for (int k = 0; k < 2; k++)
        cJSON_AddItemToObject(tissue, from_fixed[k],
                              cJSON_Duplicate(cJSON_GetObjectItemCaseSensitive(fixed, from_fixed[k]), 1));
    for (const cJSON *p = params ? params->child : NULL; p; p = p->next) {
        bool in_tissue = strcmp(p->string, "p0") == 0 || strcmp(p->string, "kA") == 0 ||
                         strcmp(p->string, "kP") == 0;
        cJSON_AddItemToObject(in_tissue ? tissue : dyn, p->string, cJSON_Duplicate(p, 1));
    }
    cJSON_Delete(r);
    *scene = sc;
    return CTL_OK;
}

static int cmd_reset(ctl *c, int argc, char **argv)
{
    const ctl_command *me = self("reset");
    cJSON *params = cJSON_CreateObject();
    double cells = -1, p0 = -1;
    for (int i = 1; i < argc; i++) {
        double seed;
        if (strcmp(argv[i], "--scene") == 0 && i + 1 < argc) {
            char *text = ctl_read_file(argv[++i]);
            bool read_ok = text != NULL;
            cJSON *scene = text ? cJSON_Parse(text) : NULL;
            free(text);
            if (!cJSON_IsObject(scene)) {
                if (read_ok)
                    fprintf(stderr, "tissuectl: %s is not a JSON object\n", argv[i]);
                cJSON_Delete(scene);
                cJSON_Delete(params);
                return CTL_FILE_ERROR;
            }
            cJSON_AddItemToObject(params, "scene", scene);
        } else if (strcmp(argv[i], "--scene-file") == 0 && i + 1 < argc) {
            cJSON_AddStringToObject(params, "scene_file", argv[++i]);
        } else if (strcmp(argv[i], "--seed") == 0 && i + 1 < argc && parse_int(argv[i + 1], &seed) && seed >= 0) {
            cJSON_AddNumberToObject(params, "seed", seed);
            i++;
        } else if (strcmp(argv[i], "--cells") == 0 && i + 1 < argc && parse_int(argv[i + 1], &cells) && cells > 0) {
            i++;
        } else if (strcmp(argv[i], "--p0") == 0 && i + 1 < argc) {
            char *end;
            p0 = strtod(argv[++i], &end);
            if (*end || end == argv[i] || !isfinite(p0)) {
                cJSON_Delete(params);
                return ctl_usage_error(me, "--p0 needs a number, got \"%s\"", argv[i]);
            }
        } else {
            cJSON_Delete(params);
            return ctl_usage_error(me, "unexpected argument \"%s\"", argv[i]);
        }
    }
    if (cells > 0 || p0 != -1) {
        /* --cells / --p0: change them in the scene sent (the file's, else the server's own);
           the server's scene parser checks the values */
        if (cJSON_GetObjectItemCaseSensitive(params, "scene_file")) {
            cJSON_Delete(params);
            return ctl_usage_error(me, "--cells and --p0 go with --scene FILE or no scene, not --scene-file");
        }
        cJSON *scene = cJSON_DetachItemFromObjectCaseSensitive(params, "scene");
        if (!scene) {
            int rc = scene_from_server(c, &scene);
            if (rc) {
                cJSON_Delete(params);
                return rc;
            }
        }
        cJSON *tissue = cJSON_GetObjectItemCaseSensitive(scene, "tissue");
        if (!cJSON_IsObject(tissue)) {
            cJSON_DeleteItemFromObjectCaseSensitive(scene, "tissue");
            tissue = cJSON_AddObjectToObject(scene, "tissue");
        }
        if (cells > 0) {
            cJSON_DeleteItemFromObjectCaseSensitive(tissue, "lattice");
            cJSON_DeleteItemFromObjectCaseSensitive(tissue, "cells");
            cJSON_AddNumberToObject(tissue, "cells", cells);
        }
        if (p0 != -1) {
            cJSON_DeleteItemFromObjectCaseSensitive(tissue, "p0");
            cJSON_AddNumberToObject(tissue, "p0", p0);
        }
        cJSON_AddItemToObject(params, "scene", scene);
    }
    cJSON *r;
    int rc = ctl_call(c, "reset", params, -1, &r);
    return rc ? rc : finish(c, r, NULL);
}

static void print_streams(const cJSON *r)
{
    const cJSON *t = cJSON_GetObjectItemCaseSensitive(r, "topics");
    for (const cJSON *m = t ? t->child : NULL; m; m = m->next) {
        const cJSON *es = cJSON_GetObjectItemCaseSensitive(m, "every_steps");
        const cJSON *et = cJSON_GetObjectItemCaseSensitive(m, "every_time");
        char cad[64] = "on events";
        if (cJSON_IsNumber(es))
            snprintf(cad, sizeof cad, "every %.0f steps", es->valuedouble);
        else if (cJSON_IsNumber(et))
            snprintf(cad, sizeof cad, "every %g time units", et->valuedouble);
        printf("%-9s %-3s %-22s subscribers %.0f  seq %.0f\n", m->string,
               cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(m, "enabled")) ? "on" : "off", cad,
               cJSON_GetNumberValue(cJSON_GetObjectItemCaseSensitive(m, "subscribers")),
               cJSON_GetNumberValue(cJSON_GetObjectItemCaseSensitive(m, "seq")));
    }
}

static int cmd_stream(ctl *c, int argc, char **argv)
{
    const ctl_command *me = self("stream");
    cJSON *params = NULL;
    if (argc > 1) {
        params = cJSON_CreateObject();
        cJSON_AddStringToObject(params, "topic", argv[1]);
        for (int i = 2; i < argc; i++) {
            double v;
            if (strcmp(argv[i], "on") == 0 || strcmp(argv[i], "off") == 0) {
                cJSON_AddBoolToObject(params, "enabled", strcmp(argv[i], "on") == 0);
            } else if (strncmp(argv[i], "every_steps=", 12) == 0 && parse_int(argv[i] + 12, &v)) {
                cJSON_AddNumberToObject(params, "every_steps", v);
            } else if (strncmp(argv[i], "every_time=", 11) == 0) {
                char *end;
                double t = strtod(argv[i] + 11, &end);
                if (*end || end == argv[i] + 11) {
                    cJSON_Delete(params);
                    return ctl_usage_error(me, "bad every_time \"%s\"", argv[i] + 11);
                }
                cJSON_AddNumberToObject(params, "every_time", t);
            } else {
                cJSON_Delete(params);
                return ctl_usage_error(me, "unexpected argument \"%s\"", argv[i]);
            }
        }
    }
    cJSON *r;
    int rc = ctl_call(c, "stream", params, -1, &r);
    return rc ? rc : finish(c, r, print_streams);
}

/* After a refused `call`: when the server has no command by that name, list the ones it has
   (from its help, so the names are always the server's own). */
static void hint_commands(ctl *c, const char *method)
{
    cJSON *r;
    if (ctl_call(c, "help", NULL, -1, &r) != CTL_OK)
        return;
    const cJSON *cmds = cJSON_GetObjectItemCaseSensitive(r, "commands");
    bool known = false;
    for (const cJSON *m = cmds ? cmds->child : NULL; m; m = m->next)
        known = known || strcmp(cJSON_GetObjectItemCaseSensitive(m, "name")->valuestring, method) == 0;
    if (!known) {
        fprintf(stderr, "tissuectl: the server's commands:");
        for (const cJSON *m = cmds ? cmds->child : NULL; m; m = m->next)
            fprintf(stderr, " %s", cJSON_GetObjectItemCaseSensitive(m, "name")->valuestring);
        fprintf(stderr, " (tissuectl server-help METHOD: its params)\n");
    }
    cJSON_Delete(r);
}

static int cmd_call(ctl *c, int argc, char **argv)
{
    const ctl_command *me = self("call");
    if (argc < 2 || argc > 3)
        return ctl_usage_error(me, "needs METHOD and optionally PARAMS as a JSON object");
    cJSON *params = NULL;
    if (argc == 3) {
        params = cJSON_Parse(argv[2]);
        if (!params)
            return ctl_usage_error(me, "PARAMS is not valid JSON");
    }
    cJSON *r;
    int rc = ctl_call(c, argv[1], params, -1, &r);
    if (rc == CTL_SERVER_ERROR)
        hint_commands(c, argv[1]);
    if (rc)
        return rc;
    ctl_print_json(r);
    cJSON_Delete(r);
    return CTL_OK;
}

/* ---- the table ---- */

static const ctl_command commands[] = {
    {"status", cmd_status, "status", "Show whether the tissue runs, where it is, its parameters.",
     "Prints state, step, time, strain, T1 count, steps per second, the tissue, the protocol,\n"
     "stream subscribers and every parameter (--json: the server's reply).\n"},
    {"get", cmd_get, "get [NAME...]", "Read parameters: all, or the named ones.",
     "Example: tissuectl get shear_rate v n_cells\n"},
    {"set", cmd_set, "set NAME=VALUE...", "Set live parameters, all or nothing, from the next step.",
     "VALUE is a number, true/false, or a word (integrator=heun).\n"
     "Example: tissuectl set shear_rate=1e-4 v=0.1\n"
     "An unknown name, a value out of range or a scene-fixed quantity (n_cells, seed...) is refused\n"
     "and nothing changes (exit 1, the server's message on stderr).\n"},
    {"pause", cmd_pause, "pause", "Stop stepping (idempotent).", ""},
    {"resume", cmd_resume, "resume", "Start stepping (idempotent).", ""},
    {"step", cmd_step, "step [N] [--wait]", "Run N steps (default 1), then pause.",
     "  --wait, -w  return when the N steps are done (no timeout unless --timeout is given)\n"},
    {"run-until", cmd_run_until, "run-until time=T|strain=S|steps=N [--wait]",
     "Run until the time, the strain or the step counter reaches a target, then pause.",
     "  --wait, -w  return when the target is reached (no timeout unless --timeout is given)\n"},
    {"run-for", cmd_run_for, "run-for time=T|strain=S|steps=N [--wait]",
     "Run for a time, a strain or a number of steps from now, then pause.",
     "strain accumulates in the direction of the present shear rate.\n"
     "  --wait, -w  return when done (no timeout unless --timeout is given)\n"
     "Example: tissuectl run-for strain=0.5 --wait\n"},
    {"protocol", cmd_protocol, "protocol load FILE [--replace] [--pause-at-end] | protocol get | protocol clear",
     "Load, show or clear the server-side protocol (stages as in docs/SCENE.md).",
     "FILE holds a JSON list of stages, {\"stages\": [...]}, or a whole scene (its \"protocol\");\n"
     "\"-\" reads stdin. load is refused while a protocol runs; --replace replaces it.\n"
     "Example stages: [{\"set\": {\"shear_rate\": 1e-4}, \"for\": {\"strain\": 0.5}}]\n"},
    {"snapshot", cmd_snapshot, "snapshot [-o FILE] [--no-arrays]", "Get the full configuration now.",
     "  -o FILE      write the snapshot (vertex positions, cell lists and per-cell fields) as JSON\n"
     "               to FILE (\"-\": stdout); render it with clients/render --snapshot FILE\n"
     "  --no-arrays  header only (step, box, counts, params)\n"
     "Without -o prints the header.\n"},
    {"checkpoint", cmd_checkpoint, "checkpoint FILE [--overwrite]",
     "Write the full state (exact restart) to FILE in the server's data directory.",
     "FILE is relative to the server's --data-dir; an existing file is kept unless --overwrite.\n"
     "Continue from it later with: tissuectl restore FILE (or tissued run --restart).\n"},
    {"restore", cmd_restore, "restore FILE", "Replace the tissue by the one in checkpoint FILE.",
     "It continues bit for bit from where the checkpoint was written.\n"},
    {"record", cmd_record, "record start FILE [every=N] [snapshot_every=N] [--overwrite] | record stop | record status",
     "Record observables and snapshots to an HDF5 file in the server's data directory.",
     "Layout: docs/HDF5_LAYOUT.md; read it with tissued_client.h5 or clients/render --h5 FILE.\n"},
    {"reset", cmd_reset, "reset [--scene FILE | --scene-file NAME] [--seed N] [--cells N] [--p0 X]",
     "Build a new tissue (default: the current scene again).",
     "  --scene FILE         send the scene in FILE (docs/SCENE.md)\n"
     "  --scene-file NAME    a scene file in the server's data directory\n"
     "  --seed N             override the scene's seed\n"
     "  --cells N            number of cells (k*k, k even), in FILE's scene or, without --scene,\n"
     "                       in the server's present one (its tissue and parameters, from get;\n"
     "                       preparation and protocol as in the default scene)\n"
     "  --p0 X               target shape index, the same way\n"
     "Example: tissuectl reset --cells 400 --p0 3.8 --seed 2\n"},
    {"stream", cmd_stream, "stream [TOPIC [every_steps=N|every_time=T] [on|off]]",
     "Show or configure what the stream topics publish and how often.",
     "Topics: stress (samples), snapshot (configurations), event (changes).\n"
     "Example: tissuectl stream stress every_steps=50\n"},
    {"watch", ctl_watch, "watch stress|event|snapshot [--window N] [--count N] [--seconds S] [--interval S]",
     "Live terminal view of a stream topic.",
     "stress: current step, strain, stresses, parameters, the rates (samples/s, steps/s, strain/s,\n"
     "T1/s), a sparkline of sxy over the last window (one column per refresh: the mean of the\n"
     "samples that arrived since the previous one), and lost messages (sequence gaps).\n"
     "event and snapshot: one line per message. Ctrl-C stops (exit 0).\n"
     "  --window N    columns in the sparkline (default 60)\n"
     "  --count N     stop after N messages\n"
     "  --seconds S   stop after S seconds\n"
     "  --interval S  refresh the view every S seconds (default 0.2)\n"
     "  --json        print each message as one JSON line instead\n"
     "Not a terminal: prints a plain line per refresh instead of redrawing.\n"
     "Exit status 3 when no message arrived (server paused, topic off, wrong endpoint).\n"},
    {"hello", cmd_hello, "hello", "Server version, endpoints, topics and capabilities.", ""},
    {"server-help", cmd_server_help, "server-help [COMMAND]",
     "The server's own description of its commands and parameters.", ""},
    {"call", cmd_call, "call METHOD [PARAMS_JSON]", "Send any command with raw JSON params; print the result.",
     "Example: tissuectl call run_until '{\"strain\": 2.0}'\n"
     "The server's commands and their params: tissuectl server-help [METHOD]\n"},
    {"shutdown", cmd_shutdown, "shutdown", "Stop the server cleanly (at a step boundary).", ""},
};

const ctl_command *ctl_commands(int *n)
{
    *n = (int)(sizeof commands / sizeof commands[0]);
    return commands;
}
