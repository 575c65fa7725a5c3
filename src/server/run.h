/* Stepping in slices (run.c): the stage schedule, goals, pausing and instability. */
#ifndef SRV_RUN_H
#define SRV_RUN_H

#include "commands.h"
#include "server_internal.h"

/* Step for up to budget_s seconds and at most max_steps steps, stopping at every boundary. */
void srv_run_slice(struct td_server *srv, double budget_s, int64_t max_steps);
void srv_goal_cancel(struct td_server *srv, int code, const char *why);
/* false when out of memory (then no reply would ever come: the caller answers an error). */
bool srv_goal_add_waiter(struct td_server *srv, const srv_call *call);
/* Drop (without a reply) the waiters for which gone() is true: those whose connection has
   closed (conns.c), a client interrupted while waiting. The goal itself stays. Returns how
   many were dropped. */
int srv_goal_drop_waiters(struct td_server *srv,
                          bool (*gone)(const struct td_server *srv, const srv_peer *peer));
/* true when the goal is already met by the current state (then it completes at once). */
bool srv_goal_check(struct td_server *srv);
void srv_schedule_clear(struct td_server *srv);
/* Put a new tissue in place of the current one (reset, restore): cancels the goal (its
   waiters get -32003 with why), clears the schedule, frees the old ensemble and scene, takes
   over ens and *sc (zeroed), clears the instability, restarts the steady estimate and
   reschedules the streams. */
void srv_replace_tissue(struct td_server *srv, td_ens *ens, td_scene *sc, const char *why);
/* Install and begin stages (taken over); publishes stage_entered. */
td_status srv_schedule_install(struct td_server *srv, td_stage *stages, int n, td_error *err);
void srv_set_paused(struct td_server *srv, const char *reason);
void srv_set_running(struct td_server *srv);


/* Steps needed from (now) to reach a target time or strain with the present params. */
int64_t srv_steps_to_time(double now, double target, double dt);
int64_t srv_steps_to_strain(double now, double target, double rate_dt);

#endif
