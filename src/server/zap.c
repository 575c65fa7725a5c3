/*
 * The ZAP handler and the roles (zap.h).
 */
#include "zap.h"

#include <stdio.h>
#include <string.h>

#include <zmq.h>

#define ZAP_MAX_FRAMES 16

td_status srv_auth_load(srv_auth *a, const char *secret_file, const char *controllers_dir,
                        const char *observers_dir, td_error *err)
{
    memset(a, 0, sizeof *a);
    if (!secret_file)
        return TD_OK;
    if (!controllers_dir)
        return td_fail(err, TD_ERR_INVALID,
                       "--curve-secret needs --controllers DIR (the controllers' public NAME.key files)");
    td_status s = td_cert_load(secret_file, true, &a->server, err);
    if (s == TD_OK)
        s = td_keyring_load(controllers_dir, &a->controllers, err);
    if (s == TD_OK && observers_dir)
        s = td_keyring_load(observers_dir, &a->observers, err);
    if (s != TD_OK) {
        srv_auth_free(a);
        return s;
    }
    a->curve = true;
    return TD_OK;
}

void srv_auth_free(srv_auth *a)
{
    td_keyring_free(&a->controllers);
    td_keyring_free(&a->observers);
    memset(a, 0, sizeof *a);
}

static bool frame_is(const unsigned char *f, size_t n, const char *s)
{
    return n == strlen(s) && memcmp(f, s, n) == 0;
}

/* A key file's name without ".key", in printable ASCII, for the user id and the log. */
static void key_name(const char *file, char *out, size_t n)
{
    size_t len = strlen(file);
    if (len >= 4 && strcmp(file + len - 4, ".key") == 0)
        len -= 4;
    size_t k = 0;
    for (size_t i = 0; i < len && k + 1 < n && k < 48; i++)
        out[k++] = (file[i] > 0x20 && file[i] < 0x7f) ? file[i] : '_';
    out[k] = '\0';
}

void srv_zap_decide(const srv_auth *a, int n_frames, const unsigned char *const *frames,
                    const size_t *sizes, srv_zap_decision *d)
{
    memset(d, 0, sizeof *d);
    d->status = "400";
    d->text = "refused";
    /* version, request id, domain, address, routing id, mechanism, credentials... */
    if (n_frames < 6 || !frame_is(frames[0], sizes[0], "1.0"))
        return; /* not a ZAP 1.0 request: nothing sensible to reply to */
    if (sizes[1] > sizeof d->request_id)
        return;
    memcpy(d->request_id, frames[1], sizes[1]);
    d->request_id_len = sizes[1];
    d->answerable = true;
    size_t al = sizes[3] < sizeof d->address - 1 ? sizes[3] : sizeof d->address - 1;
    for (size_t i = 0; i < al; i++)
        d->address[i] = (frames[3][i] >= 0x20 && frames[3][i] < 0x7f) ? (char)frames[3][i] : '?';
    d->address[al] = '\0';
    if (!frame_is(frames[5], sizes[5], "CURVE")) {
        d->text = "only CURVE clients are served";
        return;
    }
    if (n_frames != 7 || sizes[6] != TD_KEY_BYTES) {
        d->status = "500";
        d->text = "malformed CURVE credentials";
        return;
    }
    if (!zmq_z85_encode(d->key_z85, frames[6], TD_KEY_BYTES)) {
        d->status = "500";
        d->text = "malformed CURVE credentials";
        return;
    }
    if (!a || !a->curve) {
        d->text = "authentication is not configured";
        return;
    }
    char name[64];
    int i = td_keyring_find(&a->controllers, d->key_z85);
    const char *role = "controller";
    if (i >= 0) {
        key_name(a->controllers.names[i], name, sizeof name);
    } else if ((i = td_keyring_find(&a->observers, d->key_z85)) >= 0) {
        key_name(a->observers.names[i], name, sizeof name);
        role = "observer";
    } else {
        d->text = "key not authorized";
        return;
    }
    snprintf(d->user_id, sizeof d->user_id, "%s:%s", role, name);
    d->accepted = true;
    d->status = "200";
    d->text = "OK";
}

srv_role srv_role_of_user(const char *user_id, bool curve)
{
    if (!curve)
        return SRV_ROLE_CONTROLLER;
    /* anything but an explicit controller tag gets the lesser role */
    if (user_id && strncmp(user_id, "controller:", 11) == 0)
        return SRV_ROLE_CONTROLLER;
    return SRV_ROLE_OBSERVER;
}

const char *srv_role_name(srv_role r)
{
    return r == SRV_ROLE_OBSERVER ? "observer" : "controller";
}

bool srv_zap_handle(void *zap, const srv_auth *a, const srv_logger *log)
{
    zmq_msg_t msgs[ZAP_MAX_FRAMES];
    const unsigned char *frames[ZAP_MAX_FRAMES];
    size_t sizes[ZAP_MAX_FRAMES];
    int n = 0, more = 1;
    bool any = false;
    while (more) {
        zmq_msg_t m;
        zmq_msg_init(&m);
        if (zmq_msg_recv(&m, zap, any ? 0 : ZMQ_DONTWAIT) < 0) {
            zmq_msg_close(&m);
            break;
        }
        any = true;
        more = zmq_msg_more(&m);
        if (n < ZAP_MAX_FRAMES) {
            msgs[n] = m;
            frames[n] = zmq_msg_data(&msgs[n]);
            sizes[n] = zmq_msg_size(&msgs[n]);
            n++;
        } else {
            zmq_msg_close(&m);
        }
    }
    if (!any)
        return false;
    srv_zap_decision d;
    srv_zap_decide(a, n, frames, sizes, &d);
    for (int i = 0; i < n; i++)
        zmq_msg_close(&msgs[i]);
    if (d.accepted)
        srv_log(log, TD_LOG_DEBUG, "CURVE client %s (%s) accepted from %s", d.user_id, d.key_z85,
                d.address);
    else
        srv_log(log, TD_LOG_WARN, "refused a connection from %s: %s (public key %s)", d.address,
                d.text, d.key_z85[0] ? d.key_z85 : "none");
    /* a REP socket must answer what it received, even a malformed request */
    const char *version = "1.0";
    zmq_send(zap, version, 3, ZMQ_SNDMORE);
    zmq_send(zap, d.request_id, d.request_id_len, ZMQ_SNDMORE);
    zmq_send(zap, d.status, 3, ZMQ_SNDMORE);
    zmq_send(zap, d.text, strlen(d.text), ZMQ_SNDMORE);
    zmq_send(zap, d.user_id, strlen(d.user_id), ZMQ_SNDMORE);
    zmq_send(zap, "", 0, 0);
    return true;
}
