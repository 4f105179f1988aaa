/* The shape-inversion Mandelbox fold, shared by the 2D, 3D and 4D render kernels.
 *
 * Every number lives in the real parameter buffer P at the offsets CLBOX_SL_* that clbox.engine.program
 * defines (a fixed engine layout at the front of P, the shape slots after it), so changing a value never
 * rebuilds. Structure comes from defines: CLBOX_DIM, CLBOX_JULIA (C = julia instead of P0) and
 * CLBOX_MIN_RATIO (inside the min shape scale by |I|^2/|K|^2 rather than the constant min_scale).
 * The generated code before this file provides clbox_rho_max(q, P) = |I| and clbox_rho_min(q, P) = |K|.
 */
#ifndef CLBOX_MANDELBOX_H
#define CLBOX_MANDELBOX_H
#include "clbox_shapes.h"

static inline vec_t clbox_loadv(__global const real *restrict P, int o) {
#if CLBOX_DIM == 2
    return (vec_t)(P[o], P[o + 1]);
#elif CLBOX_DIM == 3
    return (vec_t)(P[o], P[o + 1], P[o + 2]);
#else
    return (vec_t)(P[o], P[o + 1], P[o + 2], P[o + 3]);
#endif
}

static inline real3 clbox_load3(__global const real *restrict P, int o) {
    return (real3)(P[o], P[o + 1], P[o + 2]);
}

static inline real4 clbox_load4(__global const real *restrict P, int o) {
    return (real4)(P[o], P[o + 1], P[o + 2], P[o + 3]);
}

/* The values the fold loop reads, copied out of P once per work-item. */
typedef struct {
    real fold, scale, abs_scale, bail2, min_scale, min_factor, abs_sm1, de_tail, z1, z2;
    vec_t shape_c, min_c, julia;
    int iters, color_iters, rotate;
    real rot[9];           /* row-major: 3x3 in 3D, 2x2 (first 4) in 2D; unused in 4D */
#if CLBOX_DIM == 4
    real4 sl_x, sl_y, sl_z, sl_o; /* the slice map: P4 = x*sl_x + y*sl_y + z*sl_z + sl_o */
#endif
} clbox_frac_t;

static void clbox_load_frac(clbox_frac_t *F, __global const real *restrict P) {
    F->fold = P[CLBOX_SL_FOLD];
    F->scale = P[CLBOX_SL_SCALE];
    F->abs_scale = fabs(F->scale);
    F->bail2 = P[CLBOX_SL_BAIL2];
    F->min_scale = P[CLBOX_SL_MIN_SCALE];
    F->min_factor = P[CLBOX_SL_MIN_FACTOR];
    F->abs_sm1 = P[CLBOX_SL_ABS_SM1];
    F->de_tail = P[CLBOX_SL_DE_TAIL];
    F->z1 = P[CLBOX_SL_Z1];
    F->z2 = P[CLBOX_SL_Z2];
    F->shape_c = clbox_loadv(P, CLBOX_SL_SHAPE_C);
    F->min_c = clbox_loadv(P, CLBOX_SL_MIN_C);
    F->julia = clbox_loadv(P, CLBOX_SL_JULIA);
    F->iters = (int)P[CLBOX_SL_ITERS];
    F->color_iters = (int)P[CLBOX_SL_COLOR_ITERS];
    F->rotate = P[CLBOX_SL_ROTATE] != (real)0;
    for (int k = 0; k < 9; k++) F->rot[k] = P[CLBOX_SL_ROT + k];
#if CLBOX_DIM == 4
    F->sl_x = clbox_load4(P, CLBOX_SL_SLICE);
    F->sl_y = clbox_load4(P, CLBOX_SL_SLICE + 4);
    F->sl_z = clbox_load4(P, CLBOX_SL_SLICE + 8);
    F->sl_o = clbox_load4(P, CLBOX_SL_SLICE + 12);
#endif
}

/* Per-iteration rotation of P before the box fold (3D: axis-angle matrix; 2D: in-plane; 4D: none). */
static inline vec_t clbox_rotate(vec_t p, const clbox_frac_t *F) {
#if CLBOX_DIM == 2
    return (vec_t)(F->rot[0] * p.x + F->rot[1] * p.y, F->rot[2] * p.x + F->rot[3] * p.y);
#elif CLBOX_DIM == 3
    return (vec_t)(F->rot[0] * p.x + F->rot[1] * p.y + F->rot[2] * p.z,
                   F->rot[3] * p.x + F->rot[4] * p.y + F->rot[5] * p.z,
                   F->rot[6] * p.x + F->rot[7] * p.y + F->rot[8] * p.z);
#else
    return p;
#endif
}

/* Box fold with limit F, per axis: x > F -> 2F - x; x < -F -> -2F - x; otherwise x (exactly: 2x - x = x). */
static inline vec_t clbox_box_fold(vec_t p, real fold) {
    return clamp(p, -fold, fold) * (real)2 - p;
}

/* Shape fold about the inversion centre (3D/4D): scales p and *dr by the same factor. */
static inline vec_t clbox_shape_fold(vec_t p, real *dr, const clbox_frac_t *F, __global const real *restrict P) {
    vec_t q = p - F->shape_c;
    vec_t qm = p - F->min_c;
    real r2 = dot(q, q);
    real m2 = dot(qm, qm);
    real K = clbox_rho_min(qm, P);
    real K2 = K * K;
    if (m2 < K2) {
#ifdef CLBOX_MIN_RATIO
        real I = clbox_rho_max(q, P);
        real R = (I * I) / K2;
#else
        real R = F->min_scale;
#endif
        R *= F->min_factor;
        q *= R;
        *dr *= R;
    } else {
        real I = clbox_rho_max(q, P);
        real I2 = I * I;
        if (r2 < I2) {
            real R = I2 / fmax(r2, REAL_TINY); /* q = 0 stays 0: no NaN */
            q *= R;
            *dr *= R;
        }
    }
    return q + F->shape_c;
}

#if CLBOX_DIM >= 3
/* The distance estimate at a point of the fractal's space (3D, or the lifted 4D point), raw (no fudge).
 * trap: running min of (|x|, |y|, |z|, |P|^2) after the box fold over the first color_iters iterations
 * (4D: xyz only). *iters: the 0-based iteration at which |P| passed the bailout, or F->iters. */
static real clbox_de(vec_t p0, const clbox_frac_t *F, __global const real *restrict P, real4 *trap, int *iters) {
    vec_t p = p0;
#ifdef CLBOX_JULIA
    const vec_t c = F->julia;
#else
    const vec_t c = p0;
#endif
    real dr = (real)1;
    real r2 = dot(p, p);
    int i;
    for (i = 0; i < F->iters; i++) {
#if CLBOX_DIM == 3
        if (F->rotate) p = clbox_rotate(p, F);
#endif
        p = clbox_box_fold(p, F->fold);
        if (i < F->color_iters) {
            real3 a = p.xyz;
            *trap = fmin(*trap, (real4)(fabs(a), dot(a, a)));
        }
        p = clbox_shape_fold(p, &dr, F, P);
        p = F->scale * p + c;
        dr = dr * F->abs_scale + (real)1;
        r2 = dot(p, p);
        if (r2 > F->bail2) break;
    }
    *iters = i;
    return (sqrt(r2) - F->abs_sm1) / fabs(dr) - F->de_tail;
}

/* A point of the 3D view in the fractal's space: itself in 3D, the rotated, offset slice point in 4D. */
static inline vec_t clbox_lift(real3 p, const clbox_frac_t *F) {
#if CLBOX_DIM == 4
    return p.x * F->sl_x + p.y * F->sl_y + p.z * F->sl_z + F->sl_o;
#else
    return p;
#endif
}
#endif

#endif
