/*
 * CURVE authentication and roles (issue 13). With --curve-secret both sockets
 * are CURVE servers and a ZAP handler (RFC 27) in the server's own loop
 * answers libzmq's requests on inproc://zeromq.zap.01: a client key listed in
 * --controllers or --observers is accepted and its connection tagged with a
 * ZMQ user id "controller:NAME" or "observer:NAME" (NAME: the key file's name
 * without .key), which every message carries ("User-Id" property, read per
 * message in loop.c); any other key is refused and logged with the public key.
 */
#ifndef SRV_ZAP_H
#define SRV_ZAP_H

#include <stdbool.h>
#include <stddef.h>

#include "keys.h"
#include "log.h"

/* Who may do what: a command's row says the least role it needs (commands.h). */
typedef enum { SRV_ROLE_CONTROLLER = 0, SRV_ROLE_OBSERVER = 1 } srv_role;

typedef struct {
    bool curve;              /* false: no authentication (loopback, or --insecure) */
    td_cert server;          /* the server's own key pair */
    td_keyring controllers, observers;
} srv_auth;

/* Load the server's secret and the key directories (observers_dir may be NULL); no
   secret_file: no authentication. TD_OK, or an error in err (a is then empty). */
td_status srv_auth_load(srv_auth *a, const char *secret_file, const char *controllers_dir,
                        const char *observers_dir, td_error *err);
void srv_auth_free(srv_auth *a);

/* The decision on one ZAP request, from its frames (pure: the fuzz target calls it). */
typedef struct {
    char request_id[256];
    size_t request_id_len;
    bool answerable;      /* a well-formed request that deserves a reply */
    bool accepted;
    const char *status;   /* "200", "400" or "500" */
    const char *text;
    char user_id[96];     /* "controller:NAME" / "observer:NAME" when accepted */
    char key_z85[TD_KEY_Z85]; /* the client's public key (CURVE), "" when none */
    char address[64];     /* the client's IP address as libzmq gave it */
} srv_zap_decision;

void srv_zap_decide(const srv_auth *a, int n_frames, const unsigned char *const *frames,
                    const size_t *sizes, srv_zap_decision *d);

/* The role a message's "User-Id" gives (NULL: no authentication, full control). */
srv_role srv_role_of_user(const char *user_id, bool curve);
const char *srv_role_name(srv_role r);

/* Read one request from the ZAP socket, decide, log a refusal, reply. false: none waiting. */
bool srv_zap_handle(void *zap_socket, const srv_auth *a, const srv_logger *log);

#endif
