/* 2D escape-time render: the reference's figure_3a/3b iteration with z1/z2 and the smooth colouring of
 * Progressive2DColoring (math note 2.0 "2D figure_3b", 4 "2D escape-time", 5 "2D").
 * One work-item per packet of CLBOX_W pixels (CLBOX_PW x CLBOX_PH, one per lane; CLBOX_W = 1 is the
 * one-pixel scalar kernel, the same source; see render3d.cl). aa x aa stratified sub-samples at
 * (k + 0.5)/aa, averaged in a fixed order. RGBA receives the DISPLAY colour in [0, 1]; "iterations" the
 * escape iteration of the central sub-sample (0-based index of the iteration whose |P| first exceeded
 * the bailout after pre_iterations, or the iteration count if it never did). */
#include "mandelbox.h"
#include "clbox_post.h"

/* The 2D iteration count and colour (before ^gamma) for the points c0 of the live lanes. Returns the
 * reference's i per lane. */
static lane_t clbox_sample2d(vec_t c0, mask_t live, const clbox_frac_t *F, __global const real *restrict P,
                             col_t *colour, clbox_work_t *work) {
    vec_t p = c0;
#ifdef CLBOX_JULIA
    const vec_t c = clbox_centre(F->julia);
#else
    const vec_t c = c0;
#endif
#ifdef CLBOX_FORMULA
    int walk = 0, used = 0; /* the formula's stage walk (clbox_formula_next) */
#ifdef CLBOX_FORMULA_CYCLE
    vec_t p1 = p, p2 = p; /* z one and two iterations before (the 2-cycle stop) */
#endif
#else
    const vec_t sc = clbox_centre(F->shape_c), mc = clbox_centre(F->min_c);
    const real fold = F->fold, scale = F->scale, z1 = F->z1, z2 = F->z2;
    const int rotate = F->rotate;
#endif
    const int pre = (int)P[CLBOX_SL_PRE_ITERS];
    const int coloring = (int)P[CLBOX_SL_COLORING];
    const real cfac = P[CLBOX_SL_COLOR_FACTOR];
    const real escape = P[CLBOX_SL_BAILOUT];
    const int n = F->iters;
    lane_t m = L(0), dsum = L(0), dist = L(0), it = L(0);
    mask_t act = live;
    for (int i = 0; i < n; i++) {
        if (!L_ANY(act)) break;
#ifdef CLBOX_FORMULA
        /* a formula (kind = "formula"): the generated stage of this iteration instead of the fold; its dr
         * and orbit-trap point are not used by an escape-time picture */
        const int s = clbox_formula_next(i, &walk, &used);
        if (s < 0) break;
        vec_t q = p, tq = p;
        lane_t dr = L(1);
        clbox_formula_stage(s, &q, &dr, c, P, &tq);
#else
        vec_t q = p;
        if (rotate) q = clbox_rotate(q, F->rot);
        q = clbox_box_fold(q, fold);
        /* shape inversion, figure_3b form: region tests without the z terms, ratios with them */
        vec_t qi = v_sub(q, sc);
        vec_t qm = v_sub(q, mc);
        lane_t r2 = v_dot(qi, qi);
        lane_t m2 = v_dot(qm, qm);
        lane_t I = clbox_rho_max(qi, P);
        lane_t K = clbox_rho_min(qm, P);
        lane_t I2 = I * I, K2 = K * K;
        lane_t e2 = I2 + z2;
        mask_t in_min = m2 < K2;
        mask_t in_max = !in_min & (r2 < I2);
        lane_t d2 = r2 + z1;
#ifdef CLBOX_MIN_RATIO
        lane_t R = e2 / L_SEL(in_min, K2, L_SEL(d2 != (real)0, d2, L(REAL_TINY)));
        R = L_SEL(in_min, R * F->min_factor, R);
#else
        lane_t R = e2 / L_SEL(d2 != (real)0, d2, L(REAL_TINY));
        R = L_SEL(in_min, L(F->min_scale * F->min_factor), R);
#endif
        R = L_SEL(in_min | in_max, R, L(1));
        qi = v_muls(qi, R);
        q = v_add(qi, sc);
        q = v_fmas(q, L(scale), c);
#endif
        lane_t nd = v_len(q);
        p = v_sel(act, q, p);
        dist = L_SEL(act, nd, dist);
#ifdef CLBOX_COUNT
        work->fold += L_SEL(act, L(1), L(0));
        work->trips += (real)1;
#endif
        if (i > pre) {
            dsum = L_SEL(act, dsum + dist, dsum);
            m = L_SEL(act, L_MIX(m, dist, cfac), m);
#ifdef CLBOX_FORMULA_CYCLE
            const vec_t back = v_sub(q, p2); /* Jos Leys' 2-cycle test: the lane stops as if it escaped */
            act = act & !(dist > escape) & !(v_dot(back, back) < (real)CLBOX_FORMULA_CYCLE);
#else
            act = act & !(dist > escape);
#endif
        }
#ifdef CLBOX_FORMULA_CYCLE
        p2 = p1;
        p1 = p;
#endif
        it += L_SEL(act, L(1), L(0));
    }
    const real C = P[CLBOX_SL_COLOR_C];
    lane_t col;
    if (coloring == 0) {
        col = (real)1 - L_LOG2((real)0.5 * L_LOG2(((it - (real)pre) / dsum) / C));
    } else if (coloring == 1) {
        col = (real)1 - L_LOG2((real)0.5 * L_LOG2(m / C));
    } else {
        col = it + (real)1 - L_LOG2((real)0.5 * L_LOG2(dist * dist));
    }
    const real3 phase = P[CLBOX_SL_GRAYSCALE] != (real)0 ? (real3)(0) : clbox_load3(P, CLBOX_SL_PHASE);
    const real fade = P[CLBOX_SL_FADE];
    col_t cyc = c_make(((real)0.5 + (real)0.5 * L_COS((real)6 * col + phase.x)) * fade,
                       ((real)0.5 + (real)0.5 * L_COS((real)6 * col + phase.y)) * fade,
                       ((real)0.5 + (real)0.5 * L_COS((real)6 * col + phase.z)) * fade);
    mask_t flat = dist >= escape;
    if (P[CLBOX_SL_FLATTEN] == (real)0) flat = MASK_FALSE;
    *colour = c_sel(flat, c_splat3(clbox_load3(P, CLBOX_SL_ESCAPE_COLOR)), cyc);
    return it;
}

__kernel void clbox_render2d(__global const real *restrict P, const int nt, const int stride,
                             const int x0, const int y0, const int tw,
                             const int th, const int W, const int H, const int passmask,
                             __global float *restrict rgba, __global float *restrict iters_out,
                             __global float *restrict counters) {
    CLBOX_PACKET_BEGIN
    const int n = (int)P[CLBOX_SL_AA];
    const real gamma = P[CLBOX_SL_GAMMA2D];
    real cx0 = P[CLBOX_SL_VIEW_C], cy0 = P[CLBOX_SL_VIEW_C + 1];
    real width = P[CLBOX_SL_VIEW_W];
    const real aspect = (real)H / (real)W;
    col_t acc = c_make(L(0), L(0), L(0));
    lane_t wsum = L(0);
    lane_t it_keep = L(0);
    for (int sy = 0; sy < n; sy++) {
        for (int sx = 0; sx < n; sx++) {
            /* motion blur: sample k sees the scene at its time stratum (see render3d.cl) */
            __global const real *restrict Pt = P + ((sy * n + sx) * nt / (n * n)) * stride;
            if (nt > 1) {
                clbox_load_frac(&F, Pt);
                cx0 = Pt[CLBOX_SL_VIEW_C];
                cy0 = Pt[CLBOX_SL_VIEW_C + 1];
                width = Pt[CLBOX_SL_VIEW_W];
            }
            lane_t fx = (px + ((real)sx + (real)0.5) / (real)n) / (real)W;
            lane_t fy = (py + ((real)sy + (real)0.5) / (real)n) / (real)H;
            vec_t c0 = v_make(cx0 + width * (fx - (real)0.5), cy0 + width * (((real)0.5 - fy) * aspect));
            col_t col;
            lane_t it = clbox_sample2d(c0, valid, &F, Pt, &col, &work);
            if (sx == n / 2 && sy == n / 2) it_keep = it;
            col = c_pow(col, gamma);
            mask_t ok = L_ISFINITE(col.x) & L_ISFINITE(col.y) & L_ISFINITE(col.z); /* NaN: weight 0 */
            acc = c_make(acc.x + L_SEL(ok, col.x, L(0)), acc.y + L_SEL(ok, col.y, L(0)),
                         acc.z + L_SEL(ok, col.z, L(0)));
            wsum += L_SEL(ok, L(1), L(0));
        }
    }
    col_t c = c_make(acc.x / wsum, acc.y / wsum, acc.z / wsum);
    c = c_sel(wsum > (real)0, c, c_make(L(0), L(0), L(0)));
    if (passmask & 1)
        c = clbox_display(c, 0, P[CLBOX_SL_EXPOSURE2D], P[CLBOX_SL_BRIGHTNESS2D], P[CLBOX_SL_SATURATION2D],
                          P[CLBOX_SL_CONTRAST2D], gamma);
    for (int k = 0; k < CLBOX_W; k++) {
        if (!L_LANE(valid, k)) continue;
        const int o = (int)L_LANE(ly, k) * tw + (int)L_LANE(lx, k);
        if (passmask & 1) CLBOX_STORE_RGBA(rgba, o, c, k);
        if (passmask & 2) iters_out[o] = (float)L_LANE(it_keep, k);
    }
    CLBOX_PACKET_END
}
