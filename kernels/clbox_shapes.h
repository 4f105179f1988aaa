/* Helpers for generated radial functions. A radial function rho(q) returns the distance from the
 * shape's centre to its boundary along the ray through q; every helper is scale-invariant in q.
 * All of them work lane-wise (see clbox_common.h): q is a vec_t, results are lane_t. */
#ifndef CLBOX_SHAPES_H
#define CLBOX_SHAPES_H
#include "clbox_common.h"

CLBOX_FN lane_t clbox_linf(vec_t q) { return v_hmax(v_abs(q)); }
CLBOX_FN lane_t clbox_l1(vec_t q) { return v_hsum(v_abs(q)); }

/* The point a radial function sees: radial functions only depend on the direction and every emitter
 * is safe for points of any moderate size, so q is passed on as it is unless its largest component is
 * outside [2^-60, 2^60] (never in the fold's normal range; then it is scaled to a largest component of
 * 1). The zero vector, where no direction exists, is read as the +x axis so no radius is ever NaN. */
CLBOX_FN vec_t clbox_unitize(vec_t q) {
    lane_t m = clbox_linf(q);
    mask_t ok = (m > (real)REAL_TINY) & (m < (real)REAL_MAX);
    mask_t rescale = ok & ((m < (real)0x1p-60) | (m > (real)0x1p60));
    if (L_ANY(rescale)) q = v_sel(rescale, v_muls(q, (real)1 / m), q);
    return v_sel(ok, q, v_ex());
}

/* A radius that is not finite and positive (only reachable through a user gauge formula or extreme
 * parameters) falls back to 1 rather than poisoning the fold with NaN or infinity. */
CLBOX_FN lane_t clbox_guard(lane_t r) {
    return L_SEL((r > (real)REAL_TINY) & (r < (real)REAL_MAX), r, L(1));
}

/* Polar angle in [-pi, pi]; atan2(0, 0) is defined as 0 in OpenCL C. */
CLBOX_FN lane_t clbox_angle2(lane_t y, lane_t x) { return L_ATAN2(y, x); }
#endif
