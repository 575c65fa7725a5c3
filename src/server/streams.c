/*
 * Stream topics on the XPUB socket. Each message is multipart: the topic
 * name, a JSON header (with the topic's sequence number), then binary frames
 * for topics that have them. The XPUB socket reports every subscribe and
 * unsubscribe (ZMQ_XPUB_VERBOSER), so the server knows how many subscribers
 * each topic has and builds nothing for a topic nobody wants. Sends never
 * block: a subscriber past its high-water mark loses messages and sees a gap
 * in the sequence numbers.
 *
 * frame is the snapshot for a viewer that draws at its own pace (the browser dashboard):
 * each subscribe message asks for one, published at the next step boundary of a running
 * tissue, and no other until the next subscribe message (the viewer unsubscribes and
 * subscribes again for its next frame). So the server builds one snapshot per frame asked
 * for, however late the viewer's unsubscription arrives; the snapshot topic, for
 * recorders and plots, keeps its cadence.
 */
#include "observe.h"
#include "run.h"
#include "snapshot.h"
#include "streams.h"
#include "server_internal.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <zmq.h>

void srv_streams_init(td_server *srv)
{
    static const char *names[SRV_N_TOPICS] = {"stress", "snapshot", "event", "frame"};
    for (int i = 0; i < SRV_N_TOPICS; i++) {
        srv_topic *t = &srv->topics[i];
        memset(t, 0, sizeof *t);
        t->name = names[i];
        t->enabled = true;
        t->has_cadence = (i == SRV_TOPIC_STRESS || i == SRV_TOPIC_SNAPSHOT);
    }
    srv->topics[SRV_TOPIC_STRESS].every_steps = 100;
    srv->topics[SRV_TOPIC_SNAPSHOT].every_steps = 1000;
    srv->stream_hwm = SRV_STREAM_SNDHWM; /* as loop.c sets it on the socket */
}

void srv_streams_free(td_server *srv)
{
    srv_streams_flush(srv, true);
    for (int i = 0; i < srv->n_subs; i++)
        free(srv->subs[i].prefix);
    free(srv->subs);
    srv->subs = NULL;
    srv->n_subs = 0;
}

srv_topic *srv_topic_find(td_server *srv, const char *name)
{
    for (int i = 0; i < SRV_N_TOPICS; i++)
        if (strcmp(srv->topics[i].name, name) == 0)
            return &srv->topics[i];
    return NULL;
}

static bool wanted(const td_server *srv, const srv_topic *t)
{
    return srv->stream && t->enabled && t->subscribers > 0;
}

static void schedule(td_server *srv, srv_topic *t)
{
    td_view v;
    srv_view(srv, &v);
    if (t->every_steps > 0)
        t->next_step = (v.step / t->every_steps + 1) * t->every_steps;
    if (t->every_time > 0)
        t->next_time = (floor(v.time / t->every_time + 1e-9) + 1) * t->every_time;
}

void srv_streams_reschedule(td_server *srv)
{
    for (int i = 0; i < SRV_N_TOPICS; i++)
        if (srv->topics[i].has_cadence)
            schedule(srv, &srv->topics[i]);
}

int64_t srv_streams_steps_to_due(td_server *srv)
{
    td_view v;
    srv_view(srv, &v);
    td_params p;
    srv_params(srv, &p);
    int64_t best = INT64_MAX;
    for (int i = 0; i < SRV_N_TOPICS; i++) {
        const srv_topic *t = &srv->topics[i];
        if (!t->has_cadence || !wanted(srv, t))
            continue;
        int64_t n = INT64_MAX;
        if (t->every_steps > 0)
            n = t->next_step > v.step ? t->next_step - v.step : 0;
        else if (t->every_time > 0)
            n = srv_steps_to_time(v.time, t->next_time, p.dt);
        if (n < best)
            best = n;
    }
    return best;
}

static void send_parts(td_server *srv, const char *topic, const char *text, int n_frames, void *const *frames,
                       const size_t *sizes)
{
    int rc = zmq_send(srv->stream, topic, strlen(topic), ZMQ_SNDMORE | ZMQ_DONTWAIT);
    if (rc >= 0)
        rc = zmq_send(srv->stream, text, strlen(text), (n_frames > 0 ? ZMQ_SNDMORE : 0) | ZMQ_DONTWAIT);
    for (int i = 0; rc >= 0 && i < n_frames; i++)
        rc = zmq_send(srv->stream, frames[i], sizes[i], (i + 1 < n_frames ? ZMQ_SNDMORE : 0) | ZMQ_DONTWAIT);
    if (rc < 0)
        srv_log(&srv->log, TD_LOG_WARN, "%s message not sent: %s", topic, zmq_strerror(zmq_errno()));
}

static int batch_max(const td_server *srv);

void srv_streams_flush(td_server *srv, bool force)
{
    if (srv->n_queued == 0)
        return;
    if (!force && srv->n_queued < batch_max(srv) && srv_now() - srv->queued_since < SRV_STREAM_FLUSH_S)
        return;
    for (int i = 0; i < srv->n_queued; i++) {
        if (srv->stream)
            send_parts(srv, srv->queue[i].topic, srv->queue[i].text, 0, NULL, NULL);
        free(srv->queue[i].text);
    }
    srv->n_queued = 0;
}

/* Bound in bytes what a subscriber's queue can hold (server_internal.h). libzmq applies a
   changed SNDHWM to the pipes of connected subscribers. It is changed only when the
   snapshot size moves the limit, not around each send: a pipe found full is woken again
   by its reader every (HWM + 1) / 2 messages read, counted at the reader's current HWM,
   so an HWM that flips back and forth can leave a slow subscriber asleep for good. */
static void fit_hwm(td_server *srv, size_t header_bytes, int n_frames, const size_t *sizes)
{
    size_t bytes = header_bytes;
    for (int i = 0; i < n_frames; i++)
        bytes += sizes[i];
    size_t cap = SRV_STREAM_SNAPSHOT_BYTES / (bytes ? bytes : 1);
    int hwm = cap < 2 ? 2 : cap > SRV_STREAM_SNDHWM ? SRV_STREAM_SNDHWM : (int)cap;
    if (hwm == srv->stream_hwm || !srv->stream)
        return;
    if (zmq_setsockopt(srv->stream, ZMQ_SNDHWM, &hwm, sizeof hwm) != 0) {
        srv_log(&srv->log, TD_LOG_WARN, "stream SNDHWM not set: %s", zmq_strerror(zmq_errno()));
        return;
    }
    srv_log(&srv->log, TD_LOG_DEBUG, "stream queue per subscriber: %d messages (%zu-byte snapshots)", hwm,
            bytes);
    srv->stream_hwm = hwm;
}

/* Header-only messages sent in one batch: within half the queue, so that a subscriber that
   keeps up never finds its queue full because of a batch. */
static int batch_max(const td_server *srv)
{
    int half = srv->stream_hwm / 2;
    return half < 1 ? 1 : half < SRV_STREAM_QUEUE_MAX ? half : SRV_STREAM_QUEUE_MAX;
}

/* Number and print the header; header-only messages are queued, others sent now (in order). */
static void send_message(td_server *srv, srv_topic *t, cJSON *header, int n_frames, void *const *frames,
                         const size_t *sizes)
{
    t->seq++;
    cJSON_AddStringToObject(header, "topic", t->name);
    cJSON_AddNumberToObject(header, "seq", (double)t->seq);
    char *text = srv_json_print(header, false);
    cJSON_Delete(header);
    if (!text) {
        srv_log(&srv->log, TD_LOG_ERROR, "out of memory printing a %s header", t->name);
        return;
    }
    if (n_frames == 0) {
        if (srv->n_queued >= batch_max(srv))
            srv_streams_flush(srv, true);
        if (srv->n_queued == 0)
            srv->queued_since = srv_now();
        srv->queue[srv->n_queued].topic = t->name;
        srv->queue[srv->n_queued].text = text;
        srv->n_queued++;
        return;
    }
    srv_streams_flush(srv, true);
    fit_hwm(srv, strlen(t->name) + strlen(text), n_frames, sizes);
    send_parts(srv, t->name, text, n_frames, frames, sizes);
    free(text);
}

void srv_stream_send(td_server *srv, srv_topic *t, cJSON *header, int n_frames, void *const *frames,
                    const size_t *sizes)
{
    send_message(srv, t, header, n_frames, frames, sizes);
}

/* The ensemble's sample (td_ens_sample_json: means, _se, replicas, per_replica when the
   scene asks) and the steady estimate. */
static void publish_stress(td_server *srv)
{
    td_error err = {0};
    const td_ens_obs *obs = srv_measure(srv, &err);
    if (!obs) {
        srv_warn(srv, "stress not measured: %s", err.msg);
        return;
    }
    bool in_protocol = srv->schedule_loaded;
    cJSON *h = td_ens_sample_json(srv->ens, obs, in_protocol ? &srv->cursor : NULL, srv_per_replica(srv));
    if (!h)
        return;
    cJSON_AddItemToObject(h, "steady", srv_steady_json(srv));
    send_message(srv, &srv->topics[SRV_TOPIC_STRESS], h, 0, NULL, NULL);
}

static bool due(td_server *srv, const srv_topic *t)
{
    td_view v;
    srv_view(srv, &v);
    if (t->every_steps > 0)
        return v.step >= t->next_step;
    if (t->every_time > 0) {
        td_params p;
        srv_params(srv, &p);
        return v.time >= t->next_time - 1e-6 * p.dt;
    }
    return false;
}

void srv_streams_publish_due(td_server *srv)
{
    srv_topic *st = &srv->topics[SRV_TOPIC_STRESS];
    if (wanted(srv, st) && due(srv, st)) {
        publish_stress(srv);
        schedule(srv, st);
    }
    srv_topic *sn = &srv->topics[SRV_TOPIC_SNAPSHOT];
    if (wanted(srv, sn) && due(srv, sn)) {
        srv_snapshot_publish(srv, sn);
        schedule(srv, sn);
    }
    srv_topic *fr = &srv->topics[SRV_TOPIC_FRAME];
    if (fr->requested) {
        fr->requested = false;
        if (wanted(srv, fr))
            srv_snapshot_publish(srv, fr);
    }
}

void srv_stream_event(td_server *srv, const char *type, const char *message, cJSON *data)
{
    srv_topic *t = &srv->topics[SRV_TOPIC_EVENT];
    if (!wanted(srv, t)) {
        cJSON_Delete(data);
        return;
    }
    td_view v;
    srv_view(srv, &v);
    cJSON *h = cJSON_CreateObject();
    cJSON_AddStringToObject(h, "type", type);
    cJSON_AddNumberToObject(h, "step", (double)v.step);
    cJSON_AddNumberToObject(h, "time", v.time);
    cJSON_AddNumberToObject(h, "strain", v.gamma);
    if (message)
        cJSON_AddStringToObject(h, "message", message);
    cJSON_AddItemToObject(h, "data", data ? data : cJSON_CreateObject());
    send_message(srv, t, h, 0, NULL, NULL);
}

void srv_warn(td_server *srv, const char *fmt, ...)
{
    char msg[400];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    srv_log(&srv->log, TD_LOG_WARN, "%s", msg);
    srv_stream_event(srv, "warning", msg, NULL);
}

static void recount(td_server *srv)
{
    for (int i = 0; i < SRV_N_TOPICS; i++) {
        srv_topic *t = &srv->topics[i];
        int before = t->subscribers;
        size_t tl = strlen(t->name);
        t->subscribers = 0;
        for (int k = 0; k < srv->n_subs; k++)
            if (srv->subs[k].len <= tl && memcmp(srv->subs[k].prefix, t->name, srv->subs[k].len) == 0)
                t->subscribers += srv->subs[k].count;
        if (before == 0 && t->subscribers > 0 && t->has_cadence)
            schedule(srv, t);
        /* An on-demand viewer (the dashboard) subscribes to frame for each frame it draws:
           those come and go tens of times a second, so at debug level. */
        if (before != t->subscribers)
            srv_log(&srv->log, i == SRV_TOPIC_FRAME ? TD_LOG_DEBUG : TD_LOG_INFO, "topic %s: %d subscriber(s)",
                    t->name, t->subscribers);
    }
}

void srv_streams_subscription(td_server *srv, const unsigned char *msg, size_t len)
{
    if (len < 1 || (msg[0] != 0 && msg[0] != 1)) {
        srv_log(&srv->log, TD_LOG_DEBUG, "ignoring a stream-socket message of %zu bytes", len);
        return;
    }
    bool subscribe = msg[0] == 1;
    const char *prefix = (const char *)msg + 1;
    size_t plen = len - 1;
    int k = 0;
    while (k < srv->n_subs && !(srv->subs[k].len == plen && memcmp(srv->subs[k].prefix, prefix, plen) == 0))
        k++;
    if (k == srv->n_subs) {
        if (!subscribe)
            return;
        if (srv->n_subs >= SRV_MAX_SUBSCRIPTIONS) {
            /* Only a client subscribing to thousands of odd prefixes gets here. */
            srv_warn(srv, "more than %d distinct subscription prefixes: ignoring one", SRV_MAX_SUBSCRIPTIONS);
            return;
        }
        srv_subscription *s = realloc(srv->subs, sizeof *s * (size_t)(srv->n_subs + 1));
        if (!s)
            return;
        srv->subs = s;
        s[k].prefix = malloc(plen + 1);
        if (!s[k].prefix)
            return;
        memcpy(s[k].prefix, prefix, plen);
        s[k].prefix[plen] = '\0';
        s[k].len = plen;
        s[k].count = 0;
        srv->n_subs++;
    }
    /* each subscribe message covering frame asks for one (an unsubscribe cancels nothing:
       the frame goes only to whoever is still subscribed) */
    if (subscribe && plen <= strlen("frame") && memcmp(prefix, "frame", plen) == 0)
        srv->topics[SRV_TOPIC_FRAME].requested = true;
    srv->subs[k].count += subscribe ? 1 : -1;
    if (srv->subs[k].count <= 0) {
        free(srv->subs[k].prefix);
        srv->subs[k] = srv->subs[srv->n_subs - 1];
        srv->n_subs--;
    }
    recount(srv);
}

cJSON *srv_topic_json(const srv_topic *t)
{
    cJSON *o = cJSON_CreateObject();
    cJSON_AddBoolToObject(o, "enabled", t->enabled);
    if (t->has_cadence) {
        if (t->every_steps > 0)
            cJSON_AddNumberToObject(o, "every_steps", (double)t->every_steps);
        else
            cJSON_AddNullToObject(o, "every_steps");
        if (t->every_time > 0)
            cJSON_AddNumberToObject(o, "every_time", t->every_time);
        else
            cJSON_AddNullToObject(o, "every_time");
    }
    cJSON_AddNumberToObject(o, "subscribers", t->subscribers);
    cJSON_AddNumberToObject(o, "seq", (double)t->seq);
    return o;
}

cJSON *srv_sequences_json(const td_server *srv)
{
    cJSON *o = cJSON_CreateObject();
    for (int i = 0; i < SRV_N_TOPICS; i++)
        cJSON_AddNumberToObject(o, srv->topics[i].name, (double)srv->topics[i].seq);
    return o;
}
