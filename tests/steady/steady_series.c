/*
 * The server's steady-state estimate on a series read from stdin (one R = 1 sample per
 * number, step = its index, default config), for tests/steady/test_python_rule.py to hold
 * the Python rule's errors (tissued_client.analysis) to the C ones on the same numbers.
 * Prints one line: blocks block_samples window_step samples sxy_mean sxy_err drift drift_err.
 */
#include "tissued/steady.h"

#include <stdio.h>

int main(void)
{
    td_error err = {0};
    td_steady *s = td_steady_create(NULL, 1, &err);
    if (!s) {
        fprintf(stderr, "steady_series: %s\n", err.msg);
        return 1;
    }
    double x;
    int64_t i = 0;
    while (scanf("%lf", &x) == 1) {
        if (td_steady_add(s, i, 1e-3 * (double)i, 0.1 * (double)i, &x, &err) != TD_OK) {
            fprintf(stderr, "steady_series: sample %lld: %s\n", (long long)i, err.msg);
            td_steady_free(s);
            return 1;
        }
        i++;
    }
    if (!feof(stdin)) {
        fprintf(stderr, "steady_series: not a number after %lld samples\n", (long long)i);
        td_steady_free(s);
        return 1;
    }
    td_steady_estimate e;
    td_steady_get(s, &e);
    printf("%d %lld %lld %lld %.17g %.17g %.17g %.17g\n", e.blocks, (long long)e.block_samples,
           (long long)e.window_step, (long long)e.samples, e.sxy_mean, e.sxy_err, e.drift, e.drift_err);
    td_steady_free(s);
    return 0;
}
