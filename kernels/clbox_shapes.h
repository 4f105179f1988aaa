/* Helpers for generated radial functions. A radial function rho(q) returns the distance from the
 * shape's centre to its boundary along the ray through q; every helper is scale-invariant in q. */
#ifndef CLBOX_SHAPES_H
#define CLBOX_SHAPES_H
#include "clbox_common.h"

static inline real clbox_linf(vec_t q) { vec_t a = fabs(q); return CLBOX_HMAX(a); }
static inline real clbox_l1(vec_t q) { vec_t a = fabs(q); return CLBOX_HSUM(a); }

/* Scale q so its largest component is 1 (radial functions only see the direction); the zero vector,
 * where no direction exists, is read as the +x axis so no radius is ever NaN. */
static inline vec_t clbox_unitize(vec_t q) {
    real m = clbox_linf(q);
    return (m > REAL_TINY && m < REAL_MAX) ? q / m : CLBOX_EX;
}

/* A radius that is not finite and positive (only reachable through a user gauge formula or extreme
 * parameters) falls back to 1 rather than poisoning the fold with NaN or infinity. */
static inline real clbox_guard(real r) { return (r > REAL_TINY && r < REAL_MAX) ? r : (real)1; }

/* Polar angle in [-pi, pi]; atan2(0, 0) is defined as 0 in OpenCL C. */
static inline real clbox_angle2(real2 q) { return atan2(q.y, q.x); }
#endif
