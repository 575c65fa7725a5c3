/* The ensemble's measurement and the steady-state estimate in the server (observe.c). */
#ifndef SRV_OBSERVE_H
#define SRV_OBSERVE_H

#include <stdbool.h>
#include <stdint.h>

#include <cjson/cJSON.h>

#include "server_internal.h"

/* The ensemble's observables at the present step, measured once per step and parameter set
   (the stress stream and the steady estimate share them). NULL on failure (err filled). */
const td_ens_obs *srv_measure(struct td_server *srv, td_error *err);

/* The server has a new ensemble (create, reset, restore): a new estimate for its R replicas,
   started at its present state. false: out of memory (err filled). */
bool srv_observe_start(struct td_server *srv, td_error *err);
void srv_observe_replaced(struct td_server *srv);
void srv_observe_free(struct td_server *srv);

/* After anything that may have changed the parameters (set, a stage entered): if they
   differ from those the estimate started with, it starts over at the present step. */
void srv_steady_params_changed(struct td_server *srv);
/* A stage entered: a parameter change starts the estimate over, as above; the same
   parameters keep its samples but re-arm its sticky flag (td_steady_rearm). */
void srv_steady_stage_entered(struct td_server *srv);
/* The periodic duty (run.c's duties[]): steps to the next sample, and the sampling. */
int64_t srv_steady_steps_to_due(struct td_server *srv);
void srv_steady_after_steps(struct td_server *srv);
/* The steady flag (sticky since the last restart or re-arm: steady.h rule 5). */
bool srv_steady_now(const struct td_server *srv);
/* The "steady" object of the stress stream, status and run_until's reply. */
cJSON *srv_steady_json(const struct td_server *srv);

#endif
