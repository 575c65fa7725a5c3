/*
 * tissuectl: the shell's client for tissued serve (JSON-RPC 2.0 over ZeroMQ).
 *
 * Files: main.c (options and the subcommand table), rpc.c (the control
 * connection: one request, one reply, timeouts), commands.c (the subcommands),
 * watch.c (the live terminal view of a stream topic), print.c (human output).
 */
#ifndef TISSUECTL_H
#define TISSUECTL_H

#include <stdbool.h>
#include <stdio.h>

#include <cjson/cJSON.h>

/* Exit statuses (documented in tissuectl --help). */
enum {
    CTL_OK = 0,
    CTL_SERVER_ERROR = 1, /* the server answered with an error */
    CTL_USAGE = 2,        /* bad command line */
    CTL_NO_REPLY = 3,     /* no reply within the timeout: server down or wrong endpoint */
    CTL_FILE_ERROR = 4,   /* a local file could not be read or written, or is not valid JSON */
    CTL_BAD_REPLY = 5     /* the reply was not valid JSON-RPC */
};

#include "keys.h"

#define CTL_DEFAULT_ENDPOINT "tcp://127.0.0.1:5555"

typedef struct {
    const char *endpoint;        /* control endpoint */
    const char *stream_endpoint; /* NULL: ask the server (hello) */
    double timeout_s;            /* per reply */
    bool timeout_given;          /* --timeout on the command line */
    bool json;                   /* machine-readable output */
    bool curve;                  /* --server-key/--key given: CURVE on both sockets */
    td_cert server_key, key;     /* the server's public certificate, ours (secret) */
    void *zctx;                  /* ZeroMQ context */
    void *sock;                  /* DEALER, connected on first use */
    int next_id;
} ctl;

/*
 * One call. On success returns CTL_OK and sets *result (owned by the caller).
 * On an error reply prints it (as the server worded it; --json: the error object on
 * stdout) and returns CTL_SERVER_ERROR; other failures print a message and return
 * their status. params is taken over (may be NULL). timeout_s < 0: the ctl's.
 */
int ctl_call(ctl *c, const char *method, cJSON *params, double timeout_s, cJSON **result);

/* Make sock a CURVE client with the ctl's keys (nothing without them); IPv6 on. */
void ctl_secure_socket(const ctl *c, void *sock);
void ctl_close(ctl *c);

/* Read a whole file ("-": stdin) as a NUL-terminated string; NULL and a message on failure. */
char *ctl_read_file(const char *path);

/* Print a JSON value: --json as compact one-line JSON, else indented. */
void ctl_print_json(const cJSON *v);
/* Human form of a flat object: "  key  value" lines. */
void ctl_print_object(const cJSON *o, const char *indent);
void ctl_print_status(const cJSON *st);
/* A number as the shortest round-trip text. */
void ctl_format_number(char *buf, size_t n, double v);

/* Subcommands: argc/argv start at the subcommand's own name. */
typedef int (*ctl_fn)(ctl *c, int argc, char **argv);
typedef struct {
    const char *name;
    ctl_fn fn;
    const char *usage;   /* "set NAME=VALUE..." */
    const char *summary; /* one line */
    const char *help;    /* the rest of --help */
} ctl_command;

const ctl_command *ctl_commands(int *n);
/* true (and usage printed on stdout) when argv asks for --help / -h. */
bool ctl_wants_help(const ctl_command *cmd, int argc, char **argv);
int ctl_usage_error(const ctl_command *cmd, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;

int ctl_watch(ctl *c, int argc, char **argv);

#endif
