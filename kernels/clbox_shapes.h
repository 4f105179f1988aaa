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

/* ---- gradients of radial functions (the shape's gradient from the compiler: render.de = "stretch") ----
 * A generated clbox_d<N>(q, P, &g) returns rho(q) and sets g to grad rho at q. rho is 0-homogeneous,
 * so g is tangent to the sphere through q and scales as 1/|q|. */
CLBOX_FN lane_t clbox_sgn(lane_t x) { return L_SEL(x < (real)0, L(-1), L(1)); }
#define E_(c) clbox_sgn(a.c)
CLBOX_FN vec_t v_sgn(vec_t a) CLBOX_VMAP(E_)
#undef E_

/* The tangent of the angle between a ray and the shape's normal, capped: a cusp (pnorm with p < 1 on an
 * axis plane) has an unbounded one, and a NaN (a kink read exactly) reads as the cap too. */
#define CLBOX_K_MAX ((real)100)
CLBOX_FN lane_t clbox_capped_(lane_t k) { return L_SEL(k < CLBOX_K_MAX, k, L(CLBOX_K_MAX)); }

/* grad rho for rho = k |q| / G(q), G positively homogeneous of degree 1 with gradient dG (the gauge form
 * of the norm shapes): rho (q / |q|^2 - dG / G). */
CLBOX_FN vec_t clbox_rgrad(vec_t q, lane_t rho, lane_t G, vec_t dG) {
    return v_muls(v_sub(v_divs(q, v_dot(q, q)), v_divs(dG, G)), rho);
}

#if CLBOX_DIM == 2
/* grad atan2(q.y, q.x) = (-y, x) / (x^2 + y^2): the polar shapes' chain rule. */
CLBOX_FN vec_t clbox_dangle(vec_t q) {
    lane_t n2 = v_dot(q, q);
    return v_make(-q.y / n2, q.x / n2);
}
#endif
#endif
