/*
 * ZeroMQ CURVE certificates in the format CZMQ and pyzmq's zmq.auth write:
 * NAME.key holds the public key, NAME.key_secret the public and the secret
 * key, each a Z85 string (40 characters for 32 bytes) in a ZPL text
 * ("curve" section, public-key = "...", secret-key = "..."). Keys made by
 * either tool work with the other.
 *
 * No server state: the daemon (CURVE server, ZAP handler), `tissued keygen`
 * and tissuectl use it. Errors name the file and say what is wrong; they never
 * contain a secret key.
 */
#ifndef TD_KEYS_H
#define TD_KEYS_H

#include <stdbool.h>
#include <stddef.h>

#include "tissued/engine.h" /* td_status, td_error, td_fail */

#define TD_KEY_BYTES 32
#define TD_KEY_Z85 41 /* 40 characters and a NUL */

typedef struct {
    char public_z85[TD_KEY_Z85];
    char secret_z85[TD_KEY_Z85]; /* "" in a public certificate */
} td_cert;

/* Read a certificate. want_secret: the file must hold a secret key, and must not be readable
   or writable by group or others (a loose secret is refused, as ssh does). TD_OK, or
   TD_ERR_INVALID / TD_ERR_NOMEM with err's message naming the file (out is then zeroed). */
td_status td_cert_load(const char *path, bool want_secret, td_cert *out, td_error *err);

/* tissued keygen: a new key pair as BASE.key (mode 0644) and BASE.key_secret (mode 0600),
   neither of which may exist already. TD_OK or an error in err. */
td_status td_cert_generate(const char *base, td_cert *out, td_error *err);

/* A set of public keys (Z85): a directory of client certificates, like authorized_keys. */
typedef struct {
    char (*keys)[TD_KEY_Z85];
    char **names; /* the file each came from, without the directory */
    int n;
} td_keyring;

/* Load every NAME.key file in dir (other files are ignored). A malformed one fails the whole
   load, naming it (ring is then empty). TD_OK or an error in err. */
td_status td_keyring_load(const char *dir, td_keyring *ring, td_error *err);
void td_keyring_free(td_keyring *ring);
/* The index of the key (Z85) in the ring, or -1. */
int td_keyring_find(const td_keyring *ring, const char *z85);

/* main for `tissued keygen NAME` (keys.c). */
int tissued_keygen_main(int argc, char **argv);

#endif
