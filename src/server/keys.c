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

td_status td_cert_load(const char *path, bool want_secret, td_cert *out, td_error *err)
{
    memset(out, 0, sizeof *out);
    const char *name = base_of(path);
    int fd = open(path, O_RDONLY | O_NOFOLLOW | O_CLOEXEC);
    if (fd < 0)
        return td_fail(err, TD_ERR_INVALID, "key file '%s': %s", name, strerror(errno));
    struct stat sb;
    if (fstat(fd, &sb) != 0 || !S_ISREG(sb.st_mode)) {
        close(fd);
        return td_fail(err, TD_ERR_INVALID, "key file '%s': not a regular file", name);
    }
    if (sb.st_size > CERT_MAX_BYTES) {
        close(fd);
        return td_fail(err, TD_ERR_INVALID, "key file '%s': too large for a certificate", name);
    }
    char *text = malloc((size_t)sb.st_size + 1);
    if (!text) {
        close(fd);
        return td_fail(err, TD_ERR_NOMEM, "key file '%s': out of memory", name);
    }
    ssize_t got = read(fd, text, (size_t)sb.st_size);
    int read_errno = errno;
    close(fd);
    if (got < 0) {
        free(text);
        return td_fail(err, TD_ERR_INVALID, "key file '%s': cannot be read: %s", name, strerror(read_errno));
    }
    text[got] = '\0';
    td_status rc = TD_OK;
    if (memchr(text, '\0', (size_t)got) || find_key(text, "public-key", out->public_z85) != 0)
        rc = td_fail(err, TD_ERR_INVALID,
                     "key file '%s': no valid public-key = \"<40 Z85 characters>\" line (not a ZeroMQ "
                     "certificate)", name);
    else if (want_secret && find_key(text, "secret-key", out->secret_z85) != 0)
        rc = td_fail(err, TD_ERR_INVALID,
                     "key file '%s': no valid secret-key line (give the NAME.key_secret file, not NAME.key)",
                     name);
    if (rc == TD_OK && want_secret && (sb.st_mode & 077))
        rc = td_fail(err, TD_ERR_INVALID,
                     "secret key file '%s' is open to other users (mode %04o); run chmod 600 on it", name,
                     (unsigned)(sb.st_mode & 07777));
    if (rc == TD_OK && want_secret) {
        /* the public key must be the secret key's: a mixed-up file is refused */
        char derived[TD_KEY_Z85];
        if (zmq_curve_public(derived, out->secret_z85) != 0 || strcmp(derived, out->public_z85) != 0)
            rc = td_fail(err, TD_ERR_INVALID, "key file '%s': its public key does not belong to its secret key",
                         name);
    }
    memset(text, 0, (size_t)got);
    free(text);
    if (rc != TD_OK)
        memset(out, 0, sizeof *out);
    return rc;
}

static td_status write_cert(const char *path, mode_t mode, const td_cert *c, bool secret, td_error *err)
{
    int fd = open(path, O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, mode);
    if (fd < 0)
        return td_fail(err, TD_ERR_INVALID, "cannot create '%s': %s", path, strerror(errno));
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
    int write_errno = errno;
    memset(text, 0, sizeof text);
    if (close(fd) != 0 && ok) {
        ok = false;
        write_errno = errno;
    }
    if (!ok) {
        unlink(path);
        return td_fail(err, TD_ERR_INVALID, "writing '%s' failed: %s", path, strerror(write_errno));
    }
    return TD_OK;
}

td_status td_cert_generate(const char *base, td_cert *out, td_error *err)
{
    memset(out, 0, sizeof *out);
    if (zmq_curve_keypair(out->public_z85, out->secret_z85) != 0)
        return td_fail(err, TD_ERR_INVALID, "cannot make a key pair: %s (libzmq without CURVE?)",
                       zmq_strerror(zmq_errno()));
    char pub[4096], sec[4096];
    if ((size_t)snprintf(pub, sizeof pub, "%s.key", base) >= sizeof pub ||
        (size_t)snprintf(sec, sizeof sec, "%s.key_secret", base) >= sizeof sec)
        return td_fail(err, TD_ERR_INVALID, "name too long");
    if (access(pub, F_OK) == 0 || access(sec, F_OK) == 0)
        return td_fail(err, TD_ERR_INVALID, "'%s' or its .key_secret exists already; choose another name or "
                       "remove them", pub);
    td_status s = write_cert(sec, 0600, out, true, err);
    if (s != TD_OK)
        return s;
    if ((s = write_cert(pub, 0644, out, false, err)) != TD_OK)
        unlink(sec);
    return s;
}

void td_keyring_free(td_keyring *ring)
{
    for (int i = 0; i < ring->n; i++)
        free(ring->names[i]);
    free(ring->names);
    free(ring->keys);
    memset(ring, 0, sizeof *ring);
}

td_status td_keyring_load(const char *dir, td_keyring *ring, td_error *err)
{
    memset(ring, 0, sizeof *ring);
    DIR *d = opendir(dir);
    if (!d)
        return td_fail(err, TD_ERR_INVALID, "key directory '%s': %s", dir, strerror(errno));
    td_status rc = TD_OK;
    int cap = 0;
    for (struct dirent *e; (e = readdir(d));) {
        size_t len = strlen(e->d_name);
        if (len < 5 || strcmp(e->d_name + len - 4, ".key") != 0)
            continue;
        char path[4096];
        if ((size_t)snprintf(path, sizeof path, "%s/%s", dir, e->d_name) >= sizeof path) {
            rc = td_fail(err, TD_ERR_INVALID, "key directory '%s': a name is too long", dir);
            break;
        }
        td_cert c;
        if ((rc = td_cert_load(path, false, &c, err)) != TD_OK)
            break;
        if (ring->n == cap) {
            int nc = cap ? 2 * cap : 8;
            char (*k)[TD_KEY_Z85] = realloc(ring->keys, sizeof *k * (size_t)nc);
            if (k)
                ring->keys = k;
            char **nm = k ? realloc(ring->names, sizeof *nm * (size_t)nc) : NULL;
            if (nm)
                ring->names = nm;
            if (!k || !nm) {
                rc = td_fail(err, TD_ERR_NOMEM, "key directory '%s': out of memory", dir);
                break;
            }
            cap = nc;
        }
        memcpy(ring->keys[ring->n], c.public_z85, TD_KEY_Z85);
        ring->names[ring->n] = strdup(e->d_name);
        if (!ring->names[ring->n]) {
            rc = td_fail(err, TD_ERR_NOMEM, "key directory '%s': out of memory", dir);
            break;
        }
        ring->n++;
    }
    closedir(d);
    if (rc != TD_OK)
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
    td_error err = {0};
    if (td_cert_generate(argv[1], &c, &err) != TD_OK) {
        fprintf(stderr, "tissued keygen: %s\n", err.msg);
        return 1;
    }
    printf("wrote %s.key (public: %s) and %s.key_secret (secret, mode 0600)\n", argv[1],
           c.public_z85, argv[1]);
    memset(&c, 0, sizeof c);
    return 0;
}
