/* The shape-inversion Mandelbox fold, shared by the 2D, 3D and 4D render kernels, lane-wise (one pixel
 * per lane, see clbox_common.h).
 *
 * Every number lives in the real parameter buffer P at the offsets CLBOX_SL_* that clbox.engine.program
 * defines (a fixed engine layout at the front of P, the shape slots after it), so changing a value never
 * rebuilds. Structure comes from defines: CLBOX_DIM, CLBOX_W (lanes), CLBOX_JULIA (C = julia instead of
 * P0) and CLBOX_MIN_RATIO (inside the min shape scale by |I|^2/|K|^2 rather than the constant min_scale).
 * The generated code before this file provides clbox_rho_max(q, P) = |I| and clbox_rho_min(q, P) = |K|.
 *
 * Lanes that are not `live` (finished rays, padding pixels) are carried along without being updated, so
 * a lane's result is exactly what the one-pixel kernel computes for it; loops run while any lane works.
 */
#ifndef CLBOX_MANDELBOX_H
#define CLBOX_MANDELBOX_H
#include "clbox_shapes.h"

CLBOX_FN real3 clbox_load3(__global const real *restrict P, int o) {
    return (real3)(P[o], P[o + 1], P[o + 2]);
}

CLBOX_FN real4 clbox_load4(__global const real *restrict P, int o) {
    return (real4)(P[o], P[o + 1], P[o + 2], P[o + 3]);
}

/* The values the fold loop reads, copied out of P once per work-item (loop-invariant scalars). */
typedef struct {
    real fold, scale, abs_scale, bail2, min_scale, min_factor, abs_sm1, de_tail, z1, z2;
    real shape_c[4], min_c[4], julia[4];
    int iters, color_iters, rotate;
    int centred;           /* both centres at the origin: the fold loop skips their subtractions */
    real rot[9];           /* row-major: 3x3 in 3D, 2x2 (first 4) in 2D; unused in 4D */
    real sl[16];           /* 4D slice map: P4 = x*sl[0..3] + y*sl[4..7] + z*sl[8..11] + sl[12..15] */
} clbox_frac_t;

/* Work counters of CLBOX_COUNT builds (the benchmark's iteration counts): fold iterations, DE
 * evaluations and march steps of live lanes, and fold-loop trips and DE calls of the work-item. */
typedef struct { lane_t fold, de, steps; real trips, calls; } clbox_work_t;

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
    F->centred = 1;
    for (int k = 0; k < 4; k++) {
        F->shape_c[k] = P[CLBOX_SL_SHAPE_C + k];
        F->min_c[k] = P[CLBOX_SL_MIN_C + k];
        F->julia[k] = P[CLBOX_SL_JULIA + k];
        F->centred = F->centred && F->shape_c[k] == (real)0 && F->min_c[k] == (real)0;
    }
    F->iters = (int)P[CLBOX_SL_ITERS];
    F->color_iters = (int)P[CLBOX_SL_COLOR_ITERS];
    F->rotate = P[CLBOX_SL_ROTATE] != (real)0;
    for (int k = 0; k < 9; k++) F->rot[k] = P[CLBOX_SL_ROT + k];
    for (int k = 0; k < 16; k++) F->sl[k] = P[CLBOX_SL_SLICE + k];
}

/* Packet geometry (set by clbox.engine.program; one pixel by default). */
#ifndef CLBOX_PW
#define CLBOX_PW 1
#define CLBOX_PH 1
#endif
#ifndef CLBOX_LANE_DX
#define CLBOX_LANE_DX ((real)0)
#define CLBOX_LANE_DY ((real)0)
#endif

/* The start of a render kernel: this work-item's packet of pixels in the tile (tw x th at x0, y0):
 * lx, ly (tile-local; lanes past the edge repeat the last pixel and are not written: `valid`), px, py
 * (image pixel), the fold parameters F and the work counters. A work-item past the tile (padding of
 * the launch grid) zeroes its counters and returns. */
#ifdef CLBOX_COUNT
#define CLBOX_ZERO_COUNTERS_                                                                \
    for (int k = 0; k < 5; k++) counters[5 * (get_global_id(1) * get_global_size(0) + get_global_id(0)) + k] = 0.0f;
#else
#define CLBOX_ZERO_COUNTERS_
#endif
#define CLBOX_PACKET_BEGIN                                                                  \
    const int bx = get_global_id(0) * CLBOX_PW, by = get_global_id(1) * CLBOX_PH;           \
    if (bx >= tw || by >= th) {                                                             \
        CLBOX_ZERO_COUNTERS_                                                                \
        return;                                                                             \
    }                                                                                       \
    lane_t lx = L(bx) + CLBOX_LANE_DX, ly = L(by) + CLBOX_LANE_DY;                          \
    const mask_t valid = (lx < (real)tw) & (ly < (real)th);                                 \
    lx = L_MIN(lx, L(tw - 1));                                                              \
    ly = L_MIN(ly, L(th - 1));                                                              \
    const lane_t px = lx + (real)x0, py = ly + (real)y0;                                    \
    clbox_frac_t F;                                                                         \
    clbox_load_frac(&F, P);                                                                 \
    clbox_work_t work;                                                                      \
    work.fold = work.de = work.steps = L(0);                                                \
    work.trips = work.calls = 0;

/* Lane k of colour c as opaque RGBA at pixel o of the tile's rgba buffer (alpha 1: the background is
 * part of the picture). */
#define CLBOX_STORE_RGBA(rgba, o, c, k)                                                     \
    do {                                                                                    \
        (rgba)[4 * (o)] = (float)L_LANE((c).x, k);                                          \
        (rgba)[4 * (o) + 1] = (float)L_LANE((c).y, k);                                      \
        (rgba)[4 * (o) + 2] = (float)L_LANE((c).z, k);                                      \
        (rgba)[4 * (o) + 3] = 1.0f;                                                         \
    } while (0)

/* The end of a render kernel: CLBOX_COUNT builds store this work-item's work counters. */
#ifdef CLBOX_COUNT
#define CLBOX_PACKET_END                                                                    \
    {                                                                                       \
        const int wi = get_global_id(1) * get_global_size(0) + get_global_id(0);            \
        counters[5 * wi] = (float)L_HSUM(work.fold);                                        \
        counters[5 * wi + 1] = (float)L_HSUM(work.de);                                      \
        counters[5 * wi + 2] = (float)L_HSUM(work.steps);                                   \
        counters[5 * wi + 3] = (float)work.trips;                                           \
        counters[5 * wi + 4] = (float)work.calls;                                           \
    }
#else
#define CLBOX_PACKET_END
#endif

/* A centre (shape_c, min_c, julia) as a point of lanes. */
CLBOX_FN vec_t clbox_centre(const real *c) {
#if CLBOX_DIM == 2
    return v_make(L(c[0]), L(c[1]));
#elif CLBOX_DIM == 3
    return v_make(L(c[0]), L(c[1]), L(c[2]));
#else
    return v_make(L(c[0]), L(c[1]), L(c[2]), L(c[3]));
#endif
}

/* Per-iteration rotation of P before the box fold (3D: axis-angle matrix; 2D: in-plane; 4D: none). */
CLBOX_FN vec_t clbox_rotate(vec_t p, const real *R) {
#if CLBOX_DIM == 2
    return v_make(R[0] * p.x + R[1] * p.y, R[2] * p.x + R[3] * p.y);
#elif CLBOX_DIM == 3
    return v_make(R[0] * p.x + R[1] * p.y + R[2] * p.z,
                  R[3] * p.x + R[4] * p.y + R[5] * p.z,
                  R[6] * p.x + R[7] * p.y + R[8] * p.z);
#else
    return p;
#endif
}

/* Box fold with limit F, per axis: x > F -> 2F - x; x < -F -> -2F - x; otherwise x (exactly: 2x - x = x). */
#define E_(c) (L_FMIN(L_FMAX(p.c, L(-fold)), L(fold)) * (real)2 - p.c)
CLBOX_FN vec_t clbox_box_fold(vec_t p, real fold) CLBOX_VMAP(E_)
#undef E_

#if CLBOX_DIM >= 3
/* The fold's region tests and its factors, from the radius |I| or |K| (clbox_rho_*) or, where the
 * generated code has one (CLBOX_GAUGE_MAX / CLBOX_GAUGE_MIN), the squared gauge g^2 = |q|^2 / |I|^2
 * (clbox_gauge2_*): for the norm shapes (cube: g = max|q_i| / h) it needs no square root and no
 * division, so |q| < |I| is g^2 < 1 and I^2 / |q|^2 is 1 / g^2. Each shape gives its region test and
 * the numerator and denominator of its factor (one division per lane for all the regions):
 * inside the inversion shape R = I^2 / |q|^2 = num_max / den_max; inside the min shape the constant
 * min_scale, or (CLBOX_MIN_RATIO) I^2 / K^2 = CLBOX_RATIO_NUM_ / CLBOX_RATIO_DEN_ (I^2 = |q|^2 / g^2,
 * K^2 = |q_m|^2 / g_m^2 for a shape in gauge form). */
#ifdef CLBOX_GAUGE_MAX
#define CLBOX_MAX_TERMS_(q, r2)                                                             \
    const lane_t g2 = clbox_gauge2_max(q, P);                                               \
    const mask_t below_max = g2 < (real)1;                                                  \
    const lane_t num_max = L(1), den_max = L_FMAX(g2, L(REAL_TINY));
#else
#define CLBOX_MAX_TERMS_(q, r2)                                                             \
    const lane_t I = clbox_rho_max(q, P);                                                   \
    const lane_t num_max = I * I;                                                           \
    const mask_t below_max = (r2) < num_max;                                                \
    const lane_t den_max = (r2); /* never 0: clbox_norm2_tiny */
#endif
#ifdef CLBOX_GAUGE_MIN
#define CLBOX_MIN_TERMS_(qm, m2)                                                            \
    const lane_t gm2 = clbox_gauge2_min(qm, P);                                             \
    const mask_t in_min = gm2 < (real)1;
#else
#define CLBOX_MIN_TERMS_(qm, m2)                                                            \
    const lane_t K = clbox_rho_min(qm, P);                                                  \
    const lane_t K2 = K * K;                                                                \
    const mask_t in_min = (m2) < K2;
#endif
#if defined(CLBOX_GAUGE_MAX) && defined(CLBOX_GAUGE_MIN)
/* I^2 / K^2 = gm2 r2 / (g2 m2) */
#define CLBOX_RATIO_NUM_ (gm2 * r2)
#define CLBOX_RATIO_DEN_ L_FMAX(g2 * m2, L(REAL_TINY))
#elif defined(CLBOX_GAUGE_MAX)
/* I^2 / K^2 = r2 / (g2 K2) */
#define CLBOX_RATIO_NUM_ r2
#define CLBOX_RATIO_DEN_ L_FMAX(g2 * K2, L(REAL_TINY))
#elif defined(CLBOX_GAUGE_MIN)
/* I^2 / K^2 = I2 gm2 / m2 */
#define CLBOX_RATIO_NUM_ (num_max * gm2)
#define CLBOX_RATIO_DEN_ L_FMAX(m2, L(REAL_TINY))
#else
#define CLBOX_RATIO_NUM_ num_max
#define CLBOX_RATIO_DEN_ K2
#endif

/* |q|^2 + REAL_TINY, the tiny added inside the first FMA: v_dot's |q|^2 to within its last bit wherever
 * |q|^2 is above ~1e-31 (the FMAs may pair the terms in another order: shipped sphere scenes moved by at
 * most 4e-6 in colour), and never 0, so the divisions by it need no max(r2, tiny) on the fold loop's
 * critical path (llvm-mca: 4 of its ~67 cycles). */
#if CLBOX_DIM == 3
#define clbox_norm2_tiny(q) (((q).x * (q).x + ((q).y * (q).y + (real)REAL_TINY)) + (q).z * (q).z)
#else
#define clbox_norm2_tiny(q) ((((q).x * (q).x + ((q).y * (q).y + (real)REAL_TINY)) + (q).z * (q).z) + (q).w * (q).w)
#endif

#if !defined(CLBOX_FORMULA) && defined(CLBOX_DE_STRETCH)
/* render.de = "stretch": the shape fold moves p exactly as below, but *dr takes the fold's true stretch,
 * the largest singular value of its Jacobian (docs/distance-estimate.md), from the shapes' gradients
 * (clbox_drho_*, the compiler's derivative rules): inside the inversion shape (I^2 / r^2)(k + sqrt(1 + k^2)),
 * k = |grad_S ln I| = |grad I(q)| |q| / I; inside the min shape, ratio mode, h (k_h + sqrt(k_h^2 + 4)) / 2
 * with h = I^2 / K^2 and k_h = 2 |grad_S ln I - grad_S ln K| (the two shapes about one centre; apart, the
 * directions differ and this is the same formula at the two points); the constant min scale is conformal
 * (clbox_inversion_stretch, clbox_ratio_stretch: clbox_shapes.h). */

CLBOX_FN vec_t clbox_shape_fold(vec_t p, lane_t *dr, const clbox_frac_t *F, vec_t sc, vec_t mc,
                                __global const real *restrict P, const int centred) {
    vec_t q = centred ? p : v_sub(p, sc);
    vec_t qm = centred ? p : v_sub(p, mc);
    const lane_t r2 = clbox_norm2_tiny(q);
    const lane_t m2 = centred ? r2 : L_FMAX(v_dot(qm, qm), L(REAL_TINY));
    vec_t gi, gk;
    const lane_t I = clbox_drho_max(q, P, &gi);
    const lane_t K = clbox_drho_min(qm, P, &gk);
    const lane_t I2 = I * I, K2 = K * K;
    const mask_t in_min = m2 < K2;
    const mask_t in_max = !in_min & (r2 < I2);
    lane_t R = I2 / r2;
    lane_t S = R * clbox_inversion_stretch(gi, r2, I);
#ifdef CLBOX_MIN_RATIO
    const lane_t h = I2 / K2 * F->min_factor;
    R = L_SEL(in_min, h, R);
    S = L_SEL(in_min, h * clbox_ratio_stretch(gi, r2, I, gk, m2, K), S);
#else
    R = L_SEL(in_min, L(F->min_scale * F->min_factor), R);
    S = L_SEL(in_min, L(F->min_scale * F->min_factor), S);
#endif
    R = L_SEL(in_min | in_max, R, L(1));
    S = L_SEL(in_min | in_max, S, L(1));
    q = v_muls(q, R);
    *dr = *dr * S;
    return centred ? q : v_add(q, sc);
}
#elif !defined(CLBOX_FORMULA)
/* Shape fold about the inversion centre (3D/4D): scales p and *dr by the same factor R, chosen per lane
 * by region (inside the min shape / inside the inversion shape / outside: R = 1, exact). One division
 * per lane. `centred` (a constant where it is inlined): both centres are the origin, so q = q_m = p and
 * the subtractions and the add-back are left out (x - 0 = x; only the sign of a zero can differ). */
CLBOX_FN vec_t clbox_shape_fold(vec_t p, lane_t *dr, const clbox_frac_t *F, vec_t sc, vec_t mc,
                                __global const real *restrict P, const int centred) {
    vec_t q = centred ? p : v_sub(p, sc);
    vec_t qm = centred ? p : v_sub(p, mc);
    lane_t r2 = clbox_norm2_tiny(q);
    lane_t m2 = centred ? r2 : v_dot(qm, qm);
    CLBOX_MIN_TERMS_(qm, m2)
#if CLBOX_W == 1
    /* The scalar kernel branches (speculation hides the division's latency outside the shapes and the
     * shape function is skipped where it is not needed); the arithmetic is the packet kernel's. */
    if (in_min) {
#ifdef CLBOX_MIN_RATIO
        CLBOX_MAX_TERMS_(q, r2)
        (void)below_max;
        (void)den_max;
        lane_t R = CLBOX_RATIO_NUM_ / CLBOX_RATIO_DEN_;
        R = R * F->min_factor;
#else
        lane_t R = F->min_scale * F->min_factor;
#endif
        q = v_muls(q, R);
        *dr = *dr * R;
    } else {
        CLBOX_MAX_TERMS_(q, r2)
        if (below_max) {
            lane_t R = num_max / den_max;
            q = v_muls(q, R);
            *dr = *dr * R;
        }
    }
    return centred ? q : v_add(q, sc);
#else
#ifdef CLBOX_MIN_RATIO
    CLBOX_MAX_TERMS_(q, r2)
#else
    /* the constant min scale needs the inversion shape only outside the min shape: skip it when no
     * lane is there (every lane's factor is then the constant) */
#ifdef CLBOX_GAUGE_MAX
    lane_t g2 = L(1), num_max = L(1);
    if (L_ANY(!in_min)) g2 = clbox_gauge2_max(q, P);
    const mask_t below_max = g2 < (real)1;
    const lane_t den_max = L_FMAX(g2, L(REAL_TINY));
#else
#ifdef CLBOX_CONSTANT_MAX
    /* the same radius in every direction (a ball): computed unconditionally, so hoisted out of the loop */
    const lane_t I = clbox_rho_max(q, P);
    const lane_t num_max = I * I;
#else
    lane_t num_max = L(0);
    if (L_ANY(!in_min)) {
        lane_t I = clbox_rho_max(q, P);
        num_max = I * I;
    }
#endif
    const mask_t below_max = r2 < num_max;
    const lane_t den_max = r2;
#endif
#endif
    mask_t in_max = !in_min & below_max;
#ifdef CLBOX_MIN_RATIO
    lane_t R = L_SEL(in_min, CLBOX_RATIO_NUM_, num_max) / L_SEL(in_min, CLBOX_RATIO_DEN_, den_max); /* q = 0 stays 0: no NaN */
    R = L_SEL(in_min, R * F->min_factor, R);
#else
    lane_t R = num_max / den_max;
    R = L_SEL(in_min, L(F->min_scale * F->min_factor), R);
#endif
    R = L_SEL(in_min | in_max, R, L(1)); /* outside: R = 1, q * 1 = q exactly */
    q = v_muls(q, R);
    *dr = *dr * R;
    return centred ? q : v_add(q, sc);
#endif
}
#undef CLBOX_MAX_TERMS_
#undef CLBOX_MIN_TERMS_
#undef CLBOX_RATIO_NUM_
#undef CLBOX_RATIO_DEN_
#endif

/* Trap lanes: running min of (|x|, |y|, |z|, |P|^2) after the box fold. */
typedef struct { lane_t x, y, z, w; } clbox_trap_t;

CLBOX_FN clbox_trap_t clbox_trap_start(void) {
    clbox_trap_t t;
    t.x = t.y = t.z = t.w = L(1e4);
    return t;
}

/* One fold iteration of the live lanes `act`: rotate, box fold, (trap), shape fold, scale and add c;
 * then the bailout test. Lanes not in `act` keep p, dr and r2; `act` loses the lanes that bail out. */
#if CLBOX_DIM == 3
#define CLBOX_ROTATE_ q = clbox_rotate(q, F->rot);
#else
#define CLBOX_ROTATE_
#endif
#define CLBOX_TRAP_AT_(q)                                                                   \
    t.x = L_SEL(act, L_FMIN(L_ABS(q.x), t.x), t.x);                                         \
    t.y = L_SEL(act, L_FMIN(L_ABS(q.y), t.y), t.y);                                         \
    t.z = L_SEL(act, L_FMIN(L_ABS(q.z), t.z), t.z);                                         \
    t.w = L_SEL(act, L_FMIN(q.x * q.x + q.y * q.y + q.z * q.z, t.w), t.w);
#define CLBOX_TRAP_ CLBOX_TRAP_AT_(q)
#ifdef CLBOX_COUNT
#define CLBOX_COUNT_ work->fold += L_SEL(act, L(1), L(0)); work->trips += (real)1;
#else
#define CLBOX_COUNT_
#endif
/* The iteration's result committed to the live lanes and the bailout test; STOP: more lanes to stop
 * (CLBOX_AND_NOT_(m), a formula's 2-cycle test), empty for none. */
#if CLBOX_W == 1
#define CLBOX_COMMIT_STOP_(STOP) p = q; dr = ndr; r2 = v_dot(p, p); act = !(r2 > bail2) STOP; it += act;
#define CLBOX_AND_NOT_(m) && !(m)
#else
#define CLBOX_COMMIT_STOP_(STOP)                                                            \
    p = v_sel(act, q, p);                                                                   \
    dr = L_SEL(act, ndr, dr);                                                               \
    r2 = v_dot(p, p);                                                                       \
    act = act & !(r2 > bail2) STOP;                                                         \
    it -= act; /* an integer counter: a live lane's mask is -1 */
#define CLBOX_AND_NOT_(m) & !(m)
#endif
#define CLBOX_COMMIT_ CLBOX_COMMIT_STOP_()
#define CLBOX_FOLD_STEP_(TRAP, ROTATE, CENTRED)                                             \
    {                                                                                       \
        vec_t q = p;                                                                        \
        ROTATE                                                                              \
        q = clbox_box_fold(q, fold);                                                        \
        TRAP                                                                                \
        lane_t ndr = dr;                                                                    \
        q = clbox_shape_fold(q, &ndr, F, sc, mc, P, CENTRED);                               \
        q = v_fmas(q, L(scale), c);                                                         \
        ndr = ndr * abs_scale + (real)1;                                                    \
        CLBOX_COUNT_                                                                        \
        CLBOX_COMMIT_                                                                       \
    }

#ifdef CLBOX_FORMULA
/* The distance estimate of a formula (clbox.codegen.formula generates its stages, their walk and its final
 * DE before this file): each iteration runs the walk's stage on the live lanes, then the bailout test;
 * the trap as the Mandelbox's (its point after the stage's first transform, the box fold there) over
 * the first color_iters iterations. */
CLBOX_FN lane_t clbox_de(vec_t p0, mask_t live, const clbox_frac_t *F, __global const real *restrict P,
                         clbox_trap_t *trap, lane_t *iters, clbox_work_t *work) {
    vec_t p = p0;
    const vec_t c = p0;
    const real bail2 = F->bail2;
    const int n = F->iters, ci = min(F->color_iters, F->iters);
    clbox_trap_t t = *trap;
    lane_t dr = L(1);
    lane_t r2 = v_dot(p, p);
    mask_t it = MASK_FALSE;
    mask_t act = live;
#ifdef CLBOX_COUNT
    work->de += L_SEL(live, L(1), L(0));
    work->calls += (real)1;
#endif
    int k = 0, used = 0;
#ifdef CLBOX_FORMULA_CYCLE
    vec_t p1 = p, p2 = p; /* z one and two iterations before */
#endif
    for (int i = 0; i < n; i++) {
        if (!L_ANY(act)) break;
        const int s = clbox_formula_next(i, &k, &used);
        if (s < 0) break;
        vec_t q = p, tq = p;
        lane_t ndr = dr;
        clbox_formula_stage(s, &q, &ndr, c, P, &tq);
        if (i < ci) { CLBOX_TRAP_AT_(tq) }
        CLBOX_COUNT_
#ifdef CLBOX_FORMULA_CYCLE
        /* the 2-cycle test (Jos Leys'): z back within sqrt(eps) of z two iterations before: the lane stops */
        const vec_t back = v_sub(q, p2);
        const mask_t cyc = v_dot(back, back) < (real)CLBOX_FORMULA_CYCLE;
        p2 = p1;
        p1 = v_sel(act, q, p);
        CLBOX_COMMIT_STOP_(CLBOX_AND_NOT_(cyc))
#else
        CLBOX_COMMIT_
#endif
    }
    *trap = t;
    *iters = CLBOX_MASK_TO_LANE(it);
    return clbox_formula_final(p, dr, P);
}
#else
/* The distance estimate at a point of the fractal's space (3D, or the lifted 4D point), raw (no fudge),
 * for the lanes in `live` (the others return garbage and leave *trap alone).
 * trap: running min of (|x|, |y|, |z|, |P|^2) after the box fold over the first color_iters iterations
 * (4D: xyz only). *iters: the 0-based iteration at which |P| passed the bailout, or F->iters.
 * *work: counted in CLBOX_COUNT builds only. The iterations with a trap update are a loop of their own,
 * so the main loop carries no trap registers. */
CLBOX_FN lane_t clbox_de(vec_t p0, mask_t live, const clbox_frac_t *F, __global const real *restrict P,
                         clbox_trap_t *trap, lane_t *iters, clbox_work_t *work) {
    vec_t p = p0;
#ifdef CLBOX_JULIA
    const vec_t c = clbox_centre(F->julia);
#else
    const vec_t c = p0;
#endif
    const vec_t sc = clbox_centre(F->shape_c), mc = clbox_centre(F->min_c);
    const real fold = F->fold, scale = F->scale, abs_scale = F->abs_scale, bail2 = F->bail2;
    const int n = F->iters, ci = min(F->color_iters, F->iters);
    const int rotate = F->rotate;
    clbox_trap_t t = *trap;
    lane_t dr = L(1);
    lane_t r2 = v_dot(p, p);
    mask_t it = MASK_FALSE; /* iterations, counted in the mask's integers (one instruction a step) */
    mask_t act = live;
#ifdef CLBOX_COUNT
    work->de += L_SEL(live, L(1), L(0));
    work->calls += (real)1;
#endif
    int i = 0;
    /* Two copies of the loops: the common case (centres at the origin, no per-iteration rotation) with
     * neither in its body, and the general one; the same arithmetic, so the same bits. */
    if (F->centred && !rotate) {
        for (; i < ci; i++) {
            if (!L_ANY(act)) break;
            CLBOX_FOLD_STEP_(CLBOX_TRAP_, , 1)
        }
        for (; i < n; i++) {
            if (!L_ANY(act)) break;
            CLBOX_FOLD_STEP_(, , 1)
        }
    } else {
        for (; i < ci; i++) {
            if (!L_ANY(act)) break;
            CLBOX_FOLD_STEP_(CLBOX_TRAP_, if (rotate) { CLBOX_ROTATE_ }, 0)
        }
        for (; i < n; i++) {
            if (!L_ANY(act)) break;
            CLBOX_FOLD_STEP_(, if (rotate) { CLBOX_ROTATE_ }, 0)
        }
    }
    *trap = t;
    *iters = CLBOX_MASK_TO_LANE(it);
    return (L_SQRT(r2) - F->abs_sm1) / L_ABS(dr) - F->de_tail;
}

#endif

/* A point of the 3D view in the fractal's space: itself in 3D, the rotated, offset slice point in 4D. */
CLBOX_FN vec_t clbox_lift(lane_t x, lane_t y, lane_t z, const clbox_frac_t *F) {
#if CLBOX_DIM == 4
    const real *s = F->sl;
    return v_make(x * s[0] + y * s[4] + z * s[8] + s[12], x * s[1] + y * s[5] + z * s[9] + s[13],
                  x * s[2] + y * s[6] + z * s[10] + s[14], x * s[3] + y * s[7] + z * s[11] + s[15]);
#else
    return v_make(x, y, z);
#endif
}
#endif

#endif
