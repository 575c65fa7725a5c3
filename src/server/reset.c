/*
 * Building a new tissue off the loop (reset.h).
 *
 * The loop owns the job; the worker only touches the job (its own copy of the
 * scene and the sim it builds), never the server, and says `done` when it ends.
 * An abandoned job gets its cancel flag set (the engine's preparation stops within
 * a few hundred steps) and waits on srv->reset_gone until its thread is joined.
 */
#include "reset.h"

#include <pthread.h>
#include <signal.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>

#include "commands.h"
#include "run.h"
#include "streams.h"

struct srv_reset_job {
    pthread_t thread;
    atomic_int done;   /* the worker finished */
    atomic_int cancel; /* set by the loop: stop building */
    srv_reset_job *next; /* on srv->reset_gone */
    td_scene scene;
    int threads_flag;  /* tissued serve --threads (0: the scene's) */
    td_ens *ens;
    td_error err;
    srv_peer peer;    /* who asked, and the request id to answer */
    cJSON *id;
};

/* Join the worker (it has ended, or ends soon after cancel) and free the job. */
static void job_free(srv_reset_job *j)
{
    pthread_join(j->thread, NULL);
    td_ens_free(j->ens);
    td_scene_free(&j->scene);
    cJSON_Delete(j->id);
    free(j);
}

td_ens *srv_ens_build(const td_scene *sc, int threads_flag, const atomic_int *cancel, td_error *err)
{
    /* the scene's parser has checked the replica count against the machine's memory */
    /* tissued serve --threads wins over the scene's "threads" */
    int threads = threads_flag > 0 ? threads_flag : td_scene_threads(sc);
    return td_ens_create(sc, sc->replicas, threads, cancel, err);
}

static void *build(void *arg)
{
    srv_reset_job *j = arg;
    j->ens = srv_ens_build(&j->scene, j->threads_flag, &j->cancel, &j->err);
    atomic_store(&j->done, 1);
    return NULL;
}

cJSON *srv_reset_install(td_server *srv, td_scene *sc, td_ens *ens)
{
    td_error e = {0};
    int64_t t1 = td_ens_prepare_t1(ens, 0);
    /* The new tissue replaces the old one only once it exists. */
    srv_replace_tissue(srv, ens, sc, "the tissue was reset");
    if (srv->scene.n_stages > 0) {
        td_stage *copy = malloc(sizeof(td_stage) * (size_t)srv->scene.n_stages);
        if (copy) {
            memcpy(copy, srv->scene.stages, sizeof(td_stage) * (size_t)srv->scene.n_stages);
            if (srv_schedule_install(srv, copy, srv->scene.n_stages, &e) != TD_OK)
                srv_warn(srv, "scene protocol not started: %s", e.msg);
        }
    }
    srv_streams_reschedule(srv);
    cJSON *r = cJSON_CreateObject();
    srv_add_state(r, srv);
    cJSON_AddStringToObject(r, "state", srv->running ? "running" : "paused");
    cJSON_AddItemToObject(r, "fixed", srv_fixed_json(srv));
    cJSON_AddNumberToObject(r, "t1_during_prepare", (double)t1);
    cJSON_AddNumberToObject(r, "replicas", td_ens_replicas(srv->ens));
    cJSON_AddNumberToObject(r, "threads", td_ens_threads(srv->ens));
    cJSON_AddStringToObject(r, "name", srv->scene.name ? srv->scene.name : "");
    srv_stream_event(srv, "reset", NULL, cJSON_Duplicate(r, 1));
    return r;
}

bool srv_reset_start(td_server *srv, td_scene *sc, const srv_call *call, srv_rpc_error *err)
{
    srv_reset_job *j = calloc(1, sizeof *j);
    cJSON *id = call->id ? cJSON_Duplicate(call->id, 1) : NULL;
    if (!j || (call->id && !id)) {
        free(j);
        cJSON_Delete(id);
        srv_rpc_error_set(err, JR_INTERNAL_ERROR, "out of memory");
        return false;
    }
    j->scene = *sc;
    j->threads_flag = srv->threads_flag;
    j->peer = *call->peer;
    j->id = id;
    atomic_init(&j->done, 0);
    atomic_init(&j->cancel, 0);
    /* signals stay with the loop's thread (its poll wakes with EINTR) */
    sigset_t all, old;
    sigfillset(&all);
    pthread_sigmask(SIG_SETMASK, &all, &old);
    int rc = pthread_create(&j->thread, NULL, build, j);
    pthread_sigmask(SIG_SETMASK, &old, NULL);
    if (rc != 0) {
        cJSON_Delete(j->id);
        free(j); /* the scene stays the caller's */
        srv_rpc_error_set(err, JR_INTERNAL_ERROR, "cannot start a thread to build the tissue");
        return false;
    }
    memset(sc, 0, sizeof *sc);
    srv->reset_job = j;
    srv_log(&srv->log, TD_LOG_INFO, "building a new tissue (%d x %d cells) for %s",
            j->scene.lattice.cols, j->scene.lattice.rows, j->peer.who[0] ? j->peer.who : "a client");
    return true;
}

bool srv_reset_pending(const td_server *srv)
{
    return srv->reset_job != NULL;
}

static void answer(td_server *srv, srv_reset_job *j, cJSON *reply)
{
    if (j->id)
        srv_send_reply(srv, &j->peer, reply);
    else
        cJSON_Delete(reply); /* a notification */
}

void srv_reset_poll(td_server *srv)
{
    /* abandoned builds that have stopped: join and free them */
    for (srv_reset_job **p = &srv->reset_gone; *p;) {
        srv_reset_job *g = *p;
        if (atomic_load(&g->done)) {
            *p = g->next;
            job_free(g);
        } else {
            p = &g->next;
        }
    }
    srv_reset_job *j = srv->reset_job;
    if (!j || !atomic_load(&j->done))
        return;
    srv->reset_job = NULL;
    if (!j->ens) {
        srv_log(&srv->log, TD_LOG_INFO, "reset failed: %s", j->err.msg);
        answer(srv, j, jr_error(j->id, j->err.code == TD_ERR_UNSTABLE ? TD_RPC_UNSTABLE : TD_RPC_SCENE,
                                j->err.msg, NULL));
    } else {
        td_ens *ens = j->ens;
        j->ens = NULL;
        cJSON *r = srv_reset_install(srv, &j->scene, ens);
        srv_log(&srv->log, TD_LOG_INFO, "reset: new tissue installed");
        answer(srv, j, jr_result(j->id, r));
    }
    job_free(j);
}

void srv_reset_abandon(td_server *srv, int code, const char *why)
{
    srv_reset_job *j = srv->reset_job;
    if (!j)
        return;
    srv->reset_job = NULL;
    answer(srv, j, jr_error(j->id, code, why, NULL));
    srv_log(&srv->log, TD_LOG_INFO, "reset abandoned: %s", why);
    atomic_store(&j->cancel, 1);
    j->next = srv->reset_gone;
    srv->reset_gone = j; /* joined by srv_reset_poll once it has stopped */
}

void srv_reset_free(td_server *srv)
{
    srv_reset_abandon(srv, TD_RPC_SHUTTING_DOWN, "the server is stopping");
    while (srv->reset_gone) {
        srv_reset_job *g = srv->reset_gone;
        srv->reset_gone = g->next;
        job_free(g); /* cancelled: the wait is a few hundred steps at most */
    }
}
