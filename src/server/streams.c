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
 *
 * batch streams carry the stress rows, many to a message, for a subscriber that asks: a
 * subscription of the exact form batch:<ms>ms:<k>x (batch_fields below) makes one, and the
 * server then sends on that very topic frame, at most every <ms> ms, one message holding
 * every k-th stress row since the last. On a 2-core machine the cost of the stress stream
 * was not the rows (1.4% of the server's instructions) but one wake-up of ZeroMQ's I/O
 * thread per message, which preempts the simulation on its core: a batch is one.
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

#define BATCH_PREFIX "batch:"

/* The batch subscription's fields, in order, each a decimal (no sign, no leading zero)
   followed by its unit: the one definition the parser and the `stream` reply use (the reply
   lists them; the protocol test checks PROTOCOL.md and the schema against it). A unit after
   every number keeps two different streams' topic frames from being prefixes of each
   other, so each subscriber gets its own stream only. */
typedef struct {
    const char *name, *unit, *doc;
    int64_t min, max;
} batch_field;

static const batch_field batch_fields[] = {
    {"interval", "ms", "the longest a row waits before its message is sent, in milliseconds", 1, 10000},
    {"keep", "x", "every keep-th stress sample is a row (1: every one)", 1, 1000000},
};
#define N_BATCH_FIELDS (int)(sizeof batch_fields / sizeof batch_fields[0])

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
    for (int i = 0; i < srv->n_subs; i++) {
        free(srv->subs[i].prefix);
        free(srv->subs[i].batch.rows);
    }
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

/* The stress rows are also wanted by batch streams. */
static bool wanted(const td_server *srv, const srv_topic *t)
{
    int n = t->subscribers + (t == &srv->topics[SRV_TOPIC_STRESS] ? srv->n_batch : 0);
    return srv->stream && t->enabled && n > 0;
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

static void send_parts(td_server *srv, const char *topic, size_t topic_len, const char *text, int n_frames,
                       void *const *frames, const size_t *sizes)
{
    int rc = zmq_send(srv->stream, topic, topic_len, ZMQ_SNDMORE | ZMQ_DONTWAIT);
    if (rc >= 0)
        rc = zmq_send(srv->stream, text, strlen(text), (n_frames > 0 ? ZMQ_SNDMORE : 0) | ZMQ_DONTWAIT);
    for (int i = 0; rc >= 0 && i < n_frames; i++)
        rc = zmq_send(srv->stream, frames[i], sizes[i], (i + 1 < n_frames ? ZMQ_SNDMORE : 0) | ZMQ_DONTWAIT);
    if (rc < 0)
        srv_log(&srv->log, TD_LOG_WARN, "%s message not sent: %s", topic, zmq_strerror(zmq_errno()));
}

static int batch_max(const td_server *srv);

static void flush_queue(td_server *srv, bool force)
{
    if (srv->n_queued == 0)
        return;
    if (!force && srv->n_queued < batch_max(srv) && srv_now() - srv->queued_since < SRV_STREAM_FLUSH_S)
        return;
    for (int i = 0; i < srv->n_queued; i++) {
        if (srv->stream)
            send_parts(srv, srv->queue[i].topic, strlen(srv->queue[i].topic), srv->queue[i].text, 0, NULL, NULL);
        free(srv->queue[i].text);
    }
    srv->n_queued = 0;
}

/* A batch stream's waiting rows as one message: {"topic": ..., "seq": n, "rows": [...]}. */
static void batch_send(td_server *srv, srv_subscription *s)
{
    srv_batch *b = &s->batch;
    if (b->n_rows == 0)
        return;
    char head[160];
    /* the topic frame is a valid batch subscription: digits and letters only, no escapes */
    int n = snprintf(head, sizeof head, "{\"topic\":\"%s\",\"seq\":%llu,\"rows\":[", s->prefix,
                     (unsigned long long)(b->seq + 1));
    char *text = malloc((size_t)n + b->len + 3);
    if (!text) {
        srv_log(&srv->log, TD_LOG_ERROR, "out of memory sending a batch of %d stress rows", b->n_rows);
    } else {
        memcpy(text, head, (size_t)n);
        memcpy(text + n, b->rows, b->len);
        memcpy(text + n + b->len, "]}", 3);
        b->seq++;
        b->rows_sent += (uint64_t)b->n_rows;
        if (srv->stream)
            send_parts(srv, s->prefix, s->len, text, 0, NULL, NULL);
        free(text);
    }
    b->len = 0;
    b->n_rows = 0;
}

void srv_streams_flush(td_server *srv, bool force)
{
    flush_queue(srv, force);
    double now = -1;
    for (int k = 0; srv->n_batch > 0 && k < srv->n_subs; k++) {
        srv_batch *b = &srv->subs[k].batch;
        if (b->interval_ms == 0 || b->n_rows == 0)
            continue;
        if (!force && now < 0)
            now = srv_now();
        if (force || now - b->since >= 1e-3 * b->interval_ms)
            batch_send(srv, &srv->subs[k]);
    }
}

/* One row into a batch stream: its message goes first if the row would take it past
   SRV_STREAM_BATCH_BYTES, and at once if the row alone reaches that. */
static void batch_append(td_server *srv, srv_subscription *s, const char *row, size_t len)
{
    srv_batch *b = &s->batch;
    if (b->n_rows > 0 && b->len + 1 + len > SRV_STREAM_BATCH_BYTES)
        batch_send(srv, s);
    if (b->len + len + 1 > b->cap) {
        size_t cap = b->cap ? b->cap : 4096;
        while (cap < b->len + len + 1)
            cap *= 2;
        char *r = realloc(b->rows, cap);
        if (!r) {
            srv_log(&srv->log, TD_LOG_ERROR, "out of memory for a batch of stress rows: a row lost");
            return;
        }
        b->rows = r;
        b->cap = cap;
    }
    if (b->n_rows == 0)
        b->since = srv_now();
    else
        b->rows[b->len++] = ',';
    memcpy(b->rows + b->len, row, len);
    b->len += len;
    b->n_rows++;
    if (b->len >= SRV_STREAM_BATCH_BYTES)
        batch_send(srv, s);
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

/* A header-only message (its text taken over) into the queue. */
static void queue_text(td_server *srv, const srv_topic *t, char *text)
{
    if (srv->n_queued >= batch_max(srv))
        flush_queue(srv, true);
    if (srv->n_queued == 0)
        srv->queued_since = srv_now();
    srv->queue[srv->n_queued].topic = t->name;
    srv->queue[srv->n_queued].text = text;
    srv->n_queued++;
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
        queue_text(srv, t, text);
        return;
    }
    flush_queue(srv, true);
    fit_hwm(srv, strlen(t->name) + strlen(text), n_frames, sizes);
    send_parts(srv, t->name, strlen(t->name), text, n_frames, frames, sizes);
    free(text);
}

void srv_stream_send(td_server *srv, srv_topic *t, cJSON *header, int n_frames, void *const *frames,
                    const size_t *sizes)
{
    send_message(srv, t, header, n_frames, frames, sizes);
}

/* The ensemble's sample (td_ens_sample_json: means, _se, replicas, per_replica when the
   scene asks) and the steady estimate, printed: a stress row. NULL on failure (warned). */
static char *stress_row(td_server *srv)
{
    td_error err = {0};
    const td_ens_obs *obs = srv_measure(srv, &err);
    if (!obs) {
        srv_warn(srv, "stress not measured: %s", err.msg);
        return NULL;
    }
    bool in_protocol = srv->schedule_loaded;
    cJSON *h = td_ens_sample_json(srv->ens, obs, in_protocol ? &srv->cursor : NULL, srv_per_replica(srv));
    if (!h)
        return NULL;
    cJSON_AddItemToObject(h, "steady", srv_steady_json(srv));
    char *row = srv_json_print(h, false);
    cJSON_Delete(h);
    if (!row)
        srv_log(&srv->log, TD_LOG_ERROR, "out of memory printing a stress row");
    return row;
}

static bool batch_takes(const srv_batch *b)
{
    return b->interval_ms > 0 && b->samples % b->keep == 0;
}

/* A stress sample is due: the row is made once, for the stress topic's subscribers (a
   message of its own: the row with topic and seq added, as srv_json_print would print
   them) and for every batch stream that keeps this sample. None wants it: nothing made. */
static void publish_stress(td_server *srv)
{
    srv_topic *t = &srv->topics[SRV_TOPIC_STRESS];
    bool any = t->subscribers > 0;
    for (int k = 0; !any && k < srv->n_subs; k++)
        any = batch_takes(&srv->subs[k].batch);
    char *row = any ? stress_row(srv) : NULL;
    size_t len = row ? strlen(row) : 0;
    for (int k = 0; k < srv->n_subs; k++) {
        srv_batch *b = &srv->subs[k].batch;
        if (row && batch_takes(b))
            batch_append(srv, &srv->subs[k], row, len);
        if (b->interval_ms > 0)
            b->samples++;
    }
    if (row && t->subscribers > 0 && len > 2 && row[len - 1] == '}') {
        char tail[64];
        t->seq++;
        int n = snprintf(tail, sizeof tail, ",\"topic\":\"%s\",\"seq\":%llu}", t->name, (unsigned long long)t->seq);
        char *text = malloc(len + (size_t)n);
        if (text) {
            memcpy(text, row, len - 1);
            memcpy(text + len - 1, tail, (size_t)n + 1);
            queue_text(srv, t, text);
        } else {
            srv_log(&srv->log, TD_LOG_ERROR, "out of memory queueing a stress message");
        }
    }
    free(row);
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
    int batch_before = srv->n_batch;
    srv->n_batch = 0;
    for (int k = 0; k < srv->n_subs; k++)
        srv->n_batch += srv->subs[k].batch.interval_ms > 0;
    for (int i = 0; i < SRV_N_TOPICS; i++) {
        srv_topic *t = &srv->topics[i];
        int before = t->subscribers;
        int batches = i == SRV_TOPIC_STRESS ? srv->n_batch : 0; /* batch streams want the rows */
        int batches_before = i == SRV_TOPIC_STRESS ? batch_before : 0;
        size_t tl = strlen(t->name);
        t->subscribers = 0;
        for (int k = 0; k < srv->n_subs; k++)
            if (srv->subs[k].len <= tl && memcmp(srv->subs[k].prefix, t->name, srv->subs[k].len) == 0)
                t->subscribers += srv->subs[k].count;
        if (before + batches_before == 0 && t->subscribers + batches > 0 && t->has_cadence)
            schedule(srv, t);
        /* An on-demand viewer (the dashboard) subscribes to frame for each frame it draws:
           those come and go tens of times a second, so at debug level. */
        if (before != t->subscribers)
            srv_log(&srv->log, i == SRV_TOPIC_FRAME ? TD_LOG_DEBUG : TD_LOG_INFO, "topic %s: %d subscriber(s)",
                    t->name, t->subscribers);
    }
}

/* "batch:<interval>ms:<keep>x", from the table. */
static void batch_form(char *out, size_t size)
{
    int n = snprintf(out, size, "%s", BATCH_PREFIX);
    for (int f = 0; f < N_BATCH_FIELDS && n > 0 && (size_t)n < size; f++)
        n += snprintf(out + n, size - (size_t)n, "%s<%s>%s", f ? ":" : "", batch_fields[f].name, batch_fields[f].unit);
}

/* The fields of a batch subscription (p: what follows "batch:"), or false and why not. */
static bool batch_parse(const char *p, size_t len, int64_t *vals, char *why, size_t why_size)
{
    size_t i = 0;
    for (int f = 0; f < N_BATCH_FIELDS; f++) {
        const batch_field *bf = &batch_fields[f];
        size_t start = i, ul = strlen(bf->unit);
        int64_t v = 0;
        while (i < len && p[i] >= '0' && p[i] <= '9') {
            if (i - start < 15)
                v = v * 10 + (p[i] - '0');
            i++;
        }
        if (i == start || (p[start] == '0' && i - start > 1) || len - i < ul || memcmp(p + i, bf->unit, ul) != 0) {
            snprintf(why, why_size, "expected %s: a decimal without sign or leading zero, then \"%s\"", bf->name,
                     bf->unit);
            return false;
        }
        if (i - start >= 15 || v < bf->min || v > bf->max) {
            snprintf(why, why_size, "%s %.*s%s out of range %lld..%lld", bf->name, (int)(i - start > 20 ? 20 : i - start),
                     p + start, i - start > 20 ? "..." : "", (long long)bf->min, (long long)bf->max);
            return false;
        }
        i += ul;
        vals[f] = v;
        if (f + 1 < N_BATCH_FIELDS) {
            if (i >= len || p[i] != ':') {
                snprintf(why, why_size, "expected \":\" after %s", bf->name);
                return false;
            }
            i++;
        }
    }
    if (i != len) {
        snprintf(why, why_size, "unexpected characters after %s", batch_fields[N_BATCH_FIELDS - 1].name);
        return false;
    }
    return true;
}

/* A malformed batch subscription: logged, a warning event, and one message on its own topic
   frame (so its subscriber learns why it gets no rows): seq 0 and the error. */
static void batch_refuse(td_server *srv, const srv_subscription *s, const char *why)
{
    char shown[80], form[64], msg[400];
    jr_sanitize(s->prefix, shown, sizeof shown, 64);
    batch_form(form, sizeof form);
    snprintf(msg, sizeof msg, "batch subscription \"%s\": %s (the form is %s)", shown, why, form);
    srv_warn(srv, "%s", msg);
    cJSON *h = cJSON_CreateObject();
    cJSON_AddStringToObject(h, "topic", shown);
    cJSON_AddNumberToObject(h, "seq", 0);
    cJSON *e = cJSON_AddObjectToObject(h, "error");
    cJSON_AddNumberToObject(e, "code", JR_INVALID_PARAMS);
    cJSON_AddStringToObject(e, "message", msg);
    char *text = srv_json_print(h, false);
    cJSON_Delete(h);
    if (text && srv->stream)
        send_parts(srv, s->prefix, s->len, text, 0, NULL, NULL);
    free(text);
}

/* A subscribe message: a new prefix of the batch form starts its stream; a malformed one is
   refused (at every subscribe message). */
static void batch_subscribed(td_server *srv, srv_subscription *s, bool is_new)
{
    size_t pl = strlen(BATCH_PREFIX);
    if (s->len < pl || memcmp(s->prefix, BATCH_PREFIX, pl) != 0)
        return;
    int64_t vals[N_BATCH_FIELDS];
    char why[200];
    if (!batch_parse(s->prefix + pl, s->len - pl, vals, why, sizeof why)) {
        batch_refuse(srv, s, why);
        return;
    }
    if (!is_new)
        return;
    s->batch.interval_ms = (int)vals[0];
    s->batch.keep = vals[1];
    srv_log(&srv->log, TD_LOG_INFO, "batch stream %s: every %lld-th stress row, at most every %d ms", s->prefix,
            (long long)s->batch.keep, s->batch.interval_ms);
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
        memset(&s[k].batch, 0, sizeof s[k].batch);
        srv->n_subs++;
    }
    if (subscribe)
        batch_subscribed(srv, &srv->subs[k], srv->subs[k].count == 0);
    /* each subscribe message covering frame asks for one (an unsubscribe cancels nothing:
       the frame goes only to whoever is still subscribed) */
    if (subscribe && plen <= strlen("frame") && memcmp(prefix, "frame", plen) == 0)
        srv->topics[SRV_TOPIC_FRAME].requested = true;
    srv->subs[k].count += subscribe ? 1 : -1;
    if (srv->subs[k].count <= 0) {
        free(srv->subs[k].prefix);
        free(srv->subs[k].batch.rows); /* rows nobody is left to read */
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

cJSON *srv_topic_names_json(const td_server *srv)
{
    cJSON *a = cJSON_CreateArray();
    for (int i = 0; i < SRV_N_TOPICS; i++)
        cJSON_AddItemToArray(a, cJSON_CreateString(srv->topics[i].name));
    cJSON_AddItemToArray(a, cJSON_CreateString("batch")); /* batch:<interval>ms:<keep>x streams */
    return a;
}

cJSON *srv_batch_json(const td_server *srv)
{
    cJSON *o = cJSON_CreateObject();
    char form[64];
    batch_form(form, sizeof form);
    cJSON_AddStringToObject(o, "form", form);
    cJSON *fields = cJSON_AddArrayToObject(o, "fields");
    for (int f = 0; f < N_BATCH_FIELDS; f++) {
        cJSON *x = cJSON_CreateObject();
        cJSON_AddStringToObject(x, "name", batch_fields[f].name);
        cJSON_AddStringToObject(x, "unit", batch_fields[f].unit);
        cJSON_AddNumberToObject(x, "min", (double)batch_fields[f].min);
        cJSON_AddNumberToObject(x, "max", (double)batch_fields[f].max);
        cJSON_AddStringToObject(x, "doc", batch_fields[f].doc);
        cJSON_AddItemToArray(fields, x);
    }
    cJSON *streams = cJSON_AddArrayToObject(o, "streams");
    for (int k = 0; k < srv->n_subs; k++) {
        const srv_subscription *s = &srv->subs[k];
        if (s->batch.interval_ms == 0)
            continue;
        cJSON *x = cJSON_CreateObject();
        cJSON_AddStringToObject(x, "topic", s->prefix);
        cJSON_AddNumberToObject(x, "subscribers", s->count);
        cJSON_AddNumberToObject(x, "interval_ms", s->batch.interval_ms);
        cJSON_AddNumberToObject(x, "keep", (double)s->batch.keep);
        cJSON_AddNumberToObject(x, "seq", (double)s->batch.seq);
        cJSON_AddNumberToObject(x, "rows", (double)s->batch.rows_sent);
        cJSON_AddItemToArray(streams, x);
    }
    return o;
}

cJSON *srv_sequences_json(const td_server *srv)
{
    cJSON *o = cJSON_CreateObject();
    for (int i = 0; i < SRV_N_TOPICS; i++)
        cJSON_AddNumberToObject(o, srv->topics[i].name, (double)srv->topics[i].seq);
    return o;
}
