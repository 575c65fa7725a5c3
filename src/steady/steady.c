/*
 * The steady-state estimate (include/tissued/steady.h states the rule): block sums of
 * the ensemble-mean sxy and of each replica's sxy since the last change, merged pairwise
 * as the window grows, and the drift test run on them whenever a block completes.
 */
#include "tissued/steady.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* The most the block means' lag-1 correlation may widen the error: sqrt((1 + 0.6) / 0.4) = 2.
   Beyond it the blocks are far too short for any correction; the window grows and they
   lengthen. */
#define STEADY_RHO_MAX 0.6

/* Why a window passes or not, kept as the numbers of its sentence (window_reason): a reason
   is read far less often than windows are tested (every sample early on, up to six windows
   each), and printing it each time was 60 % of td_steady_add's instructions there. */
enum { WHY_NONE, WHY_NOISY, WHY_DRIFTS, WHY_NEWEST, WHY_FIRST, WHY_FLAT };
typedef struct {
    int why;
    double v[3];
} window_why;

struct td_steady {
    td_steady_config cfg;
    int R;
    int cap;             /* blocks held: 4 x min_blocks complete ones + the one filling */
    double *msum;        /* [cap] per block: sum over its samples of the ensemble mean */
    double *sqsum;       /* [cap] per block: sum over samples and replicas of sxy^2 */
    double *rsum;        /* [cap * R] per block and replica: sum of that replica's sxy */
    int64_t *bstep;      /* [cap] per block: the step of its first sample */
    int nb;              /* complete blocks */
    int64_t bs;          /* samples per block */
    int64_t fill;        /* samples in the block filling (index nb) */
    int64_t samples;
    int64_t since_step;
    double since_strain, since_time;
    double last_strain, last_time;
    double all_sum;      /* sum of the ensemble mean over all samples since the change */
    td_steady_estimate win; /* the window test at the last completed block (reason "") */
    window_why why;      /* and why it passed or not */
    bool passes;         /* its drift test passed */
    bool reached;        /* steady now at some sample since the reset or re-arm (sticky) */
    int64_t reached_step;
    double reached_strain, reached_time;
};

void td_steady_config_default(td_steady_config *c)
{
    c->min_blocks = 10;
    c->z = 2.0;
    c->rel_tol = 0.02;
    c->resolve = 0.5;
    c->z_end = 3.0;
    c->floor_frac = 0.25;
    c->min_strain = 0.0;
    c->min_time = 0.0;
}

td_status td_steady_config_check(const td_steady_config *c, td_error *err)
{
    if (c->min_blocks < 4 || c->min_blocks > 1000)
        return td_fail(err, TD_ERR_INVALID, "steady: min_blocks %d is out of range [4, 1000]", c->min_blocks);
    struct { const char *name; double v; } nonneg[] = {
        {"z", c->z}, {"z_end", c->z_end}, {"rel_tol", c->rel_tol}, {"resolve", c->resolve}, {"floor_frac", c->floor_frac},
        {"min_strain", c->min_strain}, {"min_time", c->min_time}};
    for (size_t i = 0; i < sizeof nonneg / sizeof nonneg[0]; i++)
        if (!isfinite(nonneg[i].v) || nonneg[i].v < 0)
            return td_fail(err, TD_ERR_INVALID, "steady: %s must be a finite number >= 0 (got %g)",
                           nonneg[i].name, nonneg[i].v);
    return TD_OK;
}

static void clear(td_steady *s)
{
    memset(s->msum, 0, sizeof *s->msum * (size_t)s->cap);
    memset(s->sqsum, 0, sizeof *s->sqsum * (size_t)s->cap);
    memset(s->rsum, 0, sizeof *s->rsum * (size_t)s->cap * (size_t)s->R);
    memset(s->bstep, 0, sizeof *s->bstep * (size_t)s->cap);
    s->nb = 0;
    s->bs = 1;
    s->fill = 0;
    s->samples = 0;
    s->all_sum = 0;
    s->passes = false;
    memset(&s->win, 0, sizeof s->win);
    s->why.why = WHY_NONE;
    td_steady_rearm(s);
}

void td_steady_rearm(td_steady *s)
{
    s->reached = false;
    s->reached_step = -1;
    s->reached_strain = s->reached_time = NAN;
}

static bool alloc_blocks(td_steady *s, int cap)
{
    double *m = calloc((size_t)cap, sizeof *m);
    double *q = calloc((size_t)cap, sizeof *q);
    double *r = calloc((size_t)cap * (size_t)s->R, sizeof *r);
    int64_t *b = calloc((size_t)cap, sizeof *b);
    if (!m || !q || !r || !b) {
        free(m);
        free(q);
        free(r);
        free(b);
        return false;
    }
    free(s->msum);
    free(s->sqsum);
    free(s->rsum);
    free(s->bstep);
    s->msum = m;
    s->sqsum = q;
    s->rsum = r;
    s->bstep = b;
    s->cap = cap;
    return true;
}

td_steady *td_steady_create(const td_steady_config *c, int replicas, td_error *err)
{
    td_steady_config def;
    if (!c) {
        td_steady_config_default(&def);
        c = &def;
    }
    if (td_steady_config_check(c, err) != TD_OK)
        return NULL;
    if (replicas < 1) {
        td_fail(err, TD_ERR_INVALID, "steady: replicas %d must be >= 1", replicas);
        return NULL;
    }
    td_steady *s = calloc(1, sizeof *s);
    if (!s) {
        td_fail(err, TD_ERR_NOMEM, "steady: out of memory");
        return NULL;
    }
    s->cfg = *c;
    s->R = replicas;
    if (!alloc_blocks(s, 4 * c->min_blocks + 1)) {
        free(s);
        td_fail(err, TD_ERR_NOMEM, "steady: out of memory for %d replicas", replicas);
        return NULL;
    }
    td_steady_reset(s, 0, 0.0, 0.0);
    return s;
}

void td_steady_free(td_steady *s)
{
    if (!s)
        return;
    free(s->msum);
    free(s->sqsum);
    free(s->rsum);
    free(s->bstep);
    free(s);
}

int td_steady_replicas(const td_steady *s) { return s->R; }

bool td_steady_reached(const td_steady *s) { return s->reached; }

const td_steady_config *td_steady_get_config(const td_steady *s) { return &s->cfg; }

td_status td_steady_set_config(td_steady *s, const td_steady_config *c, td_error *err)
{
    if (td_steady_config_check(c, err) != TD_OK)
        return err->code;
    if (c->min_blocks != s->cfg.min_blocks) {
        if (!alloc_blocks(s, 4 * c->min_blocks + 1))
            return td_fail(err, TD_ERR_NOMEM, "steady: out of memory");
        s->cfg = *c;
        td_steady_reset(s, s->since_step, s->since_strain, s->since_time);
        return TD_OK;
    }
    s->cfg = *c;
    return TD_OK;
}

void td_steady_reset(td_steady *s, int64_t step, double strain, double time)
{
    clear(s);
    s->since_step = step;
    s->since_strain = strain;
    s->since_time = time;
    s->last_strain = strain;
    s->last_time = time;
}

/* Pooled variance of two estimates of one variance, weighted by their degrees of freedom. */
static double pooled(double v1, int dof1, double v2, int dof2)
{
    if (dof2 <= 0)
        return v1;
    return ((double)dof1 * v1 + (double)dof2 * v2) / (double)(dof1 + dof2);
}

/* The factor (1 + rho) / (1 - rho) by which an AR(1) series' lag-1 correlation rho widens the
   variance of a slowly weighted sum of it (a mean, a fitted slope): rho = num / den (the lag-1
   sum over the squares, both about what was fitted) + bias, the estimator's bias for
   uncorrelated values (1/k about a mean, 2/k about a line of k points), clamped to
   [0, STEADY_RHO_MAX]. tissued_client.analysis.ar1_widening is the same. */
static double ar1_widening(double num, double den, double bias)
{
    double rho = (den > 0 ? num / den : 0) + bias;
    rho = rho < 0 ? 0 : (rho > STEADY_RHO_MAX ? STEADY_RHO_MAX : rho);
    return (1 + rho) / (1 - rho);
}

/* Lag-1 and square sums of a series' residuals, added over the replicas. */
typedef struct {
    double num, den;
} lag_sum;

/* Adds to m the sums of the k block means sums[i * stride] / bs about mean, and to l those
   about the line mean + slope x p_i (p_i the centred block position). */
static void add_lags(const double *sums, size_t stride, int k, double bs, double mean, double slope, lag_sum *m,
                     lag_sum *l)
{
    double prev = 0, lprev = 0;
    for (int i = 0; i < k; i++) {
        double y = sums[(size_t)i * stride] / bs - mean, ly = y - slope * ((i + 0.5) / k - 0.5);
        m->den += y * y;
        l->den += ly * ly;
        if (i > 0) {
            m->num += prev * y;
            l->num += lprev * ly;
        }
        prev = y;
        lprev = ly;
    }
}

/* Block j of the window [d, nb) (whose block means sum to sum) against the window's others:
   its deviation from their mean and the tolerance z_end x their sd x sqrt(1 + 1/(k-1)). */
static void end_block(const td_steady *s, int d, int j, double sum, double *dev, double *tol)
{
    int k = s->nb - d;
    double bs = (double)s->bs, yj = s->msum[j] / bs;
    double om = (sum - yj) / (k - 1), ov = 0;
    for (int i = d; i < s->nb; i++)
        if (i != j)
            ov += (s->msum[i] / bs - om) * (s->msum[i] / bs - om);
    *dev = yj - om;
    *tol = s->cfg.z_end * sqrt(ov / (k - 2) * (1.0 + 1.0 / (k - 1)));
}

/* The drift test on complete blocks [d, nb): fills e (blocks, mean, err, drift, drift_err)
   and w, and returns whether the window passes (the span conditions are not part of it). */
static bool window_test(const td_steady *s, int d, td_steady_estimate *e, window_why *w)
{
    const td_steady_config *c = &s->cfg;
    int k = s->nb - d, R = s->R;
    double bs = (double)s->bs;
    double sum = 0, sq = 0;
    for (int i = d; i < s->nb; i++) {
        sum += s->msum[i] / bs;
        sq += s->sqsum[i];
    }
    double mean = sum / k;
    /* block means about their mean and about the fitted line */
    double sxx = 0, syy = 0, sxy = 0;
    for (int i = 0; i < k; i++) {
        double p = (i + 0.5) / k - 0.5; /* centred position */
        double y = s->msum[d + i] / bs - mean;
        sxx += p * p;
        syy += y * y;
        sxy += p * y;
    }
    double slope = sxy / sxx;
    double resid = syy - slope * sxy; /* sum of squared residuals about the line */
    if (resid < 0)
        resid = 0;
    double eb2 = syy / (k - 1) / k;
    double db2 = resid / (k - 2) / sxx;
    /* Blocks not yet long against the correlation time leave neighbouring block means
       correlated, and sd(y) / sqrt(k) then falls short (the block-averaging plateau is not
       reached): with AR(1) noise of correlation time ~10 samples and 30 blocks of 128, the
       2-error interval covered the true mean 90 % of the time. Both errors are widened as
       for an AR(1) series of blocks (ar1_widening): the mean's by the lag-1 correlation of
       the block means about their mean, the slope's by that of the residuals about the
       fitted line (a real drift does not count as correlation there), each pooled over the
       replicas about their own window mean or line. The slope is a sum of the block means
       with weights p_i that change slowly, so the same factor holds for it as for the mean
       to within a few % at 10 to 40 blocks (docs/VALIDATION.md 2d). */
    lag_sum lm = {0, 0}, ll = {0, 0}; /* about the mean, about the line */
    if (R == 1)
        add_lags(s->msum + d, 1, k, bs, mean, slope, &lm, &ll);
    double er2 = 0, dr2 = 0;
    if (R >= 2) {
        /* each replica's window mean and slope, their spread (two-pass for accuracy) */
        double msum = 0, bsum = 0;
        double *mr = malloc(sizeof *mr * 2 * (size_t)R);
        if (!mr)
            return false;
        double *br = mr + R;
        for (int r = 0; r < R; r++) {
            double mm = 0, bb = 0;
            for (int i = 0; i < k; i++) {
                double y = s->rsum[(size_t)(d + i) * (size_t)R + (size_t)r] / bs;
                mm += y;
                bb += ((i + 0.5) / k - 0.5) * y;
            }
            mr[r] = mm / k;
            br[r] = bb / sxx;
            msum += mr[r];
            bsum += br[r];
        }
        double mbar = msum / R, bbar = bsum / R, vm = 0, vb = 0;
        for (int r = 0; r < R; r++) {
            vm += (mr[r] - mbar) * (mr[r] - mbar);
            vb += (br[r] - bbar) * (br[r] - bbar);
            add_lags(s->rsum + (size_t)d * (size_t)R + (size_t)r, (size_t)R, k, bs, mr[r], br[r], &lm, &ll);
        }
        free(mr);
        er2 = vm / (R - 1) / R;
        dr2 = vb / (R - 1) / R;
    }
    eb2 *= ar1_widening(lm.num, lm.den, 1.0 / k);
    db2 *= ar1_widening(ll.num, ll.den, 2.0 / k);
    double err = sqrt(pooled(eb2, k - 1, er2, R - 1));
    double drift_err = sqrt(pooled(db2, k - 2, dr2, R - 1));
    double n = (double)k * bs * R;
    double var1 = sq / n - mean * mean; /* single values about the mean */
    double sd1 = var1 > 0 ? sqrt(var1) : 0;
    double scale = fabs(mean) > c->floor_frac * sd1 ? fabs(mean) : c->floor_frac * sd1;
    double allowed = c->z * drift_err + c->rel_tol * scale;
    bool resolved = c->z * drift_err <= c->resolve * scale;
    bool flat = fabs(slope) <= allowed;
    /* The window's first and newest blocks, each against the others: a transient left at
       the start, or a jump in the last block or two, inflates the residuals enough to hide
       itself from the drift test (the more so as the residuals' correlation widens
       drift_err), not from this. */
    double first_dev, first_tol, last_dev, last_tol;
    end_block(s, d, d, sum, &first_dev, &first_tol);
    end_block(s, d, s->nb - 1, sum, &last_dev, &last_tol);
    bool first_ok = fabs(first_dev) <= first_tol, last_ok = fabs(last_dev) <= last_tol;
    e->blocks = k;
    e->block_samples = s->bs;
    e->window_step = s->bstep[d];
    e->sxy_mean = mean;
    e->sxy_err = err;
    e->drift = slope;
    e->drift_err = drift_err;
    w->why = !resolved ? WHY_NOISY : !flat ? WHY_DRIFTS : !last_ok ? WHY_NEWEST : !first_ok ? WHY_FIRST : WHY_FLAT;
    double v[][3] = {{0, 0, 0},
                     {slope, drift_err, mean},
                     {slope, drift_err, allowed},
                     {last_dev, last_tol, 0},
                     {first_dev, first_tol, 0},
                     {slope, drift_err, allowed}};
    memcpy(w->v, v[w->why], sizeof w->v);
    return resolved && flat && last_ok && first_ok;
}

/* The window's sentence, from its numbers. */
static void window_reason(const window_why *w, char *buf, size_t n)
{
    const double *v = w->v;
    switch (w->why) {
    case WHY_NOISY:
        snprintf(buf, n, "too noisy to tell: drift %.3g +- %.3g across the window, mean %.3g", v[0], v[1], v[2]);
        break;
    case WHY_DRIFTS:
        snprintf(buf, n, "the mean drifts by %.3g +- %.3g across the window (allowed %.3g)", v[0], v[1], v[2]);
        break;
    case WHY_NEWEST:
        snprintf(buf, n, "the newest block is %.3g off the others' mean (allowed %.3g)", v[0], v[1]);
        break;
    case WHY_FIRST:
        snprintf(buf, n, "the window's first block is %.3g off the others' mean (allowed %.3g)", v[0], v[1]);
        break;
    case WHY_FLAT:
        snprintf(buf, n, "drift %.3g +- %.3g across the window (allowed %.3g)", v[0], v[1], v[2]);
        break;
    default:
        snprintf(buf, n, "%s", "");
    }
}

/* Run the window search (steady_window's) over the complete blocks. */
static void evaluate(td_steady *s)
{
    int mb = s->cfg.min_blocks;
    s->passes = false;
    memset(&s->win, 0, sizeof s->win);
    s->why.why = WHY_NONE;
    if (s->nb < mb)
        return;
    int last_d = 0;
    for (int t = 0; t <= 5; t++) {
        int d = (int)lround(0.1 * t * s->nb);
        if (s->nb - d < mb)
            break;
        last_d = d;
        td_steady_estimate e;
        window_why w;
        memset(&e, 0, sizeof e);
        if (window_test(s, d, &e, &w)) {
            s->win = e;
            s->why = w;
            s->passes = true;
            return;
        }
    }
    window_test(s, last_d, &s->win, &s->why);
}

/* Merge neighbouring complete blocks pairwise: half as many, twice as long. */
static void merge(td_steady *s)
{
    int R = s->R, h = s->nb / 2;
    for (int i = 0; i < h; i++) {
        s->msum[i] = s->msum[2 * i] + s->msum[2 * i + 1];
        s->bstep[i] = s->bstep[2 * i];
        s->sqsum[i] = s->sqsum[2 * i] + s->sqsum[2 * i + 1];
        for (int r = 0; r < R; r++)
            s->rsum[(size_t)i * R + r] = s->rsum[(size_t)(2 * i) * R + r] + s->rsum[(size_t)(2 * i + 1) * R + r];
    }
    /* nb is even here (it is 4 x min_blocks), so nothing is left over */
    for (int i = h; i < s->cap; i++) {
        s->msum[i] = 0;
        s->sqsum[i] = 0;
        s->bstep[i] = 0;
        for (int r = 0; r < R; r++)
            s->rsum[(size_t)i * R + r] = 0;
    }
    s->nb = h;
    s->bs *= 2;
}

/* Rule 4 at the latest sample: the window passes and the span since the change is long
   enough; span (when given) says what is missing, "" when nothing is. */
static bool steady_now(const td_steady *s, char *span, size_t n)
{
    const td_steady_config *c = &s->cfg;
    if (span)
        span[0] = '\0';
    if (s->nb < c->min_blocks || s->win.blocks == 0)
        return false;
    double dg = fabs(s->last_strain - s->since_strain), dt = s->last_time - s->since_time;
    if (dg < c->min_strain) {
        if (span)
            snprintf(span, n, "not yet strain %g since the change (%.3g); ", c->min_strain, dg);
        return false;
    }
    if (dt < c->min_time) {
        if (span)
            snprintf(span, n, "not yet time %g since the change (%.3g); ", c->min_time, dt);
        return false;
    }
    return s->passes;
}

td_status td_steady_add(td_steady *s, int64_t step, double strain, double time, const double *sxy,
                        td_error *err)
{
    int R = s->R;
    double m = 0, q = 0;
    for (int r = 0; r < R; r++) {
        if (!isfinite(sxy[r]))
            return td_fail(err, TD_ERR_INVALID, "steady: replica %d's sxy is not finite at step %lld", r,
                           (long long)step);
        m += sxy[r];
        q += sxy[r] * sxy[r];
    }
    if (!isfinite(strain) || !isfinite(time))
        return td_fail(err, TD_ERR_INVALID, "steady: strain or time is not finite at step %lld", (long long)step);
    m /= R;
    int b = s->nb;
    if (s->fill == 0)
        s->bstep[b] = step;
    s->msum[b] += m;
    s->sqsum[b] += q;
    for (int r = 0; r < R; r++)
        s->rsum[(size_t)b * R + r] += sxy[r];
    s->fill++;
    s->samples++;
    s->all_sum += m;
    s->last_strain = strain;
    s->last_time = time;
    if (s->fill == s->bs) {
        s->nb++;
        s->fill = 0;
        if (s->nb == 4 * s->cfg.min_blocks)
            merge(s);
        evaluate(s);
    }
    if (!s->reached && steady_now(s, NULL, 0)) {
        s->reached = true;
        s->reached_step = step;
        s->reached_strain = strain;
        s->reached_time = time;
    }
    return TD_OK;
}

void td_steady_get(const td_steady *s, td_steady_estimate *out)
{
    const td_steady_config *c = &s->cfg;
    *out = s->win;
    out->since_step = s->since_step;
    out->since_strain = s->since_strain;
    out->since_time = s->since_time;
    out->samples = s->samples;
    out->block_samples = s->bs;
    out->steady = s->reached;
    out->reached_step = s->reached_step;
    out->reached_strain = s->reached_strain;
    out->reached_time = s->reached_time;
    char span[96];
    out->steady_now = steady_now(s, span, sizeof span);
    /* since the reset or re-arm: where it was reached (the window's reason is at most 160
       characters, window_test) */
    char since[96] = "";
    if (s->reached && !out->steady_now)
        snprintf(since, sizeof since, "steady since step %lld (strain %.4g); the latest window is not: ",
                 (long long)s->reached_step, s->reached_strain);
    if (s->nb < c->min_blocks || s->win.blocks == 0) {
        out->blocks = 0;
        out->window_step = s->since_step;
        out->sxy_mean = s->samples ? s->all_sum / (double)s->samples : NAN;
        out->sxy_err = out->drift = out->drift_err = NAN;
        snprintf(out->reason, sizeof out->reason, "%stoo few samples: %d of %d blocks since the change", since,
                 s->nb, c->min_blocks);
        return;
    }
    char wr[sizeof out->reason];
    window_reason(&s->why, wr, sizeof wr);
    snprintf(out->reason, sizeof out->reason, "%s%s%s%.160s", since[0] ? since : "",
             since[0] ? "" : (out->steady_now ? "steady: " : "not steady: "), span, wr);
}
