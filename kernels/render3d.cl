/* 3D render, and the 3D slice of 4D (the DE iterates in CLBOX_DIM = 4 on the lifted point): the
 * reference DE-Raytracer (math note section 8). One work-item per pixel of a tile; aa x aa stratified
 * sub-samples at (k + 0.5)/aa (no dither: the same scene gives the same image), their pre-tone-map
 * colours averaged in a fixed order, then tone map, CSB and 1/gamma: RGBA is the DISPLAY colour.
 * The other passes come from the sub-sample with the nearest hit (the first sub-sample if all miss):
 * Z = ray distance (+inf on a miss), N = world normal (0 on a miss), steps = march steps,
 * trap = (min|x|, min|y|, min|z|, min|P|) used for the colour (0 on a miss). */
#include "mandelbox.h"
#include "clbox_post.h"

#define CLBOX_TRAP_START ((real4)((real)1e4))

static inline real clbox_de3(real3 p, const clbox_frac_t *F, __global const real *restrict P, real4 *trap) {
    int it;
    return clbox_de(clbox_lift(p, F), F, P, trap, &it);
}

static inline real3 clbox_cycle(real3 phase, real s, real cycles) {
    return (real)0.5 + (real)0.5 * cos(s * cycles + phase);
}

typedef struct {
    real3 colour;   /* before tone mapping */
    real z;
    real3 n;
    real steps;
    real4 trap;
} clbox_sample3d_t;

static void clbox_trace(real3 from, real3 dir, real2 coord, const clbox_frac_t *F,
                        __global const real *restrict P, clbox_sample3d_t *out) {
    const int max_steps = (int)P[CLBOX_SL_MAX_STEPS];
    const real detail = P[CLBOX_SL_DETAIL];
    const real fudge = P[CLBOX_SL_FUDGE];
    const real max_dist = P[CLBOX_SL_MAX_DIST];
    real4 trap = CLBOX_TRAP_START;
    real dist = 0, total = 0, eps = 0;
    int steps;
    bool hit = false;
    for (steps = 0; steps < max_steps; steps++) {
        trap = CLBOX_TRAP_START;
        real3 p = from + total * dir;
        dist = clbox_de3(p, F, P, &trap) * fudge;
        total += dist;
        eps = total * detail;
        if (dist < eps) {
            total -= eps - dist;
            hit = true;
            break;
        }
        if (total > max_dist) break;
    }
    /* background: BackgroundColor darkened radially by GradientBackground */
    real3 back = clbox_load3(P, CLBOX_SL_BACKGROUND);
    const real grad = P[CLBOX_SL_GRADIENT];
    if (grad > 0) back = mix(back, (real3)(0), length(coord) * grad);
    out->steps = (real)steps;
    if (!hit) {
        out->colour = back;
        out->z = INFINITY;
        out->n = (real3)(0);
        out->trap = (real4)(0);
        return;
    }
    const real3 hitp = from + total * dir;
    /* normal: central differences at hit - eps*dir, h = max(eps/2, 1e-7); the trap keeps its min */
    const real h = fmax(eps * (real)0.5, (real)1e-7);
    const real3 np = hitp - eps * dir;
    real3 n = (real3)(clbox_de3(np + (real3)(h, 0, 0), F, P, &trap) - clbox_de3(np - (real3)(h, 0, 0), F, P, &trap),
                      clbox_de3(np + (real3)(0, h, 0), F, P, &trap) - clbox_de3(np - (real3)(0, h, 0), F, P, &trap),
                      clbox_de3(np + (real3)(0, 0, h), F, P, &trap) - clbox_de3(np - (real3)(0, 0, h), F, P, &trap));
    real nl = length(n);
    n = nl > 0 ? n / nl : -dir;
    /* orbit-trap colour */
    real4 t = (real4)(trap.xyz, sqrt(trap.w));
    const real4 X = clbox_load4(P, CLBOX_SL_TRAP_X), Y = clbox_load4(P, CLBOX_SL_TRAP_Y);
    const real4 Z = clbox_load4(P, CLBOX_SL_TRAP_Z), R = clbox_load4(P, CLBOX_SL_TRAP_R);
    real3 orbit;
    if (P[CLBOX_SL_CYCLE] != (real)0) {
        const real cy = P[CLBOX_SL_CYCLES];
        orbit = clbox_cycle(X.xyz, t.x, cy) * X.w * t.x + clbox_cycle(Y.xyz, t.y, cy) * Y.w * t.y
              + clbox_cycle(Z.xyz, t.z, cy) * Z.w * t.z + clbox_cycle(R.xyz, t.w, cy) * R.w * t.w;
    } else {
        orbit = X.xyz * X.w * t.x + Y.xyz * Y.w * t.y + Z.xyz * Z.w * t.z + R.xyz * R.w * t.w;
    }
    real3 colour = mix(clbox_load3(P, CLBOX_SL_BASE_COLOR), (real)3 * orbit, P[CLBOX_SL_ORBIT_STRENGTH]);
    colour = pow(clamp(colour, (real)0, (real)1), (real3)(P[CLBOX_SL_GAMMA]));
    /* 5-tap ambient occlusion along the normal */
    const real ao_w = P[CLBOX_SL_AO];
    if (ao_w > 0) {
        real4 scratch = CLBOX_TRAP_START;
        const real ao_eps = P[CLBOX_SL_AO_DETAIL];
        const real de0 = clbox_de3(hitp, F, P, &scratch);
        real ao = 0, wsum = 0, w = 1;
        for (int i = 1; i < 6; i++) {
            real d = (real)(i * i) * ao_eps;
            real D = (clbox_de3(hitp + n * d, F, P, &scratch) - de0) / d;
            w *= (real)0.6;
            ao += w * clamp((real)1 - D, (real)0, (real)1);
            wsum += w;
        }
        ao = clamp(ao_w * ao / wsum, (real)0, (real)1);
        colour = mix(colour, clbox_load3(P, CLBOX_SL_AO_COLOR), ao);
    }
    /* lighting: spot light (diffuse + specular) and camera headlight */
    const real3 L = clbox_load3(P, CLBOX_SL_SPOT_L);
    const real4 spot = clbox_load4(P, CLBOX_SL_SPOT_LIGHT), cam = clbox_load4(P, CLBOX_SL_CAM_LIGHT);
    const real e = P[CLBOX_SL_SPEC_EXP];
    real ndl = fmax((real)0, dot(n, L));
    real3 hv = normalize(L - dir);
    real diffuse = ndl * spot.w;
    real ambient = fmax(P[CLBOX_SL_CAM_LIGHT_MIN], dot(-n, dir)) * cam.w;
    real hdn = fmax((real)0, dot(n, hv));
    real spec = ((e + (real)2) / (real)8) * pow(hdn, e) * (e + ((real)1 - e) * pow((real)1 - hdn, (real)5))
              * ndl * P[CLBOX_SL_SPECULAR];
    spec = fmin(P[CLBOX_SL_SPEC_MAX], spec);
    const real shadows = P[CLBOX_SL_SHADOWS];
    if (shadows > 0) {
        /* Quilez soft shadow towards the spot light, from just off the surface */
        const real soft = P[CLBOX_SL_SHADOW_SOFT];
        real4 scratch = CLBOX_TRAP_START;
        real s = 1, st = 2 * eps, strength = -1;
        const real3 sp = hitp + n * eps;
        for (int k = 0; k < max_steps && st < max_dist; k++) {
            real d = clbox_de3(sp + st * L, F, P, &scratch);
            if (d < eps) { strength = 1; break; }
            s = fmin(s, soft * sqrt(d / st));
            st += d * fudge;
        }
        if (strength < 0) strength = (real)1 - clamp(s, (real)0, (real)1);
        ambient = mix(ambient, (real)0, shadows * strength);
        diffuse = mix(diffuse, (real)0, shadows * strength);
        if (strength > 0) spec = 0;
    }
    colour = (spot.xyz * (diffuse + spec) + cam.xyz * ambient) * colour;
    /* exp^2 fog to the background */
    const real fog = P[CLBOX_SL_FOG];
    colour = mix(colour, back, (real)1 - exp(-(fog * fog) * (fog * fog) * total * total));
    out->colour = colour;
    out->z = total;
    out->n = n;
    out->trap = t;
}

__kernel void clbox_render3d(__global const real *restrict P, const int x0, const int y0, const int tw,
                             const int th, const int W, const int H, const int passmask,
                             __global float *restrict rgba, __global float *restrict zbuf,
                             __global float *restrict nbuf, __global float *restrict stepbuf,
                             __global float *restrict trapbuf) {
    const int gx = get_global_id(0), gy = get_global_id(1);
    if (gx >= tw || gy >= th) return;
    const int px = x0 + gx, py = y0 + gy;
    clbox_frac_t F;
    clbox_load_frac(&F, P);
    const int n = (int)P[CLBOX_SL_AA];
    const real3 eye = clbox_load3(P, CLBOX_SL_EYE);
    const real3 fwd = clbox_load3(P, CLBOX_SL_DIR);
    const real3 right = clbox_load3(P, CLBOX_SL_RIGHT);
    const real3 up = clbox_load3(P, CLBOX_SL_UP);
    const real fov = P[CLBOX_SL_FOV];
    const real aspect = (real)W / (real)H;
    real3 acc = (real3)(0);
    clbox_sample3d_t best, s;
    best.z = -1;
    for (int sy = 0; sy < n; sy++) {
        for (int sx = 0; sx < n; sx++) {
            real fx = ((real)px + ((real)sx + (real)0.5) / (real)n) / (real)W;
            real fy = ((real)py + ((real)sy + (real)0.5) / (real)n) / (real)H;
            /* screen coordinates in [-1, 1] (x times the aspect ratio), times FOV = tan(fov/2) */
            real2 coord = (real2)(((real)2 * fx - (real)1) * aspect, (real)1 - (real)2 * fy) * fov;
            real3 dir = normalize(fwd + coord.x * right + coord.y * up);
            clbox_trace(eye, dir, coord, &F, P, &s);
            acc += s.colour;
            if (best.z < 0 || s.z < best.z) best = s;
        }
    }
    const int o = gy * tw + gx;
    if (passmask & 1) {
        real3 c = acc / (real)(n * n);
        c = clbox_display(c, (int)P[CLBOX_SL_TONE], P[CLBOX_SL_EXPOSURE], P[CLBOX_SL_BRIGHTNESS],
                          P[CLBOX_SL_SATURATION], P[CLBOX_SL_CONTRAST], P[CLBOX_SL_GAMMA]);
        rgba[4 * o] = (float)c.x;
        rgba[4 * o + 1] = (float)c.y;
        rgba[4 * o + 2] = (float)c.z;
        rgba[4 * o + 3] = 1.0f;
    }
    if (passmask & 2) zbuf[o] = (float)best.z;
    if (passmask & 4) {
        nbuf[3 * o] = (float)best.n.x;
        nbuf[3 * o + 1] = (float)best.n.y;
        nbuf[3 * o + 2] = (float)best.n.z;
    }
    if (passmask & 8) stepbuf[o] = (float)best.steps;
    if (passmask & 16) {
        trapbuf[4 * o] = (float)best.trap.x;
        trapbuf[4 * o + 1] = (float)best.trap.y;
        trapbuf[4 * o + 2] = (float)best.trap.z;
        trapbuf[4 * o + 3] = (float)best.trap.w;
    }
}

/* Debug/test entry: the raw DE (no fudge), escape iteration and trap at N points of the 3D view space
 * (lifted through the slice in 4D). out: N x 6 reals = (de, iterations, trap.x, trap.y, trap.z, trap.w). */
__kernel void clbox_de_points(__global const real *restrict pts, __global real *restrict out,
                              __global const real *restrict P, const int count) {
    const int i = get_global_id(0);
    if (i >= count) return;
    clbox_frac_t F;
    clbox_load_frac(&F, P);
    real3 p = (real3)(pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]);
    real4 trap = CLBOX_TRAP_START;
    int it;
    real de = clbox_de(clbox_lift(p, &F), &F, P, &trap, &it);
    out[6 * i] = de;
    out[6 * i + 1] = (real)it;
    out[6 * i + 2] = trap.x;
    out[6 * i + 3] = trap.y;
    out[6 * i + 4] = trap.z;
    out[6 * i + 5] = trap.w;
}
