/* Stream topics (streams.c): subscriptions, cadences, the send queue and events. */
#ifndef SRV_STREAMS_H
#define SRV_STREAMS_H

#include "server_internal.h"

void srv_streams_init(struct td_server *srv);
void srv_streams_free(struct td_server *srv);
/* Recompute when each cadence topic is next due, from the current state. */
void srv_streams_reschedule(struct td_server *srv);
/* Steps until the next due publication (INT64_MAX when none is due). */
int64_t srv_streams_steps_to_due(struct td_server *srv);
/* Publish whatever is due at the current state. */
void srv_streams_publish_due(struct td_server *srv);
/* Log a warning and publish it as an event of type "warning". */
void srv_warn(struct td_server *srv, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
/* An event (type, message may be NULL, data taken over, may be NULL). */
void srv_stream_event(struct td_server *srv, const char *type, const char *message, cJSON *data);
/* Publish one message on topic t: header (taken over; topic and seq are added) + binary frames. */
void srv_stream_send(struct td_server *srv, srv_topic *t, cJSON *header, int n_frames, void *const *frames,
                    const size_t *sizes);
/* Send the queued header-only messages: all now (force), or if the oldest waited long enough. */
void srv_streams_flush(struct td_server *srv, bool force);
/* Handle one XPUB subscription message. */
void srv_streams_subscription(struct td_server *srv, const unsigned char *msg, size_t len);
srv_topic *srv_topic_find(struct td_server *srv, const char *name);
cJSON *srv_topic_json(const srv_topic *t);
cJSON *srv_sequences_json(const struct td_server *srv);
/* hello's and help's "topics": the topic names, and "batch" (the batch streams). */
cJSON *srv_topic_names_json(const struct td_server *srv);
/* The stream reply's "batch": the subscription form, its fields (min, max, doc) and the
   batch streams now open (topic, subscribers, interval_ms, keep, seq, rows sent). */
cJSON *srv_batch_json(const struct td_server *srv);

#endif
