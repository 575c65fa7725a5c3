/* Output: JSON for --json, short aligned text for people. */
#include "ctl.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

void ctl_format_number(char *buf, size_t n, double v)
{
    if (v == floor(v) && fabs(v) < 1e15) {
        snprintf(buf, n, "%.0f", v);
        return;
    }
    /* The shortest %g that reads back as the same double. */
    for (int prec = 6; prec <= 17; prec++) {
        snprintf(buf, n, "%.*g", prec, v);
        if (strtod(buf, NULL) == v)
            return;
    }
}

void ctl_print_json(const cJSON *v)
{
    char *t = cJSON_PrintUnformatted(v);
    if (t) {
        fputs(t, stdout);
        fputc('\n', stdout);
    }
    free(t);
}

static void print_value(const cJSON *v)
{
    char num[64];
    if (cJSON_IsNumber(v)) {
        ctl_format_number(num, sizeof num, v->valuedouble);
        fputs(num, stdout);
    } else if (cJSON_IsString(v)) {
        fputs(v->valuestring, stdout);
    } else if (cJSON_IsBool(v)) {
        fputs(cJSON_IsTrue(v) ? "true" : "false", stdout);
    } else if (cJSON_IsNull(v)) {
        fputs("-", stdout);
    } else {
        char *t = cJSON_PrintUnformatted(v);
        if (t)
            fputs(t, stdout);
        free(t);
    }
}

void ctl_print_object(const cJSON *o, const char *indent)
{
    int w = 0;
    for (const cJSON *m = o ? o->child : NULL; m; m = m->next)
        if (m->string && (int)strlen(m->string) > w)
            w = (int)strlen(m->string);
    for (const cJSON *m = o ? o->child : NULL; m; m = m->next) {
        if (cJSON_IsObject(m) && m->child) {
            printf("%s%s:\n", indent, m->string);
            char sub[32];
            snprintf(sub, sizeof sub, "%s  ", indent);
            ctl_print_object(m, sub);
            continue;
        }
        printf("%s%-*s  ", indent, w, m->string ? m->string : "");
        print_value(m);
        fputc('\n', stdout);
    }
}

static const cJSON *item(const cJSON *o, const char *k)
{
    return cJSON_GetObjectItemCaseSensitive(o, k);
}

static double num(const cJSON *o, const char *k)
{
    const cJSON *v = item(o, k);
    return cJSON_IsNumber(v) ? v->valuedouble : NAN;
}

void ctl_print_status(const cJSON *st)
{
    const cJSON *state = item(st, "state");
    const cJSON *why = item(st, "pause_reason");
    printf("state       %s", cJSON_IsString(state) ? state->valuestring : "?");
    if (cJSON_IsString(why))
        printf(" (%s)", why->valuestring);
    if (cJSON_IsTrue(item(st, "unstable")))
        printf(" UNSTABLE");
    printf("\n");
    printf("step        %.0f\ntime        %.6g\nstrain      %.6g\n", num(st, "step"), num(st, "time"),
           num(st, "strain"));
    printf("t1_count    %.6g\nsteps/s     %.0f\nuptime      %.1f s\n", num(st, "t1_count"),
           num(st, "steps_per_second"), num(st, "uptime_s"));
    const cJSON *le = item(st, "last_error");
    if (cJSON_IsString(le))
        printf("last_error  %s\n", le->valuestring);
    const cJSON *fixed = item(st, "fixed");
    if (fixed)
        printf("tissue      %.0f cells, %.0f vertices, box %.6g x %.6g, seed %.0f\n", num(fixed, "n_cells"),
               num(fixed, "n_vertices"), num(fixed, "Lx"), num(fixed, "Ly"), num(fixed, "seed"));
    if (num(st, "replicas") > 1)
        printf("ensemble    %.0f replicas on %.0f thread(s); t1_count is their mean\n",
               num(st, "replicas"), num(st, "threads"));
    const cJSON *steady = item(st, "steady");
    if (cJSON_IsObject(steady)) {
        const cJSON *reason = item(steady, "reason");
        printf("steady      %s", cJSON_IsTrue(item(steady, "steady")) ? "yes" : "no");
        if (cJSON_IsNumber(item(steady, "sxy_mean")))
            printf(", sxy %.6g +- %.2g", num(steady, "sxy_mean"), num(steady, "sxy_err"));
        if (cJSON_IsString(reason))
            printf(" (%s)", reason->valuestring);
        printf("\n");
    }
    const cJSON *proto = item(st, "protocol");
    if (cJSON_IsTrue(item(proto, "loaded")))
        printf("protocol    stage %.0f of %.0f%s, %.0f steps left\n", num(proto, "stage"),
               num(proto, "n_stages"), cJSON_IsTrue(item(proto, "active")) ? "" : " (finished)",
               num(proto, "steps_left"));
    else
        printf("protocol    none\n");
    const cJSON *goal = item(st, "goal");
    if (cJSON_IsObject(goal)) {
        const cJSON *k = item(goal, "kind"), *o = item(goal, "origin");
        printf("goal        %s %s %.9g\n", cJSON_IsString(o) ? o->valuestring : "?",
               cJSON_IsString(k) ? k->valuestring : "?", num(goal, "target"));
    }
    const cJSON *subs = item(st, "subscribers");
    if (subs) {
        printf("subscribers");
        for (const cJSON *m = subs->child; m; m = m->next)
            printf(" %s=%.0f", m->string, m->valuedouble);
        printf("\n");
    }
    const cJSON *params = item(st, "params");
    if (params) {
        printf("params:\n");
        ctl_print_object(params, "  ");
    }
}
