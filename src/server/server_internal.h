/*
 * The server's state, shared by the files of src/server (not installed).
 * Server-private names start with srv_ (the public API in server.h is td_server_).
 *
 * One header per file: server_internal.h (this: the state, server.c's request
 * processing, loop.c's sockets), commands.h (the command table), run.h (stepping
 * in slices: the stage schedule, goals, periodic duties, instability), streams.h
 * (topics, subscriptions, publishing), snapshot.h (state as JSON and binary
 * frames), cmd_h5.h (record, checkpoint, restore), jsonrpc.h, jsonprint.h, log.h.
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
#include "zap.h"
#include "tissued/engine.h"
#include "tissued/ensemble.h"
#include "tissued/scene.h"
#include "tissued/steady.h"

/* Requests larger than this get a TD_RPC_TOO_LARGE reply; ZMQ drops far larger ones. */
#define SRV_MAX_REQUEST_BYTES (1 << 20)
#define SRV_ZMQ_MAXMSGSIZE (16 << 20)
/* A reply (a whole batch's together) longer than this is refused with TD_RPC_TOO_LARGE;
   a batch's requests after the limit is reached are not run. */
#define SRV_MAX_REPLY_BYTES (32 << 20)
/* Replies queued for a client that does not read them (ZMQ_SNDHWM of the control socket):
   with the limit above, at most 64 x 32 MiB per client; then replies are dropped. */
#define SRV_CONTROL_SNDHWM 64
/* Stream messages queued per subscriber before the newest are dropped. */
#define SRV_STREAM_SNDHWM 1000
/* Snapshot bytes queued per subscriber: ZMQ bounds a subscriber's queue by message count
   only, and 1000 snapshots of a 10 000-cell tissue are 1.16 GB. So the stream socket's
   SNDHWM is SRV_STREAM_SNAPSHOT_BYTES / (the last snapshot's size), between 2 and
   SRV_STREAM_SNDHWM; header-only batches stay within half of it. */
#define SRV_STREAM_SNAPSHOT_BYTES (32 << 20)
#define SRV_LINGER_MS 200
/* Header-only stream messages (stress, event) are queued and sent together, at most this
   long after the first of them or when this many wait: each send that finds the I/O thread
   idle wakes it, and on a small machine a wake-up costs more than the message. */
#define SRV_STREAM_FLUSH_S 0.005
#define SRV_STREAM_QUEUE_MAX 256
/* Distinct XPUB subscription prefixes tracked (the topics need 3). */
#define SRV_MAX_SUBSCRIPTIONS 1024

/* Who asked: the ROUTER routing id and whether a REQ-style empty delimiter came with it. */
typedef struct {
    unsigned char id[256];
    size_t id_len;
    bool delimiter;
    bool valid; /* false: in-process call, replies are handed back, not sent */
    int fd;     /* the connection's socket (ZMQ_SRCFD), -1 unknown: a waiter is dropped when
                   its connection closes */
    srv_role role;  /* from the connection's CURVE key (zap.h); controller without CURVE */
    char who[96];   /* for the log: "controller:alice" (CURVE) or "fd 12" */
} srv_peer;

/* A client waiting for a goal ("wait": true). */
typedef struct {
    srv_peer peer;
    cJSON *id; /* owned copy of the request id */
} srv_waiter;

typedef enum { SRV_GOAL_NONE = 0, SRV_GOAL_STEPS, SRV_GOAL_TIME, SRV_GOAL_STRAIN } srv_goal_kind;

typedef struct {
    srv_goal_kind kind;
    const char *origin; /* "step" or "run_until" */
    int64_t target_step;
    double target;      /* time or strain */
    double direction;   /* strain goals: +1 or -1, the sign of (target - strain at start) */
    bool until_steady;  /* run_until steady: ends when the estimate is steady, the target is a cap */
    int64_t start_step;
    srv_waiter *waiters;
    int n_waiters;
} srv_goal;

/* frame: a snapshot on request, one for each subscribe message (an on-demand viewer's
   next frame), not on a cadence: see streams.c. */
typedef enum {
    SRV_TOPIC_STRESS = 0,
    SRV_TOPIC_SNAPSHOT = 1,
    SRV_TOPIC_EVENT = 2,
    SRV_TOPIC_FRAME = 3,
    SRV_N_TOPICS = 4
} srv_topic_id;

typedef struct {
    const char *name;
    bool has_cadence;     /* event is published when things happen, not on a cadence */
    bool enabled;
    int64_t every_steps;  /* > 0: publish when step % every_steps == 0 */
    double every_time;    /* > 0: publish when time crosses a multiple of every_time */
    int64_t next_step;    /* next due step (every_steps) */
    double next_time;     /* next due time (every_time) */
    int subscribers;      /* XPUB subscriptions covering this topic */
    bool requested;       /* frame: a subscribe message came since the last one was published */
    uint64_t seq;         /* sequence number of the last message published, 0: none yet */
} srv_topic;

/* A stream message waiting in the queue: its topic and its printed header. */
typedef struct {
    const char *topic;
    char *text;
} srv_queued;

/* Stress rows for a subscriber that asked for them in batches (streams.c): one message a
   batch, sent when its oldest row has waited interval_ms, when it reaches
   SRV_STREAM_BATCH_BYTES, and at once while paused. interval_ms 0: not a batch stream. */
#define SRV_STREAM_BATCH_BYTES (32 << 10)
typedef struct {
    int interval_ms;
    int64_t keep;      /* every keep-th stress sample becomes a row */
    int64_t samples;   /* stress samples since the stream began */
    uint64_t seq;      /* messages sent */
    uint64_t rows_sent;
    char *rows;        /* the waiting rows, comma-separated */
    size_t len, cap;
    int n_rows;
    double since;      /* monotonic time of the oldest waiting row */
} srv_batch;

/* One XPUB subscription prefix and how many subscribers hold it. */
typedef struct {
    char *prefix;
    size_t len;
    int count;
    srv_batch batch; /* a prefix of the form batch:<ms>ms:<k>x is also a batch stream */
} srv_subscription;


struct td_server {
    srv_logger log;
    char *control_ep_cfg, *stream_ep_cfg;
    char control_ep[256], stream_ep[256]; /* as bound */
    double slice_s;
    int max_reset_cells;
    int threads_flag;        /* --threads (0: each scene's own "threads" or the cores) */

    td_scene scene;     /* the scene the current ensemble was built from */
    td_ens *ens;        /* the R replicas; every command applies to all of them at one step */

    /* The latest ensemble measurement (stress stream and steady estimate share it). */
    td_ens_obs obs;
    int64_t obs_step;   /* the step obs was measured at, -1: none */
    /* The steady-state estimate of sxy since the last parameter change (steady.c). */
    td_steady *steady;
    td_params steady_params; /* the parameters it was reset with */
    int64_t steady_every;    /* sample every this many steps */
    int snapshot_replica;    /* the replica the snapshot stream shows */
    int64_t steady_last;     /* the step of the last sample (or of the restart) */
    double *steady_x;        /* R: one sample's sxy per replica */

    bool running;       /* false: paused */
    const char *pause_reason; /* "user", "start", "goal", "instability", "step" */
    bool unstable;      /* the last stepping failed; cleared by resume/step/reset */
    char last_error[sizeof ((td_error *)0)->msg];
    bool stop_requested;

    /* The stage schedule (the scene's, or one loaded with the `protocol` command). */
    td_stage *stages;
    int n_stages;
    td_schedule_cursor cursor;
    bool schedule_loaded;
    bool pause_at_schedule_end;

    srv_goal goal;

    struct srv_h5 *h5; /* data directory and recording (cmd_h5.c, the HDF5 layer) */

    srv_topic topics[SRV_N_TOPICS];
    srv_subscription *subs;
    int n_subs;
    int n_batch; /* subscriptions that are batch streams (they make the stress rows wanted) */
    srv_queued queue[SRV_STREAM_QUEUE_MAX];
    int n_queued;
    int stream_hwm;      /* the stream socket's ZMQ_SNDHWM now (see SRV_STREAM_SNAPSHOT_BYTES) */
    double queued_since; /* monotonic time of the oldest queued message */

    /* Sockets (NULL in process). */
    void *zctx, *control, *stream;
    void *monitor; /* PAIR receiving the control socket's connection events (logged) */
    /* Per control-connection fd: closed or not, and its newest routing id, so that a
       request still queued from a closed connection is run but no wait of it is kept,
       even when a new connection has its fd (conns.h). */
    struct srv_fdconn *fdconn;
    int n_fdconn;
    void *zap;     /* REP on inproc://zeromq.zap.01 when CURVE is on (zap.c) */
    srv_auth auth;
    bool insecure;
    struct srv_reset_job *reset_job; /* a tissue being built off the loop (reset.c) */
    struct srv_reset_job *reset_gone; /* abandoned builds still stopping (reset.c) */
    struct srv_bucket *buckets;      /* per-connection request rate (ratelimit.c) */
    double peer_rate, peer_burst;    /* its refill a second and size (--peer-rate/--peer-burst) */
    double ratelog_window;           /* rate-limit refusals: one WARN line a second */
    int ratelog_count;
    /* rate limit of the per-command log lines (server.c) */
    double cmdlog_window;
    int cmdlog_count, cmdlog_suppressed;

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

/* Replica 0's sim: the ensemble's step, time, strain, box and parameters are its (they are
   every replica's). Valid until the next stepping or tissue replacement. */
static inline td_sim *srv_sim0(const struct td_server *srv)
{
    return td_ens_sims(srv->ens)[0];
}
static inline void srv_view(const struct td_server *srv, td_view *v)
{
    td_sim_view(srv_sim0(srv), v);
}
static inline void srv_params(const struct td_server *srv, td_params *p)
{
    td_ens_get_params(srv->ens, p);
}

/* The scene's observe.per_replica: per-replica arrays in the stress stream. */
static inline bool srv_per_replica(const struct td_server *srv)
{
    return srv->scene.observe.per_replica;
}

/* The replica the snapshot stream shows (`stream` {"topic": "snapshot", "replica": r}); 0 when
   a reset or restore left fewer replicas. */
static inline int srv_snapshot_replica(const struct td_server *srv)
{
    return srv->snapshot_replica < td_ens_replicas(srv->ens) ? srv->snapshot_replica : 0;
}

/* server.c */
double srv_now(void);
/* Send (socket) or keep (in process) a reply object; takes it over. */
void srv_send_reply(struct td_server *srv, const srv_peer *peer, cJSON *reply);
char *srv_process(struct td_server *srv, const srv_peer *peer, const char *buf, size_t len);

/* server.c: true when only this machine can reach the endpoint (ipc, loopback tcp). */
bool srv_endpoint_is_local(const char *ep);

/* loop.c: close both sockets and the context (idempotent). */
void srv_close_sockets(struct td_server *srv);

#endif
