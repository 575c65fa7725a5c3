/*
 * `reset` builds and prepares the new tissue on a worker thread (reset.c), so
 * the loop goes on answering (status, get, ...), stepping the old tissue and
 * honouring signals within one slice; the reply comes when the new tissue is
 * installed. `reset {"cancel": true}` abandons a build (its reply: -32003).
 * The engine has no global state, so a second td_sim built on another thread
 * is safe. In process (no sockets) the build happens in the call, as before.
 */
#ifndef SRV_RESET_H
#define SRV_RESET_H

#include <stdatomic.h>
#include <stdbool.h>
#include <stdint.h>

#include "commands.h"

struct td_server;
typedef struct srv_reset_job srv_reset_job;

/* Build and prepare sc's ensemble (its ensemble.replicas, threads_flag > 0 winning over its
   "threads"); cancellable (cancel may be NULL). Touches no server:
   the reset worker calls it. */
td_ens *srv_ens_build(const td_scene *sc, int threads_flag, const atomic_int *cancel, td_error *err);
/* Replace the tissue by ens, built from sc (both taken over); the reply's result. */
cJSON *srv_reset_install(struct td_server *srv, td_scene *sc, td_ens *ens);

/* Start building sc (taken over) for the caller, who gets the reply later. false: no thread
   could be started (err filled). */
bool srv_reset_start(struct td_server *srv, td_scene *sc, const srv_call *call, srv_rpc_error *err);
bool srv_reset_pending(const struct td_server *srv);
/* In the loop: install a finished build and answer its caller. */
void srv_reset_poll(struct td_server *srv);
/* Abandon a build in progress (its caller gets code/why): it is told to stop, and
   srv_reset_poll joins its thread and frees what it made once it has. */
void srv_reset_abandon(struct td_server *srv, int code, const char *why);
/* At shutdown: abandon the build in progress and join every abandoned thread. */
void srv_reset_free(struct td_server *srv);

#endif
