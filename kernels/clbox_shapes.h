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

/* render.de = "stretch" (docs/distance-estimate.md): how much one inversion in I stretches space beyond its
 * scalar factor I^2 / r^2, sec a + tan a = k + sqrt(1 + k^2) with k = |grad I(q)| |q| / I (g = grad I at q,
 * r2 = |q|^2); and the ratio branch's beyond h = I^2 / K^2, (k_h + sqrt(k_h^2 + 4)) / 2 with
 * k_h = 2 |grad_S ln I - grad_S ln K| (gk = grad K at the point qm, m2 = |qm|^2). The shape fold of
 * kernels/mandelbox.h and a formula's shapefold / shapeinvert share them. */
CLBOX_FN lane_t clbox_inversion_stretch(vec_t g, lane_t r2, lane_t I) {
    const lane_t k = clbox_capped_(L_SQRT(v_dot(g, g) * r2) / I);
    return k + L_SQRT((real)1 + k * k);
}

CLBOX_FN lane_t clbox_ratio_stretch(vec_t gi, lane_t r2, lane_t I, vec_t gk, lane_t m2, lane_t K) {
    const vec_t d = v_sub(v_muls(gi, L_SQRT(r2) / I), v_muls(gk, L_SQRT(m2) / K));
    const lane_t kh = clbox_capped_((real)2 * L_SQRT(v_dot(d, d)));
    return (kh + L_SQRT(kh * kh + (real)4)) * (real)0.5;
}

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
