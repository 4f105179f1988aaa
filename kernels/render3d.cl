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
#include "clbox_nested.h"  /* the nested stratified samples of adaptive renders */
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

#define CLBOX_SAMPLE_VALUES 6  /* per sample: pre-tone-map colour (3), linear luminance, hit (0 or 1), march steps */
#include "clbox_rounds.h"  /* adaptive rounds on the device: sums, stop rule, the next list, the picture */

/* Adaptive sampling (render.noise > 0): samples [j0, j0 + count) of the nested pattern
 * (clbox_nested.h) of each of the npix listed pixels pixels[p0 ..], added to the pixels' running sums in
 * sample order (clbox_nested_add; their blocks and error after the round: clbox_nested_error). A
 * work-item's CLBOX_W lanes take `slots` samples of each of CLBOX_W / slots consecutive listed pixels
 * (neighbours, in packet order), so a round's rays are near each other however few pixels it has left;
 * lane (g, q) marches samples q, q + slots, ... of its pixel (with a lens, CLBOX_REFILL of them at a time
 * with refill), and a pixel's samples are all in one work-item. Every sample is traced by itself, from its
 * image tile's cone reach where the view is coned (clbox_tile_cones: a cone of the tile's whole footprint,
 * so any sample position of its pixels may take it), and the values depend on nothing but the pixel and
 * the sample: any packet shape, lane count, tile, region or farm task gives the same bits. The passes of
 * `passmask` but colour are written for each sample (index i * count + q) for clbox_nested_nearest to
 * choose from; with `write_samples`, each sample's colour, linear luminance (clbox_lum), hit and steps too
 * (tests and scripts: clbox.engine.adaptive.nested_samples). With motion blur (nt > 1) the host gives one
 * slot (a work-item's lanes take the same sample, so they share its time stratum's parameter set). */
__kernel void clbox_render3d_nested(__global const real *restrict P, const int nt, const int stride,
                                    const int x0, const int y0, const int tw, const int W, const int H,
                                    const int passmask, const int j0, const int count, const int slots,
                                    __global const int *restrict pixels, const int p0, const int npix,
                                    __global const real *restrict cones, const int ctx0, const int cty0,
                                    const int cntx, const int block, const int merge, const int k0, const int k1,
                                    __global clbox_acc_t *restrict acc, __global float *restrict blk,
                                    __global float *restrict err2, const int write_samples,
                                    __global float *restrict samples, __global float *restrict zbuf,
                                    __global float *restrict nbuf, __global float *restrict stepbuf,
                                    __global float *restrict trapbuf, __global float *restrict distbuf,
                                    __global float *restrict pbuf, __global float *restrict albedobuf) {
    const int S = min(slots, CLBOX_W), G = CLBOX_W / S;
    const int base = get_global_id(0) * G;
    if (base >= npix) return;
    const int sh = 31 - clz(S);  /* S is a power of two (the host's _lanes): lane k is slot k & (S - 1) of pixel k >> sh */
    int item[CLBOX_W], slot[CLBOX_W], gx[CLBOX_W], gy[CLBOX_W];
    for (int g = 0; g < G; g++) {  /* each pixel's place once (a division), not once a lane */
        const int o = pixels[p0 + min(base + g, npix - 1)];
        gx[g] = o % tw + x0;
        gy[g] = o / tw + y0;
    }
    real a_px[CLBOX_W], a_py[CLBOX_W], a_slot[CLBOX_W], a_group[CLBOX_W], a_start[CLBOX_W];
    for (int k = 0; k < CLBOX_W; k++) {
        const int g = k >> sh;
        item[k] = base + g;
        slot[k] = k & (S - 1);
        a_px[k] = (real)gx[g];
        a_py[k] = (real)gy[g];
        a_slot[k] = (real)slot[k];
        a_group[k] = (real)g;
        /* where each lane's rays may start: its image tile's cone reach (clbox_tile_cones; none: cntx 0) */
        a_start[k] = cntx > 0 ? cones[(gy[g] / CLBOX_CONE_TH - cty0) * cntx + gx[g] / CLBOX_CONE_TW - ctx0] : (real)0;
    }
    lane_t px, py, slots_l, group_l, start;  /* lane k: its pixel, slot, pixel of the work-item, start */
    L_LOAD(px, a_px);
    L_LOAD(py, a_py);
    L_LOAD(slots_l, a_slot);
    L_LOAD(group_l, a_group);
    L_LOAD(start, a_start);
    const clbox_nested_seeds_t seeds = clbox_nested_seeds(CLBOX_TO_U(px), CLBOX_TO_U(py));
    const ulane_t slot_u = CLBOX_TO_U(slots_l);
    int bits = 0;  /* the bits a sample index of this launch may have */
    while (bits < 32 && ((uint)(j0 + count - 1) >> bits)) bits++;
    clbox_frac_t F;
    clbox_load_frac(&F, P);
    clbox_work_t work;
    work.fold = work.de = work.steps = L(0);
    work.trips = work.calls = 0;
    const real aspect = (real)W / (real)H;
    clbox_cam_t cam;
    clbox_load_cam(&cam, P);
    const int tone = (int)P[CLBOX_SL_TONE];
    const real exposure = P[CLBOX_SL_EXPOSURE], brightness = P[CLBOX_SL_BRIGHTNESS];
    const real contrast = P[CLBOX_SL_CONTRAST], gamma = P[CLBOX_SL_GAMMA];
    const int refill = CLBOX_W > 1 && nt == 1 && cam.aperture > (real)0;
    const int per = refill ? CLBOX_REFILL : 1;  /* a lane's samples begun together */
    int lens = 0;  /* a lens in any of the shutter's parameter sets: the samples need their lens points */
    for (int t = 0; t < nt; t++) lens |= P[t * stride + CLBOX_SL_APERTURE] > (real)0;
    /* each pixel's running sums from the earlier rounds (none before the first), and this round's blocks */
    clbox_acc_t sum[CLBOX_W][CLBOX_SUMS], fresh[CLBOX_W][CLBOX_MAX_BLOCKS];
    for (int g = 0; g < G; g++) {
        const int o = pixels[p0 + min(base + g, npix - 1)];
        for (int c = 0; c < CLBOX_SUMS; c++) sum[g][c] = j0 > 0 ? acc[CLBOX_SUMS * o + c] : 0;
        for (int c = 0; c < CLBOX_MAX_BLOCKS; c++) fresh[g][c] = 0;
    }
    clbox_begun_t begun;
    clbox_sample3d_t s;
    for (int q0 = 0; q0 < count; q0 += per * S) {
        const int n = min(per, (count - q0 + S - 1) / S);
        lane_t fx[CLBOX_REFILL], fy[CLBOX_REFILL], uk[CLBOX_REFILL], vk[CLBOX_REFILL];
        mask_t live[CLBOX_REFILL];
        for (int r = 0; r < n; r++) {
            /* lane (g, q): sample j0 + q0 + r S + q of its pixel (the last one repeated past the count) */
            const ulane_t j = (ulane_t)((uint)(j0 + q0 + r * S)) + slot_u;
            clbox_nested_point(CLBOX_UMIN(j, (uint)(j0 + count - 1)), bits, &seeds, lens, &fx[r], &fy[r], &uk[r],
                               &vk[r]);
            fx[r] = (px + fx[r]) / (real)W;
            fy[r] = (py + fy[r]) / (real)H;
            /* a lane is live where its pixel is listed and its sample within the count */
            live[r] = (group_l < (real)(npix - base)) & (slots_l < (real)(count - q0 - r * S));
        }
        if (refill) {
            for (int r = 0; r < n; r++)
                clbox_begin_sample(&begun, r, &cam, aspect, fx[r], fy[r], uk[r], vk[r], L(0), L(0), live[r], L(0), &F,
                                   P);
            clbox_march_refill(&begun, n, &F, P, &work);
        }
        for (int r = 0; r < n; r++) {
            /* one slot with motion blur: every lane takes sample j0 + q0 + r, of one time stratum */
            __global const real *restrict Pt = P + clbox_nested_time((uint)(j0 + q0 + r), nt) * stride;
            if (nt > 1) {
                clbox_load_frac(&F, Pt);
                clbox_load_cam(&cam, Pt);
            }
            if (refill)
                clbox_shade_begun(&begun, r, &cam, &F, Pt, &s, &work);
            else
                clbox_sample3d_lanes(&cam, aspect, fx[r], fy[r], uk[r], vk[r], live[r], start, &F, Pt, &s, &work);
            const lane_t lum = clbox_lum(s.colour);
            for (int k = 0; k < CLBOX_W; k++) {
                const int qk = q0 + r * S + slot[k];
                if (item[k] >= npix || qk >= count) continue;
                const int o = item[k] * count + qk;
                const float v[CLBOX_SAMPLE_VALUES] = {(float)L_LANE(s.colour.x, k), (float)L_LANE(s.colour.y, k),
                                                      (float)L_LANE(s.colour.z, k), (float)L_LANE(lum, k),
                                                      L_LANE(s.z, k) < INFINITY ? 1.0f : 0.0f, (float)L_LANE(s.steps, k)};
                clbox_nested_add(sum[k >> sh], fresh[k >> sh], v, qk, block);
                if (write_samples)
                    for (int c = 0; c < CLBOX_SAMPLE_VALUES; c++) samples[CLBOX_SAMPLE_VALUES * o + c] = v[c];
                clbox_store_passes(&s, k, o, passmask, zbuf, nbuf, stepbuf, trapbuf, distbuf, pbuf, albedobuf);
            }
        }
    }
    /* each pixel's error of its mean luminance, carried through the display (clbox_display_error2) */
    float mean[CLBOX_W], se2[CLBOX_W], e2[CLBOX_W];
    const int ng = min(G, npix - base);
    for (int g = 0; g < ng; g++) {
        const int o = pixels[p0 + base + g];
        for (int c = 0; c < CLBOX_SUMS; c++) acc[CLBOX_SUMS * o + c] = sum[g][c];
        se2[g] = clbox_nested_error(blk + CLBOX_MAX_BLOCKS * o, fresh[g], sum[g], j0, count, block, merge, k0, k1);
        mean[g] = sum[g][3] / (float)(j0 + count);
    }
    clbox_display_error2(mean, se2, ng, tone, exposure, brightness, contrast, gamma, e2);
    for (int g = 0; g < ng; g++) err2[pixels[p0 + base + g]] = e2[g];
}

/* The cones of adaptive renders: for each image tile (CLBOX_CONE_TW x CLBOX_CONE_TH pixels, ntx across from
 * tile (tx0, ty0)) of a perspective pinhole view, how far every ray through any point of it may march
 * before it needs its own steps (clbox_footprint_cone: one cone whatever the samples' positions in their
 * pixels; clbox_cone_reach), or 0 where nothing is coned (the CONE slot, the eye outside the bound, a lens,
 * another projection, a tile too wide). The chain is the same bits in every build. */
__kernel void clbox_tile_cones(__global const real *restrict P, const int W, const int H, const int tx0,
                               const int ty0, const int ntx, const int ntiles, __global real *restrict reach) {
    const int i = get_global_id(0);
    if (i >= ntiles) return;
    clbox_frac_t F;
    clbox_load_frac(&F, P);
    clbox_cam_t cam;
    clbox_load_cam(&cam, P);
    clbox_work_t work;
    work.fold = work.de = work.steps = L(0);
    work.trips = work.calls = 0;
    real out = 0, o[3], a[3], chord, seen_fold = 0, seen_de = 0;
    if (cam.projection == 0 && cam.aperture == (real)0 && cam.ods == (real)0 && clbox_cone_from_eye(&cam, &F, P)
        && clbox_footprint_cone(&cam, (real)W / (real)H, W, H, (real)((tx0 + i % ntx) * CLBOX_CONE_TW),
                                (real)((ty0 + i / ntx) * CLBOX_CONE_TH), o, a, &chord)
        && chord < CLBOX_CONE_WIDEST * P[CLBOX_SL_STEP])
        out = clbox_cone_reach(o, a, (real)0, chord, &F, P, &seen_fold, &seen_de, &work);
    reach[i] = out;
}

/* Test entry: samples [0, count) of the nested pattern of `n` pixels (x, y pairs): (ox, oy, uk, vk,
 * time stratum of nt) each, as the adaptive kernel takes them. */
__kernel void clbox_nested_points(__global const int *restrict xy, const int n, const int count, const int nt,
                                  __global real *restrict out) {
    const int i = get_global_id(0);
    if (i >= n) return;
    const clbox_nested_seeds_t seeds = clbox_nested_seeds((ulane_t)((uint)xy[2 * i]), (ulane_t)((uint)xy[2 * i + 1]));
    for (int j0 = 0; j0 < count; j0 += CLBOX_W) {
        lane_t jl = L(0);
        for (int k = 0; k < CLBOX_W; k++) L_SETLANE(jl, k, (real)min(j0 + k, count - 1));
        lane_t ox, oy, uk, vk;
        clbox_nested_point(CLBOX_TO_U(jl), 32, &seeds, 1, &ox, &oy, &uk, &vk);
        for (int k = 0; k < CLBOX_W && j0 + k < count; k++) {
            __global real *o = out + 5 * (i * count + j0 + k);
            o[0] = L_LANE(ox, k);
            o[1] = L_LANE(oy, k);
            o[2] = L_LANE(uk, k);
            o[3] = L_LANE(vk, k);
            o[4] = (real)clbox_nested_time((uint)(j0 + k), nt);
        }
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
