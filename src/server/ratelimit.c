/* Per-connection request rate (ratelimit.h). */
#include "ratelimit.h"

#include <stdlib.h>
#include <string.h>

static unsigned hash(const unsigned char *b, size_t n)
{
    unsigned h = 2166136261u;
    for (size_t i = 0; i < n; i++)
        h = (h ^ b[i]) * 16777619u;
    return h;
}

static srv_bucket *find(td_server *srv, const srv_peer *peer, double now)
{
    if (!srv->buckets) {
        srv->buckets = calloc(SRV_PEER_TABLE, sizeof *srv->buckets);
        if (!srv->buckets)
            return NULL;
    }
    unsigned h = hash(peer->id, peer->id_len) % SRV_PEER_TABLE;
    srv_bucket *oldest = NULL;
    for (int k = 0; k < 8; k++) { /* a short probe: the longest idle slot in it is reused */
        srv_bucket *b = &srv->buckets[(h + (unsigned)k) % SRV_PEER_TABLE];
        if (b->used && b->id_len == peer->id_len && memcmp(b->id, peer->id, b->id_len) == 0)
            return b;
        if (!b->used) {
            oldest = b;
            break;
        }
        if (!oldest || b->last < oldest->last)
            oldest = b;
    }
    memset(oldest, 0, sizeof *oldest);
    oldest->used = true;
    memcpy(oldest->id, peer->id, peer->id_len);
    oldest->id_len = peer->id_len;
    oldest->tokens = srv->peer_burst;
    oldest->last = now;
    return oldest;
}

bool srv_limits_take(td_server *srv, const srv_peer *peer, int n, double *retry_ms)
{
    if (!peer || !peer->valid)
        return true; /* in process: no connection to be fair to */
    double now = srv_now();
    srv_bucket *b = find(srv, peer, now);
    if (!b)
        return true;
    b->tokens += (now - b->last) * srv->peer_rate;
    if (b->tokens > srv->peer_burst)
        b->tokens = srv->peer_burst;
    b->last = now;
    if (b->tokens >= n) {
        b->tokens -= n;
        return true;
    }
    if (retry_ms)
        *retry_ms = 1e3 * ((double)n - b->tokens) / srv->peer_rate;
    return false;
}
