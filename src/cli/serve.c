/*
 * tissued serve [--scene F] [--control EP] [--stream EP] [--paused] [--log-level L] [--slice-ms MS]
 *               [--threads N] [--peer-rate R] [--peer-burst B] ... (usage() below lists them all)
 *
 * Starts the steering daemon (src/server). SIGINT and SIGTERM only set a
 * flag; the loop stops at a step boundary, closes its sockets and exits 0.
 */
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "commands.h"
#include "tissued/scene.h"
#include "server.h"

static volatile sig_atomic_t stop_flag = 0;

static void on_signal(int sig)
{
    (void)sig;
    stop_flag = 1;
}

static void usage(FILE *out)
{
    fprintf(out,
            "usage: tissued serve [--scene FILE] [--control ENDPOINT] [--stream ENDPOINT]\n"
            "                     [--paused] [--log-level debug|info|warn|error] [--slice-ms MS]\n"
            "                     [--threads N] [--peer-rate R] [--peer-burst B] [--data-dir DIR]\n"
            "                     [--curve-secret F] [--controllers DIR] [--observers DIR]\n"
            "                     [--insecure]\n"
            "  --scene FILE       scene to build (default: the built-in default scene)\n"
            "  --control ENDPOINT JSON-RPC 2.0 commands, ROUTER (default %s)\n"
            "  --stream ENDPOINT  stress/snapshot/event streams, XPUB (default %s)\n"
            "                     ENDPOINT is tcp://HOST:PORT or ipc://PATH; a port of * picks\n"
            "                     a free one, the log says which\n"
            "  --paused           start paused (resume or step to run)\n"
            "  --slice-ms MS      stepping between polls (default 1)\n"
            "  --threads N        threads stepping a large tissue (default: the scene's\n"
            "                     \"threads\", else the machine's cores); wins over every scene\n"
            "  --peer-rate R      requests a second each connection may send sustained\n"
            "                     (default %g; a batch entry counts as one); beyond its\n"
            "                     bucket a request gets -32008 rate_limited, not run\n"
            "  --peer-burst B     requests a connection may send at once (its bucket;\n"
            "                     default %g, at least %d: one whole batch)\n"
            "  --data-dir DIR     where record/checkpoint/restore files live (default: .)\n"
            "  --curve-secret F   CURVE: encrypt and authenticate both sockets with this server\n"
            "                     key (F.key_secret from tissued keygen, mode 0600)\n"
            "  --controllers DIR  CURVE: public keys (NAME.key) of clients that may do anything\n"
            "  --observers DIR    CURVE: public keys of clients that may only read and subscribe\n"
            "  --insecure         allow a non-loopback endpoint without CURVE (logged as a warning)\n"
            "Without CURVE only loopback and ipc:// endpoints are allowed.\n"
            "Protocol: protocol/PROTOCOL.md. SIGINT/SIGTERM stop cleanly (exit 0).\n",
            TD_SERVER_DEFAULT_CONTROL, TD_SERVER_DEFAULT_STREAM, TD_SERVER_PEER_RATE,
            TD_SERVER_PEER_BURST, TD_MAX_BATCH);
}

/* The transports a client of this daemon can reach: tcp (any machine, loopback unless CURVE or
 * --insecure) and ipc (this machine). Anything else is refused here, naming the transport,
 * rather than by the non-loopback check (which would blame CURVE for foo://) or by libzmq's
 * bind (inproc:// binds, but no other process can ever connect to it). */
#define SERVE_TRANSPORTS "tcp://HOST:PORT or ipc://PATH"

static bool endpoint_ok(const char *option, const char *ep)
{
    if (!ep || strncmp(ep, "tcp://", 6) == 0 || strncmp(ep, "ipc://", 6) == 0)
        return true;
    const char *sep = strstr(ep, "://");
    if (!sep)
        fprintf(stderr, "tissued serve: %s %s: not an endpoint (use " SERVE_TRANSPORTS ")\n",
                option, ep);
    else if (strncmp(ep, "inproc://", 9) == 0)
        fprintf(stderr, "tissued serve: %s %s: inproc:// reaches only this process, no client "
                "could connect (use " SERVE_TRANSPORTS ")\n", option, ep);
    else
        fprintf(stderr, "tissued serve: %s %s: unknown transport %.*s:// (use " SERVE_TRANSPORTS
                ")\n", option, ep, (int)(sep - ep) > 20 ? 20 : (int)(sep - ep), ep);
    return false;
}

int tissued_serve_main(int argc, char **argv)
{
    td_server_config cfg = {.log_level = TD_LOG_INFO};
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        bool has_value = i + 1 < argc;
        if (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0) {
            usage(stdout);
            return 0;
        } else if (strcmp(a, "--paused") == 0) {
            cfg.start_paused = true;
        } else if (has_value && strcmp(a, "--scene") == 0) {
            cfg.scene_path = argv[++i];
        } else if (has_value && strcmp(a, "--data-dir") == 0) {
            cfg.data_dir = argv[++i];
        } else if (has_value && strcmp(a, "--curve-secret") == 0) {
            cfg.curve_secret = argv[++i];
        } else if (has_value && strcmp(a, "--controllers") == 0) {
            cfg.controllers_dir = argv[++i];
        } else if (has_value && strcmp(a, "--observers") == 0) {
            cfg.observers_dir = argv[++i];
        } else if (strcmp(a, "--insecure") == 0) {
            cfg.insecure = true;
        } else if (has_value && strcmp(a, "--control") == 0) {
            cfg.control_ep = argv[++i];
        } else if (has_value && strcmp(a, "--stream") == 0) {
            cfg.stream_ep = argv[++i];
        } else if (has_value && strcmp(a, "--slice-ms") == 0) {
            char *end;
            cfg.slice_ms = strtod(argv[++i], &end);
            if (*end || !(cfg.slice_ms > 0 && cfg.slice_ms <= 1000)) {
                fprintf(stderr, "tissued serve: --slice-ms needs a number in (0, 1000]\n");
                return 2;
            }
        } else if (has_value && strcmp(a, "--peer-rate") == 0) {
            char *end;
            cfg.peer_rate = strtod(argv[++i], &end);
            if (end == argv[i] || *end || !(cfg.peer_rate > 0 && cfg.peer_rate <= 1e9)) {
                fprintf(stderr, "tissued serve: --peer-rate %s: needs requests a second in "
                        "(0, 1e9]\n", argv[i]);
                return 2;
            }
        } else if (has_value && strcmp(a, "--peer-burst") == 0) {
            char *end;
            cfg.peer_burst = strtod(argv[++i], &end);
            if (end == argv[i] || *end || !(cfg.peer_burst >= TD_MAX_BATCH && cfg.peer_burst <= 1e9)) {
                fprintf(stderr, "tissued serve: --peer-burst %s: needs a number of requests in "
                        "[%d, 1e9] (a whole batch of %d must fit)\n", argv[i], TD_MAX_BATCH,
                        TD_MAX_BATCH);
                return 2;
            }
        } else if (has_value && strcmp(a, "--threads") == 0) {
            td_error e;
            if (td_threads_parse(argv[++i], "--threads", &cfg.threads, &e) != TD_OK) {
                fprintf(stderr, "tissued serve: %s\n", e.msg);
                return 2;
            }
        } else if (has_value && strcmp(a, "--log-level") == 0) {
            int lv = td_log_level_parse(argv[++i]);
            if (lv < 0) {
                fprintf(stderr, "tissued serve: unknown log level %s\n", argv[i]);
                return 2;
            }
            cfg.log_level = (td_log_level)lv;
        } else {
            /* the last argument may be an option that lacks its value */
            fprintf(stderr, "tissued serve: unexpected argument %s%s\n", a,
                    !has_value && a[0] == '-' ? " (or its value is missing)" : "");
            usage(stderr);
            return 2;
        }
    }

    if (!endpoint_ok("--control", cfg.control_ep) || !endpoint_ok("--stream", cfg.stream_ep))
        return 2;

    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sa.sa_flags = 0; /* no SA_RESTART: a blocking poll returns EINTR */
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);

    td_error err = {0};
    td_server *srv = td_server_create(&cfg, &err);
    if (!srv) {
        fprintf(stderr, "tissued serve: %s\n", err.msg);
        return 2;
    }
    if (td_server_bind(srv, &err) != TD_OK) {
        fprintf(stderr, "tissued serve: %s\n", err.msg);
        td_server_free(srv);
        return 2;
    }
    int rc = td_server_run(srv, &stop_flag);
    td_server_free(srv);
    return rc;
}
