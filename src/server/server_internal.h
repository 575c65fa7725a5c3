/*
 * The server's state, shared by the files of src/server (not installed).
 *
 * Files: server.c (create/free, request dispatch), commands.c (the command
 * table and its handlers), run.c (stepping in slices: protocol, goals,
 * cadences, instability), streams.c (topics, subscriptions, publishing),
 * snapshot.c (state as JSON and binary frames), loop.c (sockets and poll),
 * jsonrpc.c (envelopes), log.c.
 */
#ifndef TD_SERVER_INTERNAL_H
#define TD_SERVER_INTERNAL_H

#include <stdbool.h>
#include <stdint.h>

#include <cjson/cJSON.h>

#include "jsonprint.h"
#include "jsonrpc.h"
#include "log.h"
#include "server.h"
#include "tissued/engine.h"
#include "tissued/scene.h"

/* Requests larger than this get a TD_RPC_TOO_LARGE reply; ZMQ drops far larger ones. */
#define TD_MAX_REQUEST_BYTES (1 << 20)
#define TD_ZMQ_MAXMSGSIZE (16 << 20)
/* Stream messages queued per subscriber before the newest are dropped. */
#define TD_STREAM_SNDHWM 1000
#define TD_LINGER_MS 200
/* Header-only stream messages (stress, event) are queued and sent together, at most this
   long after the first of them or when this many wait: each send that finds the I/O thread
   idle wakes it, and on a small machine a wake-up costs more than the message. */
#define TD_STREAM_FLUSH_S 0.005
#define TD_STREAM_QUEUE_MAX 256
/* Distinct XPUB subscription prefixes tracked (the topics need 3). */
#define TD_MAX_SUBSCRIPTIONS 1024

/* Who asked: the ROUTER routing id and whether a REQ-style empty delimiter came with it. */
typedef struct {
    unsigned char id[256];
    size_t id_len;
    bool delimiter;
    bool valid; /* false: in-process call, replies are handed back, not sent */
} td_peer;

/* A client waiting for a goal ("wait": true). */
typedef struct {
    td_peer peer;
    cJSON *id; /* owned copy of the request id */
} td_waiter;

typedef enum { TD_GOAL_NONE = 0, TD_GOAL_STEPS, TD_GOAL_TIME, TD_GOAL_STRAIN } td_goal_kind;

typedef struct {
    td_goal_kind kind;
    const char *origin; /* "step" or "run_until" */
    int64_t target_step;
    double target;      /* time or strain */
    double direction;   /* strain goals: +1 or -1, the sign of (target - strain at start) */
    int64_t start_step;
    td_waiter *waiters;
    int n_waiters;
} td_goal;

typedef enum { TD_TOPIC_STRESS = 0, TD_TOPIC_SNAPSHOT = 1, TD_TOPIC_EVENT = 2, TD_N_TOPICS = 3 } td_topic_id;

typedef struct {
    const char *name;
    bool has_cadence;     /* event is published when things happen, not on a cadence */
    bool enabled;
    int64_t every_steps;  /* > 0: publish when step % every_steps == 0 */
    double every_time;    /* > 0: publish when time crosses a multiple of every_time */
    int64_t next_step;    /* next due step (every_steps) */
    double next_time;     /* next due time (every_time) */
    int subscribers;      /* XPUB subscriptions covering this topic */
    uint64_t seq;         /* sequence number of the last message published, 0: none yet */
} td_topic;

/* A stream message waiting in the queue: its topic and its printed header. */
typedef struct {
    const char *topic;
    char *text;
} td_queued;

/* One XPUB subscription prefix and how many subscribers hold it. */
typedef struct {
    char *prefix;
    size_t len;
    int count;
} td_subscription;

struct td_server;
typedef struct td_call td_call;

/* Handler result: 0 = *result set; TD_HANDLER_DEFERRED = reply later; else fill err. */
#define TD_HANDLER_DEFERRED 1
typedef int (*td_handler)(struct td_server *srv, const cJSON *params, const td_call *call,
                          cJSON **result, td_rpc_error *err);

typedef enum { TD_ARG_INT, TD_ARG_NUMBER, TD_ARG_BOOL, TD_ARG_STRING, TD_ARG_OBJECT,
               TD_ARG_ARRAY } td_arg_type;

/* One named parameter of a command (the table-driven part of its schema). */
typedef struct {
    const char *name;
    td_arg_type type;
    bool required;
    double min, max; /* numbers: inclusive range (ignored when min > max) */
    const char *help;
} td_arg;

/*
 * One row of the command table. Adding a command (e.g. the HDF5 layer's
 * record / checkpoint / restore) is one row plus one handler.
 */
typedef struct {
    const char *name;
    td_handler handler;
    const td_arg *args;  /* terminated by a row with name NULL; NULL = no params */
    bool open_params;    /* params are free-form names checked by the handler (set) */
    bool mutates;        /* changes the simulation or the server's configuration */
    const char *help;
} td_command;

struct td_call {
    const td_peer *peer;
    const cJSON *id;    /* NULL for notifications */
    bool in_batch;      /* deferred replies are refused inside a batch */
};

const td_command *td_command_table(int *n);
const td_command *td_command_find(const char *name);

struct td_server {
    td_logger log;
    char *control_ep_cfg, *stream_ep_cfg;
    char control_ep[256], stream_ep[256]; /* as bound */
    double slice_s;
    int max_reset_cells;

    td_scene scene;     /* the scene the current sim was built from */
    td_sim *sim;

    bool running;       /* false: paused */
    const char *pause_reason; /* "user", "start", "goal", "instability", "step" */
    bool unstable;      /* the last stepping failed; cleared by resume/step/reset */
    char last_error[320];
    bool stop_requested;

    /* Server-side protocol (the scene's, or one loaded with the protocol command). */
    td_stage *stages;
    int n_stages;
    td_protocol_cursor cursor;
    bool protocol_loaded;
    bool pause_at_protocol_end;

    td_goal goal;

    struct td_h5_server *h5; /* data directory and recording (cmd_h5.c, the HDF5 layer) */

    td_topic topics[TD_N_TOPICS];
    td_subscription *subs;
    int n_subs;
    td_queued queue[TD_STREAM_QUEUE_MAX];
    int n_queued;
    double queued_since; /* monotonic time of the oldest queued message */

    /* Sockets (NULL in process). */
    void *zctx, *control, *stream;
    void *monitor; /* PAIR receiving the control socket's connection events (logged) */

    /* Throughput: steps and stepping seconds over the current window. */
    double ns_per_step;       /* moving estimate, sizes the step chunks */
    double rate_window_start; /* monotonic seconds */
    int64_t rate_window_steps;
    double steps_per_second;
    /* Longest stepping slice (wall seconds) in the current and the last completed window:
       how long a request can wait for the loop to poll, the server's share of the latency. */
    double slice_max_window, slice_max_last;
    double started_at;
    int64_t total_steps;
};

/* server.c */
double td_now(void);
/* Send (socket) or keep (in process) a reply object; takes it over. */
void td_server_send_reply(struct td_server *srv, const td_peer *peer, cJSON *reply);
char *td_server_process(struct td_server *srv, const td_peer *peer, const char *buf, size_t len);

/* loop.c: close both sockets and the context (idempotent). */
void td_server_close_sockets(struct td_server *srv);

/* run.c */
/* Step for up to budget_s seconds and at most max_steps steps, stopping at every boundary. */
void td_run_slice(struct td_server *srv, double budget_s, int64_t max_steps);
void td_goal_cancel(struct td_server *srv, int code, const char *why);
/* false when out of memory (then no reply would ever come: the caller answers an error). */
bool td_goal_add_waiter(struct td_server *srv, const td_call *call);
/* true when the goal is already met by the current state (then it completes at once). */
bool td_goal_check(struct td_server *srv);
void td_protocol_clear(struct td_server *srv);
/* Install and begin stages (taken over); publishes stage_entered. */
td_status td_protocol_install(struct td_server *srv, td_stage *stages, int n, td_error *err);
void td_set_paused(struct td_server *srv, const char *reason);
void td_set_running(struct td_server *srv);

/* streams.c */
void td_streams_init(struct td_server *srv);
void td_streams_free(struct td_server *srv);
/* Recompute when each cadence topic is next due, from the current state. */
void td_streams_reschedule(struct td_server *srv);
/* Steps until the next due publication (INT64_MAX when none is due). */
int64_t td_streams_steps_to_due(struct td_server *srv);
/* Publish whatever is due at the current state. */
void td_streams_publish_due(struct td_server *srv);
/* Log a warning and publish it as an event of type "warning". */
void td_warn(struct td_server *srv, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
/* An event (type, message may be NULL, data taken over, may be NULL). */
void td_stream_event(struct td_server *srv, const char *type, const char *message, cJSON *data);
/* Add the tissue's step, time and strain to a reply object. */
void td_server_add_state(cJSON *o, const struct td_server *srv);
/* Publish one message on topic t: header (taken over; topic and seq are added) + binary frames. */
void td_stream_send(struct td_server *srv, td_topic *t, cJSON *header, int n_frames, void *const *frames,
                    const size_t *sizes);
/* Send the queued header-only messages: all now (force), or if the oldest waited long enough. */
void td_streams_flush(struct td_server *srv, bool force);
/* Handle one XPUB subscription message. */
void td_streams_subscription(struct td_server *srv, const unsigned char *msg, size_t len);
td_topic *td_topic_find(struct td_server *srv, const char *name);
cJSON *td_topic_json(const td_topic *t);
cJSON *td_sequences_json(const struct td_server *srv);

/* snapshot.c */
/* The state as one JSON object; with_arrays adds the per-vertex and per-cell arrays. */
cJSON *td_snapshot_json(struct td_server *srv, bool with_arrays, td_error *err);
/* Publish a snapshot stream message (header + binary frames). */
void td_snapshot_publish(struct td_server *srv);

/* Steps needed from (now) to reach a target time or strain with the present params. */
int64_t td_steps_to_time(double now, double target, double dt);
int64_t td_steps_to_strain(double now, double target, double rate_dt);

#endif
