/* Display post-processing of the reference's BufferShader (math note section 8, "Post"):
 * tone map with exposure, then contrast/saturation/brightness, clamp to [0, 1], then ^(1/gamma).
 * Tone: 0 linear, 1 Reinhard, 2 filmic (the Hejl/Burgess-Dawson curve Fragmentarium calls filmic),
 * 3 exponential. */
#ifndef CLBOX_POST_H
#define CLBOX_POST_H
#include "clbox_common.h"

static inline real3 clbox_csb(real3 c, real brightness, real saturation, real contrast) {
    real3 b = c * brightness;
    real lum = dot(b, (real3)((real)0.2125, (real)0.7154, (real)0.0721));
    real3 s = mix((real3)(lum), b, saturation);
    return mix((real3)((real)0.5), s, contrast);
}

static inline real3 clbox_tone(real3 c, int tone, real exposure) {
    c *= exposure;
    if (tone == 1) {
        c = c / ((real)1 + c);
    } else if (tone == 2) {
        real3 x = fmax((real3)(0), c - (real)0.004);
        c = (x * ((real)6.2 * x + (real)0.5)) / (x * ((real)6.2 * x + (real)1.7) + (real)0.06);
    } else if (tone == 3) {
        c = (real)1 - exp(-c);
    }
    return c;
}

static inline real3 clbox_display(real3 c, int tone, real exposure, real brightness, real saturation,
                                  real contrast, real gamma) {
    c = clbox_csb(clbox_tone(c, tone, exposure), brightness, saturation, contrast);
    c = clamp(c, (real)0, (real)1);
    return pow(c, (real3)((real)1 / gamma));
}
#endif
