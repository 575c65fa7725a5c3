/*
 * ZeroMQ CURVE certificates (keys.h): reading, writing, directories of public keys.
 */
#define _XOPEN_SOURCE 700
#include "keys.h"

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include <zmq.h>

#define CERT_MAX_BYTES 65536

static int fail(char *msg, size_t n, const char *fmt, const char *a, const char *b)
{
    if (msg && n)
        snprintf(msg, n, fmt, a, b);
    return -1;
}

/* The last component of a path (messages name files, not where they live). */
static const char *base_of(const char *path)
{
    const char *s = strrchr(path, '/');
    return s ? s + 1 : path;
}

/* A Z85 key after "name": `name = "KEY"` (either quote, or none) on a line of its own. */
static int find_key(const char *text, const char *name, char out[TD_KEY_Z85])
{
    size_t nl = strlen(name);
    for (const char *line = text; line && *line; line = strchr(line, '\n') ? strchr(line, '\n') + 1 : NULL) {
        const char *p = line;
        while (*p == ' ' || *p == '\t')
            p++;
        if (*p == '#' || strncmp(p, name, nl) != 0)
            continue;
        p += nl;
        while (*p == ' ' || *p == '\t')
            p++;
        if (*p != '=')
            continue;
        p++;
        while (*p == ' ' || *p == '\t')
            p++;
        char quote = (*p == '"' || *p == '\'') ? *p++ : 0;
        size_t len = 0;
        while (p[len] && p[len] != '\n' && p[len] != '\r' && p[len] != quote && p[len] != ' ' &&
               p[len] != '\t')
            len++;
        if (len != TD_KEY_Z85 - 1)
            return -1;
        if (quote && p[len] != quote)
            return -1;
        memcpy(out, p, len);
        out[len] = '\0';
        uint8_t bin[TD_KEY_BYTES];
        return zmq_z85_decode(bin, out) ? 0 : -1;
    }
    return -1;
}

int td_cert_load(const char *path, bool want_secret, td_cert *out, char *msg, size_t msg_size)
{
    memset(out, 0, sizeof *out);
    const char *name = base_of(path);
    int fd = open(path, O_RDONLY | O_NOFOLLOW | O_CLOEXEC);
    if (fd < 0)
        return fail(msg, msg_size, "key file '%s': %s", name, strerror(errno));
    struct stat sb;
    if (fstat(fd, &sb) != 0 || !S_ISREG(sb.st_mode)) {
        close(fd);
        return fail(msg, msg_size, "key file '%s': %s", name, "not a regular file");
    }
    if (sb.st_size > CERT_MAX_BYTES) {
        close(fd);
        return fail(msg, msg_size, "key file '%s': %s", name, "too large for a certificate");
    }
    char *text = malloc((size_t)sb.st_size + 1);
    ssize_t got = text ? read(fd, text, (size_t)sb.st_size) : -1;
    close(fd);
    if (got < 0) {
        free(text);
        return fail(msg, msg_size, "key file '%s': %s", name, "cannot be read");
    }
    text[got] = '\0';
    int rc = 0;
    if (memchr(text, '\0', (size_t)got) || find_key(text, "public-key", out->public_z85) != 0)
        rc = fail(msg, msg_size, "key file '%s': %s", name,
                  "no valid public-key = \"<40 Z85 characters>\" line (not a ZeroMQ certificate)");
    else if (want_secret && find_key(text, "secret-key", out->secret_z85) != 0)
        rc = fail(msg, msg_size, "key file '%s': %s", name,
                  "no valid secret-key line (give the NAME.key_secret file, not NAME.key)");
    if (rc == 0 && want_secret && (sb.st_mode & 077)) {
        char mode[16];
        snprintf(mode, sizeof mode, "%04o", (unsigned)(sb.st_mode & 07777));
        rc = fail(msg, msg_size, "secret key file '%s' is open to other users (mode %s); "
                  "run chmod 600 on it", name, mode);
    }
    if (rc == 0 && want_secret) {
        /* the public key must be the secret key's: a mixed-up file is refused */
        char derived[TD_KEY_Z85];
        if (zmq_curve_public(derived, out->secret_z85) != 0 || strcmp(derived, out->public_z85) != 0)
            rc = fail(msg, msg_size, "key file '%s': %s", name,
                      "its public key does not belong to its secret key");
    }
    memset(text, 0, (size_t)got);
    free(text);
    if (rc != 0)
        memset(out, 0, sizeof *out);
    return rc;
}

static int write_cert(const char *path, mode_t mode, const td_cert *c, bool secret, char *msg,
                      size_t msg_size)
{
    int fd = open(path, O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, mode);
    if (fd < 0)
        return fail(msg, msg_size, "cannot create '%s': %s", path, strerror(errno));
    char stamp[32];
    time_t now = time(NULL);
    struct tm tm;
    gmtime_r(&now, &tm);
    strftime(stamp, sizeof stamp, "%Y-%m-%d %H:%M:%S", &tm);
    char text[1024];
    int n = snprintf(text, sizeof text,
                     "#   ****  Generated on %s by tissued keygen  ****\n"
                     "#   ZeroMQ CURVE %s Certificate\n"
                     "#   %s\n"
                     "\n"
                     "metadata\n"
                     "curve\n"
                     "    public-key = \"%s\"\n",
                     stamp, secret ? "**Secret**" : "Public",
                     secret ? "DO NOT PROVIDE THIS FILE TO OTHER USERS nor change its permissions."
                            : "Exchange securely, or use a secure mechanism to verify the contents.",
                     c->public_z85);
    if (secret)
        n += snprintf(text + n, sizeof text - (size_t)n, "    secret-key = \"%s\"\n", c->secret_z85);
    bool ok = write(fd, text, (size_t)n) == n && fsync(fd) == 0;
    memset(text, 0, sizeof text);
    if (close(fd) != 0 || !ok) {
        unlink(path);
        return fail(msg, msg_size, "writing '%s' failed: %s", path, strerror(errno));
    }
    return 0;
}

int td_cert_generate(const char *base, td_cert *out, char *msg, size_t msg_size)
{
    memset(out, 0, sizeof *out);
    if (zmq_curve_keypair(out->public_z85, out->secret_z85) != 0)
        return fail(msg, msg_size, "cannot make a key pair: %s%s",
                    zmq_strerror(zmq_errno()), " (libzmq without CURVE?)");
    char pub[4096], sec[4096];
    if ((size_t)snprintf(pub, sizeof pub, "%s.key", base) >= sizeof pub ||
        (size_t)snprintf(sec, sizeof sec, "%s.key_secret", base) >= sizeof sec)
        return fail(msg, msg_size, "%s%s", "name too long", "");
    if (access(pub, F_OK) == 0 || access(sec, F_OK) == 0)
        return fail(msg, msg_size, "'%s' or its .key_secret exists already; %s", pub,
                    "choose another name or remove them");
    if (write_cert(sec, 0600, out, true, msg, msg_size) != 0)
        return -1;
    if (write_cert(pub, 0644, out, false, msg, msg_size) != 0) {
        unlink(sec);
        return -1;
    }
    return 0;
}

void td_keyring_free(td_keyring *ring)
{
    for (int i = 0; i < ring->n; i++)
        free(ring->names[i]);
    free(ring->names);
    free(ring->keys);
    memset(ring, 0, sizeof *ring);
}

int td_keyring_load(const char *dir, td_keyring *ring, char *msg, size_t msg_size)
{
    memset(ring, 0, sizeof *ring);
    DIR *d = opendir(dir);
    if (!d)
        return fail(msg, msg_size, "key directory '%s': %s", dir, strerror(errno));
    int rc = 0, cap = 0;
    for (struct dirent *e; (e = readdir(d));) {
        size_t len = strlen(e->d_name);
        if (len < 5 || strcmp(e->d_name + len - 4, ".key") != 0)
            continue;
        char path[4096];
        if ((size_t)snprintf(path, sizeof path, "%s/%s", dir, e->d_name) >= sizeof path) {
            rc = fail(msg, msg_size, "key directory '%s': %s", dir, "a name is too long");
            break;
        }
        td_cert c;
        if (td_cert_load(path, false, &c, msg, msg_size) != 0) {
            rc = -1;
            break;
        }
        if (ring->n == cap) {
            int nc = cap ? 2 * cap : 8;
            char (*k)[TD_KEY_Z85] = realloc(ring->keys, sizeof *k * (size_t)nc);
            if (k)
                ring->keys = k;
            char **nm = k ? realloc(ring->names, sizeof *nm * (size_t)nc) : NULL;
            if (nm)
                ring->names = nm;
            if (!k || !nm) {
                rc = fail(msg, msg_size, "%s%s", "out of memory", "");
                break;
            }
            cap = nc;
        }
        memcpy(ring->keys[ring->n], c.public_z85, TD_KEY_Z85);
        ring->names[ring->n] = strdup(e->d_name);
        if (!ring->names[ring->n]) {
            rc = fail(msg, msg_size, "%s%s", "out of memory", "");
            break;
        }
        ring->n++;
    }
    closedir(d);
    if (rc != 0)
        td_keyring_free(ring);
    return rc;
}

int td_keyring_find(const td_keyring *ring, const char *z85)
{
    for (int i = 0; ring && i < ring->n; i++)
        if (strcmp(ring->keys[i], z85) == 0)
            return i;
    return -1;
}

int tissued_keygen_main(int argc, char **argv)
{
    if (argc != 2 || argv[1][0] == '-') {
        FILE *out = (argc == 2 && (strcmp(argv[1], "--help") == 0 || strcmp(argv[1], "-h") == 0))
                        ? stdout : stderr;
        fprintf(out,
                "usage: tissued keygen NAME\n"
                "  writes a ZeroMQ CURVE key pair: NAME.key (public, give it to the other side)\n"
                "  and NAME.key_secret (secret, mode 0600, keep it). The format is CZMQ's and\n"
                "  pyzmq's zmq.auth (load_certificate / create_certificates read and write it).\n"
                "  Server:  tissued keygen server; tissued serve --curve-secret server.key_secret \\\n"
                "             --controllers DIR --observers DIR   (DIRs hold clients' NAME.key)\n"
                "  Client:  tissued keygen alice; copy alice.key into the server's DIR;\n"
                "           tissuectl --server-key server.key --key alice.key_secret status\n");
        return out == stdout ? 0 : 2;
    }
    td_cert c;
    char msg[512];
    if (td_cert_generate(argv[1], &c, msg, sizeof msg) != 0) {
        fprintf(stderr, "tissued keygen: %s\n", msg);
        return 1;
    }
    printf("wrote %s.key (public: %s) and %s.key_secret (secret, mode 0600)\n", argv[1],
           c.public_z85, argv[1]);
    memset(&c, 0, sizeof c);
    return 0;
}
