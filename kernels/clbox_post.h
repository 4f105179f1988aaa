/* Display post-processing of the reference's BufferShader (math note section 8, "Post"), lane-wise:
 * tone map with exposure, then contrast/saturation/brightness, clamp to [0, 1], then ^(1/gamma).
 * Tone: 0 linear, 1 Reinhard, 2 filmic (the Hejl/Burgess-Dawson curve Fragmentarium calls filmic),
 * 3 exponential. */
#ifndef CLBOX_POST_H
#define CLBOX_POST_H
#include "clbox_common.h"

/* An RGB colour per lane. */
typedef struct { lane_t x, y, z; } col_t;

CLBOX_FN col_t c_make(lane_t x, lane_t y, lane_t z) { col_t c; c.x = x; c.y = y; c.z = z; return c; }
CLBOX_FN col_t c_splat3(real3 v) { return c_make(L(v.x), L(v.y), L(v.z)); }
CLBOX_FN col_t c_sel(mask_t m, col_t a, col_t b) {
    return c_make(L_SEL(m, a.x, b.x), L_SEL(m, a.y, b.y), L_SEL(m, a.z, b.z));
}
CLBOX_FN col_t c_mix(col_t a, col_t b, lane_t t) {
    return c_make(L_MIX(a.x, b.x, t), L_MIX(a.y, b.y, t), L_MIX(a.z, b.z, t));
}
CLBOX_FN col_t c_clamp01(col_t c) {
    return c_make(L_CLAMP(c.x, L(0), L(1)), L_CLAMP(c.y, L(0), L(1)), L_CLAMP(c.z, L(0), L(1)));
}
CLBOX_FN col_t c_pow(col_t c, real e) { return c_make(L_POW(c.x, L(e)), L_POW(c.y, L(e)), L_POW(c.z, L(e))); }

CLBOX_FN col_t clbox_csb(col_t b, real brightness, real saturation, real contrast) {
    b = c_make(b.x * brightness, b.y * brightness, b.z * brightness);
    lane_t lum = b.x * (real)0.2125 + b.y * (real)0.7154 + b.z * (real)0.0721;
    col_t s = c_mix(c_make(lum, lum, lum), b, L(saturation));
    return c_mix(c_make(L(0.5), L(0.5), L(0.5)), s, L(contrast));
}

CLBOX_FN lane_t clbox_tone1(lane_t c, int tone, real exposure) {
    c = c * exposure;
    if (tone == 1) {
        c = c / ((real)1 + c);
    } else if (tone == 2) {
        lane_t x = L_MAX(L(0), c - (real)0.004);
        c = (x * ((real)6.2 * x + (real)0.5)) / (x * ((real)6.2 * x + (real)1.7) + (real)0.06);
    } else if (tone == 3) {
        c = (real)1 - L_EXP(-c);
    }
    return c;
}

CLBOX_FN col_t clbox_display(col_t c, int tone, real exposure, real brightness, real saturation,
                             real contrast, real gamma) {
    c = c_make(clbox_tone1(c.x, tone, exposure), clbox_tone1(c.y, tone, exposure), clbox_tone1(c.z, tone, exposure));
    c = c_clamp01(clbox_csb(c, brightness, saturation, contrast));
    return c_pow(c, (real)1 / gamma);
}

/* The linear (Rec. 709) luminance of a colour: what adaptive sampling's stop rule averages per sample. */
CLBOX_FN lane_t clbox_lum(col_t c) { return (real)0.2126 * c.x + (real)0.7152 * c.y + (real)0.0722 * c.z; }

/* The display value of a grey of linear luminance y: the transform above on one channel instead of three
 * (saturation leaves a grey alone), one pow instead of three. The stop rule carries a pixel's error of
 * its linear mean through it (clbox_rounds.h, clbox_display_error2). */
CLBOX_FN lane_t clbox_display_grey(lane_t y, int tone, real exposure, real brightness, real contrast, real gamma) {
    const lane_t t = clbox_tone1(y, tone, exposure) * brightness;
    return L_POW(L_CLAMP(L_MIX(L(0.5), t, L(contrast)), L(0), L(1)), L((real)1 / gamma));
}
#endif
