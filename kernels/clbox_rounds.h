/* Adaptive sampling's rounds on the device (clbox/engine/adaptive.py launches them): a round's samples
 * added to the pixels' running sums and each pixel's error from its strata (by the render kernel, which
 * holds all of a pixel's samples of the round: clbox_nested_add, clbox_nested_error), the nearest sample's
 * passes, the stop rule and the next round's list of pixels, so the host reads one number a round (how
 * many pixels go on) and the picture once at the end. Everything here but the display (of the picture,
 * and of a pixel's error: clbox_display_error2, lane-wise in `real` like the samples) is plain scalar code
 * (no lanes) in float with contraction off, so every build (scalar, packet, any lane width) gives the same
 * bits, and a pixel's numbers depend on nothing but its own samples and its first-round neighbours.
 *
 * Per pixel of the region's apron (index o = y * rw + x), kept across rounds: `acc` (CLBOX_SUMS sums:
 * colour, linear luminance and its square, hit colour, hits, march steps), `blk` (the luminance sums of
 * its CLBOX_MAX_BLOCKS aligned blocks of samples), `err2` (the squared error of the display of its mean
 * after the last round: clbox_display_error2),
 * `spread2` (its share of the noisiest first-round neighbour's squared error), `taken` (samples). */
#ifndef CLBOX_ROUNDS_H
#define CLBOX_ROUNDS_H

typedef float clbox_acc_t;  /* as the grid kernel's sums of up to aa x aa samples in real */
#define CLBOX_SUMS 10
#define CLBOX_MAX_BLOCKS 8

/* The squared standard error of the mean of n samples from their sum and sum of squares (inf below 2). */
CLBOX_FN float clbox_sample_err2(const float s1, const float s2, const int n) {
#pragma OPENCL FP_CONTRACT OFF
    if (n < 2) return INFINITY;
    return fmax(s2 - s1 * s1 / (float)n, 0.0f) / (float)(n - 1) / (float)n;
}

/* The squared error of the display value of a pixel's mean (what a viewer sees and the RMSE against a
 * reference measures) from its linear mean luminance and that mean's squared standard error: half the
 * display's range over the mean +- one standard error (clbox_display_grey; below 0 it is cut at 0),
 * squared; inf where the standard error is. The display is taken of the mean of linear colours, so the
 * error is carried through it rather than estimated from per-sample display values, which overstate it
 * where the display compresses (bright surface against dark sky). For n <= CLBOX_W pixels (float arrays
 * mean, se2, out e2): both ends of every pixel's range in one display call where 2n lanes fit (the first
 * round's work-items hold 8 pixels on 32 lanes), else two; every lane's value is its own, so how they are
 * packed changes no bits. */
CLBOX_FN void clbox_display_error2(const float *mean, const float *se2, const int n, int tone, real exposure,
                                   real brightness, real contrast, real gamma, float *e2) {
#pragma OPENCL FP_CONTRACT OFF
    const int one = 2 * n <= CLBOX_W;  /* lanes [0, n): mean + se, [n, 2n): mean - se */
    real a_up[CLBOX_W], a_down[CLBOX_W];
    for (int k = 0; k < CLBOX_W; k++) {
        const int g = min(one ? k % n : k, n - 1), below = one && k >= n;
        const float se = isfinite(se2[g]) ? sqrt(fmax(se2[g], 0.0f)) : 0.0f;
        a_up[k] = below ? fmax(mean[g] - se, 0.0f) : mean[g] + se;
        a_down[k] = fmax(mean[g] - se, 0.0f);
    }
    lane_t up, down;
    L_LOAD(up, a_up);
    L_LOAD(down, a_down);
    const lane_t hi = clbox_display_grey(up, tone, exposure, brightness, contrast, gamma);
    const lane_t lo = one ? hi : clbox_display_grey(down, tone, exposure, brightness, contrast, gamma);
    for (int g = 0; g < n; g++) {
        const float e = ((float)L_LANE(hi, g) - (float)L_LANE(lo, one ? g + n : g)) * 0.5f;
        e2[g] = isfinite(se2[g]) ? e * e : INFINITY;
    }
}

/* One sample's values (CLBOX_SAMPLE_VALUES, as float) added to a pixel's running sums, and its luminance to
 * this round's block of it (sample q of the round, blocks of `block`; 0: none). */
CLBOX_FN void clbox_nested_add(clbox_acc_t *sum, clbox_acc_t *fresh, const float *v, const int q, const int block) {
#pragma OPENCL FP_CONTRACT OFF
    const clbox_acc_t r = v[0], g = v[1], b = v[2], lum = v[3], hit = v[4];
    sum[0] += r;
    sum[1] += g;
    sum[2] += b;
    sum[3] += lum;
    sum[4] += lum * lum;
    sum[5] += hit * r;
    sum[6] += hit * g;
    sum[7] += hit * b;
    sum[8] += hit;
    sum[9] += v[5];
    if (block > 0) fresh[min(q / block, CLBOX_MAX_BLOCKS - 1)] += lum;
}

/* After a round from j0 to j0 + count samples: a pixel's blocks B brought to this round's block size
 * (`block` samples: merge earlier blocks `merge` at a time, the first k0 of them, then this round's
 * `fresh` blocks up to k in all; block 0: the round does not tile the blocks, which are then unusable
 * for good), and the squared error of its mean luminance: the spread of the block means over sqrt(k)
 * where every block is usable, else the samples' standard error (from its sums). */
CLBOX_FN float clbox_nested_error(__global float *B, const clbox_acc_t *fresh, const clbox_acc_t *sum, const int j0,
                                  const int count, const int block, const int merge, const int k0, const int k) {
#pragma OPENCL FP_CONTRACT OFF
    float e2 = NAN;
    if (block > 0) {
        float b[CLBOX_MAX_BLOCKS];  /* the blocks as written (summed from here, not read back from B) */
        for (int m = 0; m < k0; m++) {  /* the earlier rounds' blocks, merged `merge` at a time */
            float s = B[m * merge];
            for (int t = 1; t < merge; t++) s += B[m * merge + t];
            b[m] = s;
        }
        for (int c = k0; c < k; c++) b[c] = fresh[c - k0];
        for (int c = 0; c < k; c++) B[c] = b[c];
        float s1 = 0, s2 = 0;
        for (int c = 0; c < k; c++) {
            s1 += b[c];
            s2 += b[c] * b[c];
        }
        s1 /= (float)block;
        s2 /= (float)block * (float)block;
        const float d = s2 - s1 * s1 / (float)k;  /* NaN where an earlier round left the blocks unusable */
        if (!isnan(d)) e2 = fmax(d, 0.0f) / ((float)(k - 1) * (float)k);
    } else {
        B[0] = NAN;
    }
    return isfinite(e2) ? e2 : clbox_sample_err2(sum[3], sum[4], j0 + count);
}

/* The data passes a sample may carry (clbox/engine/adaptive.py _DATA, in its order): channels each. */
#define CLBOX_DATA_PASSES 7
__constant int clbox_data_channels[CLBOX_DATA_PASSES] = {1, 3, 1, 4, 1, 3, 3};  /* Z N steps trap distance P albedo */

/* Where data passes are asked for (`passes`, a bit per CLBOX_DATA_PASSES): each listed pixel's nearest
 * sample of the round by ray distance (the first of them; the first sample if all missed) replaces the
 * pixel's kept passes if it is nearer than what the earlier rounds kept (any, in the first round: j0 0). */
__kernel void clbox_nested_nearest(__global const int *restrict pixels, const int p0, const int npix, const int j0,
                                   const int count, const int passes,
                                   __global const float *s_z, __global const float *s_n, __global const float *s_st,
                                   __global const float *s_tr, __global const float *s_d, __global const float *s_p,
                                   __global const float *s_al, __global float *d_z, __global float *d_n,
                                   __global float *d_st, __global float *d_tr, __global float *d_d,
                                   __global float *d_p, __global float *d_al) {
    const int i = get_global_id(0);
    if (i >= npix) return;
    const int o = pixels[p0 + i];
    float nearest = INFINITY;
    int first = 0;
    for (int q = 0; q < count; q++)
        if (s_d[i * count + q] < nearest) {
            nearest = s_d[i * count + q];
            first = q;
        }
    const int src = i * count + first;
    if (j0 > 0 && !(s_d[src] < d_d[o])) return;  /* what the earlier rounds kept is as near */
    __global const float *s[CLBOX_DATA_PASSES] = {s_z, s_n, s_st, s_tr, s_d, s_p, s_al};
    __global float *d[CLBOX_DATA_PASSES] = {d_z, d_n, d_st, d_tr, d_d, d_p, d_al};
    for (int p = 0; p < CLBOX_DATA_PASSES; p++) {
        if (!((passes >> p) & 1)) continue;
        const int ch = clbox_data_channels[p];
        for (int c = 0; c < ch; c++) d[p][ch * o + c] = s[p][ch * src + c];
    }
}

/* With one first sample (min_samples 1) a pixel has no spread of its own: the linear luminances of its 3x3
 * neighbourhood (edges repeated) stand for its sample's, their mean and variance carried through the
 * display (clbox_display_error2) give its squared error after the first round. CLBOX_W pixels a
 * work-item (the display runs in lanes). */
__kernel void clbox_nested_neighbour_spread(__global const real *restrict P, __global const clbox_acc_t *restrict acc,
                                            const int rw, const int rh, __global float *restrict err2) {
#pragma OPENCL FP_CONTRACT OFF
    const int o0 = get_global_id(0) * CLBOX_W, n = min(rw * rh - o0, CLBOX_W);
    if (n <= 0) return;
    float mean[CLBOX_W], var[CLBOX_W], e2[CLBOX_W];
    for (int k = 0; k < n; k++) {
        const int o = o0 + k, x = o % rw, y = o / rw;
        float s1 = 0, s2 = 0;
        for (int dy = -1; dy <= 1; dy++)
            for (int dx = -1; dx <= 1; dx++) {
                const float v = acc[CLBOX_SUMS * (clamp(y + dy, 0, rh - 1) * rw + clamp(x + dx, 0, rw - 1)) + 3];
                s1 += v;
                s2 += v * v;
            }
        mean[k] = s1 / 9.0f;
        var[k] = fmax(s2 - s1 * s1 / 9.0f, 0.0f) / 8.0f;
    }
    clbox_display_error2(mean, var, n, (int)P[CLBOX_SL_TONE], P[CLBOX_SL_EXPOSURE], P[CLBOX_SL_BRIGHTNESS],
                         P[CLBOX_SL_CONTRAST], P[CLBOX_SL_GAMMA], e2);
    for (int k = 0; k < n; k++) err2[o0 + k] = e2[k];
}

/* The stop rule (clbox/engine/adaptive.py's docstring) for each listed pixel after a round that brought
 * it to `total` samples: its squared error, at least its neighbours' share carried to `total` (spread2
 * times carry2; in the first round spread2 is set to share2 times the largest first-round squared error
 * in its 3x3 neighbourhood), weighed by what a sample of it buys per unit of time; it goes on (keep[i]) if
 * err2 * weight > noise2 * cost, its samples' mean cost in march steps (their steps, cost_hit for each
 * hit's shading, and cost_step), more is set (total < max_samples) and it is inside the region (ix0,
 * iy0, iw, ih of the apron's rw x rh). */
__kernel void clbox_nested_decide(__global const int *restrict pixels, const int npix, const int total,
                                  const int first, const int rw, const int rh, const int ix0, const int iy0,
                                  const int iw, const int ih, const float share2, const float carry2,
                                  const float weight, const float noise2, const float cost_hit,
                                  const float cost_step, const int more,
                                  __global const clbox_acc_t *restrict acc, __global const float *restrict err2,
                                  __global float *restrict spread2, __global int *restrict keep,
                                  __global int *restrict taken) {
#pragma OPENCL FP_CONTRACT OFF
    const int i = get_global_id(0);
    if (i >= npix) return;
    const int o = pixels[i], x = o % rw, y = o / rw;
    if (first) {
        float m = 0;
        for (int dy = -1; dy <= 1; dy++)
            for (int dx = -1; dx <= 1; dx++)
                m = fmax(m, err2[clamp(y + dy, 0, rh - 1) * rw + clamp(x + dx, 0, rw - 1)]);
        spread2[o] = share2 * m;
    }
    const float e2 = fmax(err2[o], spread2[o] * carry2);
    const float cost = (acc[CLBOX_SUMS * o + 9] + cost_hit * acc[CLBOX_SUMS * o + 8]) / (float)total + cost_step;
    const int inside = x >= ix0 && x < ix0 + iw && y >= iy0 && y < iy0 + ih;
    keep[i] = more && inside && e2 * weight > noise2 * cost;
    taken[o] = total;
}

/* The next round's list: the listed pixels that go on, in their order (one work-item: a scan of at most
 * a frame's pixels is a fraction of a millisecond), and how many there are. */
__kernel void clbox_nested_compact(__global const int *restrict pixels, const int npix,
                                   __global const int *restrict keep, __global int *restrict next,
                                   __global int *restrict count) {
    if (get_global_id(0) != 0) return;
    int m = 0;
    for (int i = 0; i < npix; i++)
        if (keep[i]) next[m++] = pixels[i];
    count[0] = m;
}

/* The display colour of each pixel of the region (ix0, iy0, iw, ih inside the apron's rows of rw): the
 * mean of its samples' pre-tone-map colours, then the display transform as the render kernels apply it
 * (clbox_display), CLBOX_W pixels a work-item. */
__kernel void clbox_nested_display(__global const real *restrict P, __global const clbox_acc_t *restrict acc,
                                   __global const int *restrict taken, const int rw, const int ix0,
                                   const int iy0, const int iw, const int ih, __global float *restrict out) {
    const int i0 = get_global_id(0) * CLBOX_W, n = iw * ih;
    if (i0 >= n) return;
    real a_x[CLBOX_W], a_y[CLBOX_W], a_z[CLBOX_W];
    for (int k = 0; k < CLBOX_W; k++) {
        const int i = min(i0 + k, n - 1), o = (i / iw + iy0) * rw + i % iw + ix0;
        const float per = (float)max(taken[o], 1);
        a_x[k] = acc[CLBOX_SUMS * o] / per;
        a_y[k] = acc[CLBOX_SUMS * o + 1] / per;
        a_z[k] = acc[CLBOX_SUMS * o + 2] / per;
    }
    lane_t x, y, z;
    L_LOAD(x, a_x);
    L_LOAD(y, a_y);
    L_LOAD(z, a_z);
    const col_t c = clbox_display(c_make(x, y, z), (int)P[CLBOX_SL_TONE], P[CLBOX_SL_EXPOSURE],
                                  P[CLBOX_SL_BRIGHTNESS], P[CLBOX_SL_SATURATION], P[CLBOX_SL_CONTRAST],
                                  P[CLBOX_SL_GAMMA]);
    for (int k = 0; k < CLBOX_W && i0 + k < n; k++) {
        out[3 * (i0 + k)] = (float)L_LANE(c.x, k);
        out[3 * (i0 + k) + 1] = (float)L_LANE(c.y, k);
        out[3 * (i0 + k) + 2] = (float)L_LANE(c.z, k);
    }
}

#endif
