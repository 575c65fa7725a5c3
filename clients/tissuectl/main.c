/*
 * tissuectl [--endpoint EP] [--stream-endpoint EP] [--timeout S] [--json] COMMAND [ARGS]
 *
 * Global options, then a subcommand from the table in commands.c.
 */
#include "ctl.h"

#include <stdlib.h>
#include <string.h>

#include "tissued_build.h"

/* Edit distance (insert, delete, substitute, swap of neighbours), for "did you mean". */
static int edit_distance(const char *a, const char *b)
{
    int la = (int)strlen(a), lb = (int)strlen(b);
    if (la > 40 || lb > 40)
        return 99;
    int d[41][41];
    for (int i = 0; i <= la; i++)
        d[i][0] = i;
    for (int j = 0; j <= lb; j++)
        d[0][j] = j;
    for (int i = 1; i <= la; i++)
        for (int j = 1; j <= lb; j++) {
            int sub = d[i - 1][j - 1] + (a[i - 1] != b[j - 1]);
            int del = d[i - 1][j] + 1, ins = d[i][j - 1] + 1;
            int best = sub < del ? sub : del;
            best = best < ins ? best : ins;
            if (i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] && d[i - 2][j - 2] + 1 < best)
                best = d[i - 2][j - 2] + 1;
            d[i][j] = best;
        }
    return d[la][lb];
}

/* The command nearest to an unknown name ('_' and '-' alike), or NULL when none is close. */
static const char *nearest_command(const char *name)
{
    char norm[48];
    snprintf(norm, sizeof norm, "%s", name);
    for (char *p = norm; *p; p++)
        if (*p == '_')
            *p = '-';
    int n, best = 99;
    const char *hit = NULL;
    const ctl_command *t = ctl_commands(&n);
    for (int k = 0; k < n; k++) {
        int d = edit_distance(norm, t[k].name);
        if (d < best) {
            best = d;
            hit = t[k].name;
        }
    }
    /* close: at most 2 edits, and fewer than half the name */
    return hit && best <= 2 && 2 * best < (int)strlen(hit) ? hit : NULL;
}

static void usage(FILE *out)
{
    fprintf(out,
            "usage: tissuectl [OPTIONS] COMMAND [ARGS]\n"
            "Steer a live tissued server (tissued serve) from the shell.\n\n"
            "options:\n"
            "  --endpoint EP, -e EP   control endpoint (default $TISSUED_ENDPOINT or %s)\n"
            "  --stream-endpoint EP   stream endpoint for watch (default: the one the server reports)\n"
            "  --timeout S            seconds to wait for a reply (default 5; 0: forever)\n"
            "  --server-key FILE      a CURVE server's public key, server.key (default\n"
            "                         $TISSUED_SERVER_KEY); needs --key\n"
            "  --key FILE             your secret key, NAME.key_secret, mode 0600 (default\n"
            "                         $TISSUED_KEY); tissued keygen NAME makes one\n"
            "  --json                 machine-readable output: the server's result as one JSON line\n"
            "  --version              print the version\n"
            "  --help, -h             this help; COMMAND --help for a command's own\n\n"
            "commands:\n",
            CTL_DEFAULT_ENDPOINT);
    int n;
    const ctl_command *t = ctl_commands(&n);
    for (int i = 0; i < n; i++)
        fprintf(out, "  %-12s %s\n", t[i].name, t[i].summary);
    fprintf(out,
            "\nexit status: 0 done; 1 the server refused (its message on stderr); 2 usage error;\n"
            "3 no reply (server not running, wrong endpoint, or timeout); 4 a local file could not be\n"
            "read or written; 5 a malformed reply.\n\n"
            "examples:\n"
            "  tissuectl status\n"
            "  tissuectl set shear_rate=1e-4 v=0.1\n"
            "  tissuectl step 1000 --wait\n"
            "  tissuectl watch stress\n");
}

int main(int argc, char **argv)
{
    ctl c = {.timeout_s = 5.0};
    c.endpoint = getenv("TISSUED_ENDPOINT");
    if (!c.endpoint || !*c.endpoint)
        c.endpoint = CTL_DEFAULT_ENDPOINT;
    c.stream_endpoint = getenv("TISSUED_STREAM_ENDPOINT");
    if (c.stream_endpoint && !*c.stream_endpoint)
        c.stream_endpoint = NULL;
    const char *server_key = getenv("TISSUED_SERVER_KEY"), *key = getenv("TISSUED_KEY");
    int i = 1;
    for (; i < argc && argv[i][0] == '-'; i++) {
        const char *a = argv[i];
        bool has_value = i + 1 < argc;
        if (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0) {
            usage(stdout);
            return CTL_OK;
        } else if (strcmp(a, "--version") == 0) {
            printf("tissuectl %s (%s)\n", TISSUED_VERSION, TISSUED_GIT_HASH);
            return CTL_OK;
        } else if (strcmp(a, "--json") == 0) {
            c.json = true;
        } else if (has_value && (strcmp(a, "--endpoint") == 0 || strcmp(a, "-e") == 0)) {
            c.endpoint = argv[++i];
        } else if (has_value && strcmp(a, "--stream-endpoint") == 0) {
            c.stream_endpoint = argv[++i];
        } else if (has_value && strcmp(a, "--server-key") == 0) {
            server_key = argv[++i];
        } else if (has_value && strcmp(a, "--key") == 0) {
            key = argv[++i];
        } else if (has_value && strcmp(a, "--timeout") == 0) {
            char *end;
            c.timeout_s = strtod(argv[++i], &end);
            if (*end || !(c.timeout_s >= 0)) {
                fprintf(stderr, "tissuectl: --timeout needs a number of seconds >= 0, got %s\n", argv[i]);
                return CTL_USAGE;
            }
            c.timeout_given = true;
        } else {
            fprintf(stderr, "tissuectl: unknown option %s (tissuectl --help)\n", a);
            return CTL_USAGE;
        }
    }
    if (server_key && !*server_key)
        server_key = NULL;
    if (key && !*key)
        key = NULL;
    if (server_key || key) {
        if (!server_key || !key) {
            fprintf(stderr, "tissuectl: CURVE needs both --server-key (the server's server.key) and "
                            "--key (your NAME.key_secret), or TISSUED_SERVER_KEY and TISSUED_KEY\n");
            return CTL_USAGE;
        }
        td_error err = {0};
        if (td_cert_load(server_key, false, &c.server_key, &err) != TD_OK ||
            td_cert_load(key, true, &c.key, &err) != TD_OK) {
            fprintf(stderr, "tissuectl: %s\n", err.msg);
            return CTL_USAGE;
        }
        c.curve = true;
    }
    if (i >= argc) {
        usage(stderr);
        return CTL_USAGE;
    }
    const char *name = argv[i];
    if (strcmp(name, "help") == 0) {
        if (i + 1 < argc) {
            /* tissuectl help COMMAND == tissuectl COMMAND --help */
            char *fake[] = {argv[i + 1], "--help"};
            int n;
            const ctl_command *t = ctl_commands(&n);
            for (int k = 0; k < n; k++)
                if (strcmp(t[k].name, argv[i + 1]) == 0)
                    return ctl_wants_help(&t[k], 2, fake) ? CTL_OK : CTL_USAGE;
            const char *near = nearest_command(argv[i + 1]);
            if (near)
                fprintf(stderr, "tissuectl: no command \"%s\"; did you mean \"%s\"?\n", argv[i + 1], near);
            else
                fprintf(stderr, "tissuectl: no command \"%s\" (tissuectl --help)\n", argv[i + 1]);
            return CTL_USAGE;
        }
        usage(stdout);
        return CTL_OK;
    }
    int n;
    const ctl_command *t = ctl_commands(&n);
    const ctl_command *cmd = NULL;
    for (int k = 0; k < n; k++)
        if (strcmp(t[k].name, name) == 0 || (strcmp(name, "run_until") == 0 && strcmp(t[k].name, "run-until") == 0))
            cmd = &t[k];
    if (!cmd) {
        const char *near = nearest_command(name);
        if (near)
            fprintf(stderr, "tissuectl: no command \"%s\"; did you mean \"%s\"? (tissuectl --help lists them)\n",
                    name, near);
        else
            fprintf(stderr, "tissuectl: no command \"%s\" (tissuectl --help lists them)\n", name);
        return CTL_USAGE;
    }
    if (ctl_wants_help(cmd, argc - i, argv + i))
        return CTL_OK;
    int rc = cmd->fn(&c, argc - i, argv + i);
    ctl_close(&c);
    return rc;
}
