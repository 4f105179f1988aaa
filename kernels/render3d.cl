/* 3D render, and the 3D slice of 4D (the DE iterates in CLBOX_DIM = 4 on the lifted point): the
 * reference DE-Raytracer (math note section 8).
 *
 * One work-item per PACKET of CLBOX_W pixels: a CLBOX_PW x CLBOX_PH tile of neighbouring pixels (coherent
 * rays), one per lane (CLBOX_W = 1: the one-pixel-per-work-item scalar kernel, the same source). Lane k
 * is the pixel (CLBOX_LANE_DX[k], CLBOX_LANE_DY[k]) of the packet; pixels beyond the tile's edge repeat
 * the last valid pixel and are not written. The march, the normal, AO, shadows and shading run lane-wise
 * with masks, so every pixel gets exactly the operations of the scalar kernel (but for the start of a
 * coned tile's rays: see below).
 *
 * Depth of field (camera.aperture > 0): each sub-sample's ray starts on a thin lens (clbox_thin_lens), and
 * packet builds march a pixel's samples with refill (clbox_march_refill: each lane at its own pace).
 * camera.projection: perspective, an equidistant fisheye (a dome master at 180 degrees) or an equirect
 * 360 x 180 panorama (the pixel -> direction maps are in docs/scenes.md).
 * aa x aa stratified sub-samples at (k + 0.5)/aa (no dither: the same scene gives the same image), their
 * pre-tone-map colours averaged in a fixed order, then tone map, CSB and 1/gamma: RGBA is the DISPLAY
 * colour (the reference look). beauty is the scene-linear colour before any of that: the hit samples'
 * colours over all samples (premultiplied) with alpha = the share of samples that hit (coverage);
 * background what the other samples saw, so beauty.rgb + background = the mean the look is applied to.
 * The other passes come from the sub-sample with the nearest hit (the first sub-sample if all
 * miss): Z = camera-space depth (+inf on a miss), distance = ray distance, P = world position and
 * N = world normal (0 on a miss), albedo = orbit-trap colour before lighting, steps = march steps
 * (the ray's own: not the shared DEs of its tile's cone), trap = (min|x|, min|y|, min|z|, min|P|) used
 * for the colour (0 on a miss).
 *
 * The march runs only inside the scene's bound (empty space first: clbox_bound_span, proved on the host
 * by clbox/engine/bound.py), and packet builds march each 8x4 pixel tile's rays as one cone first where
 * they start at the eye (clbox_cone_start); see docs/performance.md.
 *
 * Structure defines: CLBOX_NORMAL4 (4-tap tetrahedral normal instead of 6-tap central differences),
 * CLBOX_COUNT (count work into `counters`, for the benchmark), CLBOX_CONE_SCALAR (the scalar kernel
 * marches the tile cones too, bit for bit as the packet kernels: a test's build option). */
#include "mandelbox.h"
#include "clbox_post.h"
#include "clbox_march.h"   /* the DE call site, the bound span, sphere tracing */
#include "clbox_shade.h"   /* a marched ray's colour and passes */
#include "clbox_camera.h"  /* sample sequences, the lens, cameras and eye rays */
#include "clbox_cone.h"    /* a tile's rays marched as one cone */
#include "clbox_refill.h"  /* lanes marching their own samples; one sample's trace */

__kernel void clbox_render3d(__global const real *restrict P, const int nt, const int stride,
                             const int x0, const int y0, const int tw,
                             const int th, const int W, const int H, const int passmask,
                             __global float *restrict rgba, __global float *restrict zbuf,
                             __global float *restrict nbuf, __global float *restrict stepbuf,
                             __global float *restrict trapbuf, __global float *restrict beautybuf,
                             __global float *restrict backbuf, __global float *restrict distbuf,
                             __global float *restrict pbuf, __global float *restrict albedobuf,
                             __global float *restrict counters) {
    CLBOX_PACKET_BEGIN
    const int n = (int)P[CLBOX_SL_AA];
    const real aspect = (real)W / (real)H;
    clbox_cam_t cam;
    clbox_load_cam(&cam, P);
    const lane_t ru = cam.aperture > (real)0 ? clbox_lane_hash(px, py, 1u) : L(0);
    const lane_t rv = cam.aperture > (real)0 ? clbox_lane_hash(px, py, 2u) : L(0);
    col_t acc = c_make(L(0), L(0), L(0)), hits = c_make(L(0), L(0), L(0));
    lane_t cover = L(0);
    clbox_sample3d_t best, s;
    clbox_no_sample(&best);
    clbox_begun_t begun;
    for (int k0 = 0; k0 < n * n;) {
        /* motion blur: sample k sees the scene at its time stratum, parameter set k * nt / n^2 of the nt
         * uploaded one after another (every value may move; the program is the same); the samples of
         * one stratum are marched together, CLBOX_REFILL at a time (refill, above), then shaded in order */
        const int ti = k0 * nt / (n * n);
        int k1 = k0 + 1;
        while (k1 < n * n && k1 - k0 < CLBOX_REFILL && k1 * nt / (n * n) == ti) k1++;
        __global const real *restrict Pt = P + ti * stride;
        if (nt > 1) {
            clbox_load_frac(&F, Pt);
            clbox_load_cam(&cam, Pt);
        }
        /* with a lens, the rays of neighbouring pixels part and a packet would wait for its slowest: refill
         * (measured: Fig. 3c at aa 3, 1.28x; without a lens 0.98x, Fig. 1a 0.88x: its rays are coherent) */
        const int refill = CLBOX_W > 1 && cam.aperture > (real)0;
        if (refill) {
            const clbox_pixel_t pix = {px, py, 0, 0, W, H, 1};
            clbox_march_grid(&cam, aspect, &pix, n, k0, k1, ru, rv, valid, &F, Pt, &begun, &work);
        }
        for (int k = k0; k < k1; k++) {
            if (refill) {
                clbox_shade_begun(&begun, k - k0, &cam, &F, Pt, &s, &work);
            } else {
                real ox, oy, uk, vk;
                clbox_grid_sample(k, n, &ox, &oy, &uk, &vk);
                const clbox_pixel_t pix = {px, py, ox, oy, W, H, 1};
                clbox_sample3d(&cam, aspect, (px + ox) / (real)W, (py + oy) / (real)H, uk, vk, ru, rv, valid, &pix,
                               &F, Pt, &s, &work);
            }
            acc = c_make(acc.x + s.colour.x, acc.y + s.colour.y, acc.z + s.colour.z);
            const mask_t hit = s.z < L(INFINITY);
            hits = c_make(hits.x + L_SEL(hit, s.colour.x, L(0)), hits.y + L_SEL(hit, s.colour.y, L(0)),
                          hits.z + L_SEL(hit, s.colour.z, L(0)));
            cover += L_SEL(hit, L(1), L(0));
            clbox_keep_nearest(&best, &s);
        }
        k0 = k1;
    }
    const real inv = (real)1 / (real)(n * n);
    col_t c = c_make(acc.x / (real)(n * n), acc.y / (real)(n * n), acc.z / (real)(n * n));
    if (passmask & 1)
        c = clbox_display(c, (int)P[CLBOX_SL_TONE], P[CLBOX_SL_EXPOSURE], P[CLBOX_SL_BRIGHTNESS],
                          P[CLBOX_SL_SATURATION], P[CLBOX_SL_CONTRAST], P[CLBOX_SL_GAMMA]);
    for (int k = 0; k < CLBOX_W; k++) {
        if (!L_LANE(valid, k)) continue;
        const int o = (int)L_LANE(ly, k) * tw + (int)L_LANE(lx, k);
        if (passmask & 1) CLBOX_STORE_RGBA(rgba, o, c, k);
        if (passmask & 32) {  /* scene-linear, premultiplied by the coverage (the hit samples' share) */
            beautybuf[4 * o] = (float)(L_LANE(hits.x, k) * inv);
            beautybuf[4 * o + 1] = (float)(L_LANE(hits.y, k) * inv);
            beautybuf[4 * o + 2] = (float)(L_LANE(hits.z, k) * inv);
            beautybuf[4 * o + 3] = (float)(L_LANE(cover, k) * inv);
        }
        if (passmask & 64) {  /* what the missing samples saw: background, gradient, glow */
            backbuf[3 * o] = (float)((L_LANE(acc.x, k) - L_LANE(hits.x, k)) * inv);
            backbuf[3 * o + 1] = (float)((L_LANE(acc.y, k) - L_LANE(hits.y, k)) * inv);
            backbuf[3 * o + 2] = (float)((L_LANE(acc.z, k) - L_LANE(hits.z, k)) * inv);
        }
        clbox_store_passes(&best, k, o, passmask, zbuf, nbuf, stepbuf, trapbuf, distbuf, pbuf, albedobuf);
    }
    CLBOX_PACKET_END
}

/* Sample j's image point (fx, fy) of the pixels (px, py): the sub-pixel position is R2 (steps 1/phi_2,
 * 1/phi_2^2, phi_2 = 1.3247179572447460, the real root of x^3 = x + 1), whose 2D points spread best,
 * rotated by the pixel's (su, sv); the lens point (the callers): dimensions 3-4 of R4 (phi_4 =
 * 1.1673039782614187, x^5 = x + 1), not a shifted copy of the same lattice. */
CLBOX_FN void clbox_seq_point(int j, lane_t su, lane_t sv, lane_t px, lane_t py, int W, int H, lane_t *fx, lane_t *fy) {
    lane_t ox = su + clbox_rseq(j, (real)0.7548776662466927), oy = sv + clbox_rseq(j, (real)0.5698402909980532);
    ox = ox - L_FLOOR(ox);
    oy = oy - L_FLOOR(oy);
    *fx = (px + ox) / (real)W;
    *fy = (py + oy) / (real)H;
}

#define CLBOX_SUMS 9  /* per pixel: colour sum (3), display luminance sum and sum of squares, hit colour sum (3), hits */

/* Adaptive sampling (render.noise > 0): samples [j0, j0 + count) of each ACTIVE pixel's own sequence,
 * for the host to add to what earlier rounds gave and to decide which pixels go on. Sample j of a pixel
 * is the j-th point of Roberts' R2 sequence (the sub-pixel position) and of dimensions 3-4 of R4 (the
 * lens point), each rotated by a hash of the pixel's image coordinates; time stratum j mod nt. So a pixel's samples
 * and the decisions made from them depend on nothing but the pixel: tiles, regions and farm tasks give
 * the same bits. Written per pixel: sums = (sum of pre-tone-map colour x, y, z, sum of the samples'
 * display luminance, sum of its squares, sum of the hit samples' colour x, y, z, hit samples); the
 * other passes from the launch's nearest hit. */
__kernel void clbox_render3d_seq(__global const real *restrict P, const int nt, const int stride,
                                 const int x0, const int y0, const int tw, const int W, const int H,
                                 const int passmask, const int j0, const int count,
                                 __global const int *restrict pixels, const int npix,
                                 __global float *restrict sums, __global float *restrict zbuf,
                                 __global float *restrict nbuf, __global float *restrict stepbuf,
                                 __global float *restrict trapbuf, __global float *restrict distbuf,
                                 __global float *restrict pbuf, __global float *restrict albedobuf) {
    /* a packet of the next CLBOX_W still-active pixels (tile offsets, in packet order), so lanes stay
     * full as pixels drop out; lanes past the end repeat the last pixel and are not written */
    const int base = get_global_id(0) * CLBOX_W;
    if (base >= npix) return;
    lane_t lx = L(0), ly = L(0), index = L(0);
    for (int k = 0; k < CLBOX_W; k++) {
        const int o = pixels[min(base + k, npix - 1)];
        L_SETLANE(lx, k, (real)(o % tw));
        L_SETLANE(ly, k, (real)(o / tw));
        L_SETLANE(index, k, (real)(base + k));
    }
    const mask_t live = index < (real)npix;
    const lane_t px = lx + (real)x0, py = ly + (real)y0;
    clbox_frac_t F;
    clbox_load_frac(&F, P);
    clbox_work_t work;
    work.fold = work.de = work.steps = L(0);
    work.trips = work.calls = 0;
    const real aspect = (real)W / (real)H;
    clbox_cam_t cam;
    clbox_load_cam(&cam, P);
    const lane_t su = clbox_lane_hash(px, py, 3u), sv = clbox_lane_hash(px, py, 4u);
    const lane_t ru = clbox_lane_hash(px, py, 1u), rv = clbox_lane_hash(px, py, 2u);
    const int tone = (int)P[CLBOX_SL_TONE];
    const real exposure = P[CLBOX_SL_EXPOSURE], brightness = P[CLBOX_SL_BRIGHTNESS];
    const real saturation = P[CLBOX_SL_SATURATION], contrast = P[CLBOX_SL_CONTRAST], gamma = P[CLBOX_SL_GAMMA];
    col_t acc = c_make(L(0), L(0), L(0)), hits = c_make(L(0), L(0), L(0));
    lane_t lum1 = L(0), lum2 = L(0), cover = L(0);
    clbox_sample3d_t best, s;
    clbox_no_sample(&best);
    /* with a lens, the lanes march their pixels' samples with refill, CLBOX_REFILL at a time, where the
     * samples share their time (one stratum); measured at 320x180, noise 0.04: Fig. 3c with a lens 1.27x,
     * without one Fig. 1a 0.83x and Fig. 3d 0.94x (as in the grid kernel) */
    const int refill = CLBOX_W > 1 && nt == 1 && cam.aperture > (real)0;
    clbox_begun_t begun;
    for (int c0 = j0; c0 < j0 + count; c0 += CLBOX_REFILL) {
        const int c1 = min(c0 + CLBOX_REFILL, j0 + count);
        if (refill) {
            for (int j = c0; j < c1; j++) {
                lane_t fx, fy;
                clbox_seq_point(j, su, sv, px, py, W, H, &fx, &fy);
                clbox_begin_sample(&begun, j - c0, &cam, aspect, fx, fy, clbox_rseq(j, (real)0.6287067210378086),
                                   clbox_rseq(j, (real)0.5385972572236101), ru, rv, live, L(0), &F, P);
            }
            clbox_march_refill(&begun, c1 - c0, &F, P, &work);
        }
        for (int j = c0; j < c1; j++) {
            __global const real *restrict Pt = P + (j % nt) * stride;
            if (nt > 1) {
                clbox_load_frac(&F, Pt);
                clbox_load_cam(&cam, Pt);
            }
            if (refill) {
                clbox_shade_begun(&begun, j - c0, &cam, &F, Pt, &s, &work);
            } else {
                lane_t fx, fy;
                clbox_seq_point(j, su, sv, px, py, W, H, &fx, &fy);
                const clbox_pixel_t pix = {px, py, 0, 0, W, H, 0};  /* no cone: these packets are not tiles */
                clbox_sample3d(&cam, aspect, fx, fy, clbox_rseq(j, (real)0.6287067210378086),
                               clbox_rseq(j, (real)0.5385972572236101), ru, rv, live, &pix, &F, Pt, &s, &work);
            }
            acc = c_make(acc.x + s.colour.x, acc.y + s.colour.y, acc.z + s.colour.z);
            const col_t d = clbox_display(s.colour, tone, exposure, brightness, saturation, contrast, gamma);
            const lane_t lum = (real)0.2126 * d.x + (real)0.7152 * d.y + (real)0.0722 * d.z;
            lum1 += lum;
            lum2 += lum * lum;
            const mask_t hit = s.z < L(INFINITY);
            hits = c_make(hits.x + L_SEL(hit, s.colour.x, L(0)), hits.y + L_SEL(hit, s.colour.y, L(0)),
                          hits.z + L_SEL(hit, s.colour.z, L(0)));
            cover += L_SEL(hit, L(1), L(0));
            clbox_keep_nearest(&best, &s);
        }
    }
    for (int k = 0; k < CLBOX_W; k++) {
        if (base + k >= npix) break;
        const int o = pixels[base + k];
        sums[CLBOX_SUMS * o] = (float)L_LANE(acc.x, k);
        sums[CLBOX_SUMS * o + 1] = (float)L_LANE(acc.y, k);
        sums[CLBOX_SUMS * o + 2] = (float)L_LANE(acc.z, k);
        sums[CLBOX_SUMS * o + 3] = (float)L_LANE(lum1, k);
        sums[CLBOX_SUMS * o + 4] = (float)L_LANE(lum2, k);
        sums[CLBOX_SUMS * o + 5] = (float)L_LANE(hits.x, k);
        sums[CLBOX_SUMS * o + 6] = (float)L_LANE(hits.y, k);
        sums[CLBOX_SUMS * o + 7] = (float)L_LANE(hits.z, k);
        sums[CLBOX_SUMS * o + 8] = (float)L_LANE(cover, k);
        clbox_store_passes(&best, k, o, passmask, zbuf, nbuf, stepbuf, trapbuf, distbuf, pbuf, albedobuf);
    }
}

/* The display colour (tone map, CSB, 1/gamma) of n mean colours (x, y, z per pixel), as the render
 * kernels apply it: the last step of an adaptive render. */
__kernel void clbox_display3d(__global const real *restrict P, __global const float *restrict mean,
                              __global float *restrict out, const int count) {
    const int i0 = get_global_id(0) * CLBOX_W;
    if (i0 >= count) return;
    lane_t x = L(0), y = L(0), z = L(0);
    for (int k = 0; k < CLBOX_W; k++) {
        const int i = min(i0 + k, count - 1);
        L_SETLANE(x, k, mean[3 * i]);
        L_SETLANE(y, k, mean[3 * i + 1]);
        L_SETLANE(z, k, mean[3 * i + 2]);
    }
    const col_t c = clbox_display(c_make(x, y, z), (int)P[CLBOX_SL_TONE], P[CLBOX_SL_EXPOSURE],
                                  P[CLBOX_SL_BRIGHTNESS], P[CLBOX_SL_SATURATION], P[CLBOX_SL_CONTRAST],
                                  P[CLBOX_SL_GAMMA]);
    for (int k = 0; k < CLBOX_W && i0 + k < count; k++) {
        out[3 * (i0 + k)] = (float)L_LANE(c.x, k);
        out[3 * (i0 + k) + 1] = (float)L_LANE(c.y, k);
        out[3 * (i0 + k) + 2] = (float)L_LANE(c.z, k);
    }
}

/* Debug/test entry: the raw DE (no fudge), escape iteration and trap at N points of the 3D view space
 * (lifted through the slice in 4D), CLBOX_W points per work-item. out: N x 6 reals =
 * (de, iterations, trap.x, trap.y, trap.z, trap.w). */
__kernel void clbox_de_points(__global const real *restrict pts, __global real *restrict out,
                              __global const real *restrict P, const int count) {
    const int i0 = get_global_id(0) * CLBOX_W;
    if (i0 >= count) return;
    clbox_frac_t F;
    clbox_load_frac(&F, P);
    clbox_work_t work;
    lane_t x = L(0), y = L(0), z = L(0);
    for (int k = 0; k < CLBOX_W; k++) {
        const int i = min(i0 + k, count - 1);
        L_SETLANE(x, k, pts[3 * i]);
        L_SETLANE(y, k, pts[3 * i + 1]);
        L_SETLANE(z, k, pts[3 * i + 2]);
    }
    clbox_trap_t trap = clbox_trap_start();
    lane_t it;
    lane_t de = clbox_de(clbox_lift(x, y, z, &F), MASK_TRUE, &F, P, &trap, &it, &work);
    for (int k = 0; k < CLBOX_W && i0 + k < count; k++) {
        const int i = i0 + k;
        out[6 * i] = L_LANE(de, k);
        out[6 * i + 1] = L_LANE(it, k);
        out[6 * i + 2] = L_LANE(trap.x, k);
        out[6 * i + 3] = L_LANE(trap.y, k);
        out[6 * i + 4] = L_LANE(trap.z, k);
        out[6 * i + 5] = L_LANE(trap.w, k);
    }
}
