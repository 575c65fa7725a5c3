/*
 * tissued daemon: one live simulation steered over ZeroMQ (JSON-RPC 2.0 on a
 * ROUTER socket) and published on an XPUB socket. See protocol/PROTOCOL.md.
 *
 * The command handling is separate from the sockets: td_server_handle_frame
 * runs one request in process (the fuzzer and unit tests use it), and
 * td_server_run owns the sockets and the event loop.
 */
#ifndef TD_SERVER_H
#define TD_SERVER_H

#include <signal.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "log.h"
#include "tissued/engine.h"

#define TD_SERVER_DEFAULT_CONTROL "tcp://127.0.0.1:5555"
#define TD_SERVER_DEFAULT_STREAM "tcp://127.0.0.1:5556"
#define TD_PROTOCOL_VERSION "1.0"
#define TD_MAX_BATCH 256 /* entries of one JSON-RPC batch */
/* Per-connection fairness (ratelimit.h): requests a second sustained and at once, by default. */
#define TD_SERVER_PEER_RATE 500.0
#define TD_SERVER_PEER_BURST 1000.0

typedef struct {
    const char *scene_path;  /* NULL: the built-in default scene */
    const char *scene_json;  /* alternative to scene_path: the scene text itself */
    const char *control_ep;  /* NULL: TD_SERVER_DEFAULT_CONTROL */
    const char *stream_ep;   /* NULL: TD_SERVER_DEFAULT_STREAM */
    td_log_level log_level;
    bool start_paused;
    double slice_ms;         /* stepping time between polls; <= 0: 1 ms */
    int max_reset_cells;     /* largest tissue `reset` may build; <= 0: TD_SCENE_MAX_CELLS */
    int threads;             /* --threads: wins over every scene's "threads" key; 0: the scene's */
    const char *data_dir;    /* record/checkpoint/restore files live here (NULL: working dir) */
    double peer_rate;        /* --peer-rate: each connection's requests a second; <= 0: default */
    double peer_burst;       /* --peer-burst: its bucket (>= TD_MAX_BATCH); <= 0: default */
    /* CURVE (zap.h): the server's secret certificate and the directories of the clients'
       public ones. Without them only loopback (and ipc://) endpoints are allowed, unless
       insecure is set (then a warning is logged at every start). */
    const char *curve_secret;
    const char *controllers_dir;
    const char *observers_dir;
    bool insecure;
} td_server_config;

typedef struct td_server td_server;

/* Build the simulation from the scene; no sockets yet. */
td_server *td_server_create(const td_server_config *cfg, td_error *err);
void td_server_free(td_server *srv);

/* Bind the sockets (and log the endpoints actually bound, e.g. for "tcp://127.0.0.1:*"). */
td_status td_server_bind(td_server *srv, td_error *err);

/*
 * The event loop: step in slices, poll, answer, publish, until a shutdown
 * command or *stop_flag becomes non-zero (signal handlers set it). Stops at a
 * step boundary and closes the sockets. Returns the process exit status.
 */
int td_server_run(td_server *srv, volatile sig_atomic_t *stop_flag);

/*
 * In-process: handle one request frame as from an anonymous client. Returns
 * the reply text (free() it) or NULL when none is due (notifications).
 */
char *td_server_handle_frame(td_server *srv, const void *data, size_t len);
/* In-process: advance the running simulation by up to max_steps steps (deterministic). */
void td_server_advance(td_server *srv, int64_t max_steps);
bool td_server_stop_requested(const td_server *srv);

#endif
