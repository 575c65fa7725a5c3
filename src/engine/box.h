/*
 * Lees-Edwards box geometry. The image of a point one box above is shifted by
 * +delta in x, delta = (gamma * Ly) mod Lx. Comparisons are written so that a
 * NaN falls through (never loops), leaving it for the instability checks.
 */
#ifndef TD_BOX_H
#define TD_BOX_H

#include <math.h>

typedef struct {
    double Lx, Ly, delta;
    double iLx, iLy; /* 1/Lx, 1/Ly */
} td_box;

static inline td_box td_box_make(double Lx, double Ly, double delta)
{
    td_box b = {Lx, Ly, delta, 1.0 / Lx, 1.0 / Ly};
    return b;
}

/* Nearest integer (ties to even) of |x| < 2^51 without a branch or a libm
   call: adding 1.5 * 2^52 leaves no fraction bits. Needs strict IEEE double
   arithmetic (no -ffast-math), which the engine's build guarantees. */
static inline double td_round(double x)
{
    const double magic = 6755399441055744.0;
    return (x + magic) - magic;
}

/* Minimum image of a separation vector (dx, dy) = r_b - r_a, branch-free so
   that loops over edges vectorise: the image k boxes up is shifted by
   k delta in x, then x is folded. A NaN stays NaN. */
static inline void td_min_image(const td_box *b, double *dx, double *dy)
{
    double ky = td_round(*dy * b->iLy);
    *dy -= ky * b->Ly;
    *dx -= ky * b->delta;
    *dx -= td_round(*dx * b->iLx) * b->Lx;
}

/* Wrap a position that moved by less than a box length back into the box. */
static inline void td_wrap_small(const td_box *b, double *x, double *y)
{
    if (*y >= b->Ly) {
        *y -= b->Ly;
        *x -= b->delta;
    } else if (*y < 0.0) {
        *y += b->Ly;
        *x += b->delta;
    }
    if (*x >= b->Lx) {
        *x -= b->Lx;
        if (*x >= b->Lx)
            *x -= b->Lx;
    } else if (*x < 0.0) {
        *x += b->Lx;
        if (*x < 0.0)
            *x += b->Lx;
    }
    /* rounding can leave x == Lx after x += Lx on a tiny negative x */
    if (*x >= b->Lx)
        *x = 0.0;
    if (*y >= b->Ly)
        *y = 0.0;
}

/* Wrap an arbitrary finite position into the box. */
static inline void td_wrap_any(const td_box *b, double *x, double *y)
{
    double k = floor(*y / b->Ly);
    *y -= k * b->Ly;
    *x -= k * b->delta;
    *x -= b->Lx * floor(*x / b->Lx);
    td_wrap_small(b, x, y);
}

/* Fold gamma * Ly into [0, Lx). */
static inline double td_fold_offset(double gamma, double Lx, double Ly)
{
    double d = fmod(gamma * Ly, Lx);
    if (d < 0.0)
        d += Lx;
    if (d >= Lx)
        d = 0.0;
    return d;
}

#endif
