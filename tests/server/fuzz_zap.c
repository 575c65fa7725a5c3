/*
 * Fuzz target for the ZAP handler's decision (src/server/zap.c, srv_zap_decide):
 * whatever frames arrive on inproc://zeromq.zap.01, the decision never crashes,
 * and a connection is accepted only for a well-formed ZAP 1.0 CURVE request
 * whose 32-byte key is listed, with the role of the list it is in.
 *
 * Input: frames, each a length byte followed by that many bytes (at most 16 frames).
 * With -DTISSUED_LIBFUZZER a libFuzzer target (fuzz_short.sh); without, main()
 * replays the files named on the command line and every prefix of each.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <zmq.h>

#include "zap.h"

/* ZeroMQ's RFC 26 test keys: one controller, one observer. */
static const char *controller_key = "Yne@$w-vo<fVvi]a<NY6T1ed:M$fCG*[IaLV{hID";
static const char *observer_key = "rq:rM>}U?@Lns47E1%kR.o@n%FcmmsL/@{H8]yf7";

static void ring_of_one(td_keyring *r, const char *key, const char *name)
{
    static char keys[2][TD_KEY_Z85];
    static char *names[2];
    static int k;
    memcpy(keys[k], key, TD_KEY_Z85);
    names[k] = (char *)name;
    r->keys = &keys[k];
    r->names = &names[k];
    r->n = 1;
    k = (k + 1) % 2;
}

static void check(bool ok, const char *what)
{
    if (!ok) {
        fprintf(stderr, "fuzz_zap: %s\n", what);
        abort();
    }
}

int LLVMFuzzerTestOneInput(const unsigned char *data, size_t size);
int LLVMFuzzerTestOneInput(const unsigned char *data, size_t size)
{
    static srv_auth a;
    if (!a.curve) {
        a.curve = true;
        ring_of_one(&a.controllers, controller_key, "alice.key");
        ring_of_one(&a.observers, observer_key, "bob.key");
    }
    const unsigned char *frames[16];
    size_t sizes[16];
    int n = 0;
    size_t p = 0;
    while (p < size && n < 16) {
        size_t len = data[p++];
        if (len > size - p)
            len = size - p;
        frames[n] = data + p;
        sizes[n] = len;
        n++;
        p += len;
    }
    srv_zap_decision d;
    srv_zap_decide(&a, n, frames, sizes, &d);
    check(strlen(d.status) == 3, "status is not three characters");
    check(d.request_id_len <= sizeof d.request_id, "request id overflows");
    if (d.accepted) {
        check(d.answerable && strcmp(d.status, "200") == 0, "accepted without 200");
        check(n == 7 && sizes[0] == 3 && memcmp(frames[0], "1.0", 3) == 0, "accepted a non-1.0 request");
        check(sizes[5] == 5 && memcmp(frames[5], "CURVE", 5) == 0, "accepted a non-CURVE mechanism");
        check(sizes[6] == 32, "accepted a key that is not 32 bytes");
        char z85[TD_KEY_Z85];
        zmq_z85_encode(z85, frames[6], 32);
        bool ctl = strcmp(z85, controller_key) == 0, obs = strcmp(z85, observer_key) == 0;
        check(ctl || obs, "accepted an unlisted key");
        check(strcmp(d.user_id, ctl ? "controller:alice" : "observer:bob") == 0, "wrong user id");
        check(srv_role_of_user(d.user_id, true) == (ctl ? SRV_ROLE_CONTROLLER : SRV_ROLE_OBSERVER),
              "the user id gives the wrong role");
    } else {
        check(strcmp(d.status, "200") != 0, "200 for a refusal");
        check(d.user_id[0] == '\0', "a user id for a refusal");
    }
    return 0;
}

#ifndef TISSUED_LIBFUZZER
#include "fuzz_replay.h"
int main(int argc, char **argv)
{
    return fuzz_replay_main("fuzz_zap", argc, argv);
}
#endif
