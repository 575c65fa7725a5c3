/* The ensemble's data, shared by src/ensemble's files only. */
#ifndef TD_ENS_INTERNAL_H
#define TD_ENS_INTERNAL_H

#include "tissued/ensemble.h"
#include "tissued/pool.h"

struct td_ens {
    int replicas, threads;
    td_sim **sims;       /* replicas */
    td_pool *pool;       /* threads; R = 1: attached to sims[0]; R > 1: runs the replicas */
    int64_t *prepare_t1; /* replicas: preparation T1 counts */
    td_state *saved;     /* replicas: each replica at the start of a td_ens_step (R > 1) */
};

/* "replica r: msg" when the ensemble has several replicas, msg alone for one. */
td_status td_ens_fail_replica(const td_ens *e, int r, const td_error *e_r, td_error *err);

#endif
