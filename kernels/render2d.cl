/* 2D escape-time render: the reference's figure_3a/3b iteration with z1/z2 and the smooth colouring of
 * Progressive2DColoring (math note 2.0 "2D figure_3b", 4 "2D escape-time", 5 "2D").
 * One work-item per pixel of a tile; aa x aa stratified sub-samples at (k + 0.5)/aa, averaged in a fixed
 * order. RGBA receives the DISPLAY colour in [0, 1]; "iterations" the escape iteration of the central
 * sub-sample (0-based index of the iteration whose |P| first exceeded the bailout after pre_iterations,
 * or the iteration count if it never did). */
#include "mandelbox.h"
#include "clbox_post.h"

/* One 2D iteration count and colour (before ^gamma) for the point c0. Returns the reference's i. */
static int clbox_sample2d(vec_t c0, const clbox_frac_t *F, __global const real *restrict P, real3 *colour) {
    vec_t p = c0;
#ifdef CLBOX_JULIA
    const vec_t c = F->julia;
#else
    const vec_t c = c0;
#endif
    const int pre = (int)P[CLBOX_SL_PRE_ITERS];
    const int coloring = (int)P[CLBOX_SL_COLORING];
    const real cfac = P[CLBOX_SL_COLOR_FACTOR];
    const real escape = P[CLBOX_SL_BAILOUT];
    real m = 0, dsum = 0, dist = 0;
    int i;
    for (i = 0; i < F->iters; i++) {
        if (F->rotate) p = clbox_rotate(p, F);
        p = clbox_box_fold(p, F->fold);
        /* shape inversion, figure_3b form: region tests without the z terms, ratios with them */
        vec_t q = p - F->shape_c;
        vec_t qm = p - F->min_c;
        real r2 = dot(q, q);
        real m2 = dot(qm, qm);
        real I = clbox_rho_max(q, P);
        real K = clbox_rho_min(qm, P);
        real I2 = I * I, K2 = K * K;
        real e2 = I2 + F->z2;
        if (m2 < K2) {
#ifdef CLBOX_MIN_RATIO
            q *= (e2 / K2) * F->min_factor;
#else
            q *= F->min_scale * F->min_factor;
#endif
        } else if (r2 < I2) {
            real d2 = r2 + F->z1;
            q *= e2 / (d2 != (real)0 ? d2 : REAL_TINY);
        }
        p = q + F->shape_c;
        p = F->scale * p + c;
        dist = length(p);
        if (i > pre) {
            dsum += dist;
            m = mix(m, dist, cfac);
            if (dist > escape) break;
        }
    }
    const real C = P[CLBOX_SL_COLOR_C];
    real col;
    if (coloring == 0) {
        col = (real)1 - log2((real)0.5 * log2(((real)(i - pre) / dsum) / C));
    } else if (coloring == 1) {
        col = (real)1 - log2((real)0.5 * log2(m / C));
    } else {
        col = (real)i + (real)1 - log2((real)0.5 * log2(dist * dist));
    }
    if (dist >= escape && P[CLBOX_SL_FLATTEN] != (real)0) {
        *colour = clbox_load3(P, CLBOX_SL_ESCAPE_COLOR);
    } else {
        real3 phase = P[CLBOX_SL_GRAYSCALE] != (real)0 ? (real3)(0) : clbox_load3(P, CLBOX_SL_PHASE);
        *colour = ((real)0.5 + (real)0.5 * cos((real)6 * col + phase)) * P[CLBOX_SL_FADE];
    }
    return i;
}

__kernel void clbox_render2d(__global const real *restrict P, const int x0, const int y0, const int tw,
                             const int th, const int W, const int H, const int passmask,
                             __global float *restrict rgba, __global float *restrict iters_out) {
    const int gx = get_global_id(0), gy = get_global_id(1);
    if (gx >= tw || gy >= th) return;
    const int px = x0 + gx, py = y0 + gy;
    clbox_frac_t F;
    clbox_load_frac(&F, P);
    const int n = (int)P[CLBOX_SL_AA];
    const real gamma = P[CLBOX_SL_GAMMA2D];
    const real2 centre = (real2)(P[CLBOX_SL_VIEW_C], P[CLBOX_SL_VIEW_C + 1]);
    const real width = P[CLBOX_SL_VIEW_W];
    const real aspect = (real)H / (real)W;
    real3 acc = (real3)(0);
    real wsum = 0;
    int it_keep = 0;
    for (int sy = 0; sy < n; sy++) {
        for (int sx = 0; sx < n; sx++) {
            real fx = ((real)px + ((real)sx + (real)0.5) / (real)n) / (real)W;
            real fy = ((real)py + ((real)sy + (real)0.5) / (real)n) / (real)H;
            real2 c0 = centre + width * (real2)(fx - (real)0.5, ((real)0.5 - fy) * aspect);
            real3 col;
            int it = clbox_sample2d(c0, &F, P, &col);
            if (sx == n / 2 && sy == n / 2) it_keep = it;
            col = pow(col, (real3)(gamma));
            if (!(isfinite(col.x) && isfinite(col.y) && isfinite(col.z))) continue; /* NaN: weight 0 */
            acc += col;
            wsum += (real)1;
        }
    }
    const int o = gy * tw + gx;
    if (passmask & 1) {
        real3 c = wsum > 0 ? acc / wsum : (real3)(0);
        c = clbox_display(c, 0, P[CLBOX_SL_EXPOSURE2D], P[CLBOX_SL_BRIGHTNESS2D], P[CLBOX_SL_SATURATION2D],
                          P[CLBOX_SL_CONTRAST2D], gamma);
        rgba[4 * o] = (float)c.x;
        rgba[4 * o + 1] = (float)c.y;
        rgba[4 * o + 2] = (float)c.z;
        rgba[4 * o + 3] = 1.0f;
    }
    if (passmask & 2) iters_out[o] = (float)it_keep;
}
