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

/* The DE at a point of the 3D view (lifted through the slice in 4D): the one call site of the fold loop. */
__attribute__((noinline)) static lane_t clbox_de3(lane_t x, lane_t y, lane_t z, mask_t live, const clbox_frac_t *F,
                        __global const real *restrict P, clbox_trap_t *trap, clbox_work_t *work) {
    lane_t it;
    return clbox_de(clbox_lift(x, y, z, F), live, F, P, trap, &it, work);
}

CLBOX_FN lane_t clbox_cycle(real phase, lane_t s, real cycles) {
    return (real)0.5 + (real)0.5 * L_COS(s * cycles + phase);
}

CLBOX_FN clbox_trap_t clbox_trap_sel(mask_t m, clbox_trap_t a, clbox_trap_t b) {
    clbox_trap_t t;
    t.x = L_SEL(m, a.x, b.x);
    t.y = L_SEL(m, a.y, b.y);
    t.z = L_SEL(m, a.z, b.z);
    t.w = L_SEL(m, a.w, b.w);
    return t;
}

typedef struct {
    col_t colour;   /* before tone mapping */
    col_t albedo;   /* the orbit-trap colour before lighting (0 on a miss) */
    lane_t z;       /* ray distance from the ray's origin (+inf on a miss) */
    lane_t depth;   /* camera-space depth (the view axis; fisheye/equirect: distance from the eye) */
    lane_t hx, hy, hz;  /* world position of the hit (0 on a miss) */
    lane_t nx, ny, nz;
    lane_t steps;
    clbox_trap_t trap;
} clbox_sample3d_t;

typedef struct {
    lane_t x, y, z;
} clbox_lanes3_t;

/* The part [*t0, *t1] of the ray from + t (dx, dy, dz), 0 <= t <= *t1 on entry, that lies inside the
 * scene's bound (clbox/engine/bound.py): the cube |P|_inf <= bx and the ball |P| <= br of the fractal's
 * space (the ray lifted through the slice in 4D; a bound of 0 is none). *t0 > *t1 where the ray misses
 * it. The host proves that no point outside the bound can be a hit, and pads the bound against the
 * rounding of this intersection, so the march may start at *t0 and stop at *t1. A ray that starts
 * inside gets *t0 = 0 exactly (the march it had before the bound). */
CLBOX_FN void clbox_bound_span(clbox_lanes3_t from, lane_t dx, lane_t dy, lane_t dz, const clbox_frac_t *F,
                               real bx, real br, lane_t *t0, lane_t *t1) {
    const vec_t a = clbox_lift(from.x, from.y, from.z, F);
#if CLBOX_DIM == 4
    const real *s = F->sl;  /* the slice map's linear part carries the direction */
    const vec_t b = v_make(dx * s[0] + dy * s[4] + dz * s[8], dx * s[1] + dy * s[5] + dz * s[9],
                           dx * s[2] + dy * s[6] + dz * s[10], dx * s[3] + dy * s[7] + dz * s[11]);
#else
    const vec_t b = v_make(dx, dy, dz);
#endif
    lane_t lo = L(0), hi = *t1;
    if (bx > (real)0) {
        /* slabs |a_c + t b_c| <= bx; a direction parallel to one keeps all or none of the ray */
#define SLAB_(c)                                                                                    \
        {                                                                                           \
            const lane_t inv = (real)1 / b.c;                                                       \
            const lane_t ta = (-bx - a.c) * inv, tb = (bx - a.c) * inv;                             \
            const mask_t par = b.c == (real)0;                                                      \
            lo = L_SEL(par, L_SEL(L_ABS(a.c) > bx, L(INFINITY), lo), L_MAX(lo, L_MIN(ta, tb)));     \
            hi = L_SEL(par, hi, L_MIN(hi, L_MAX(ta, tb)));                                          \
        }
        SLAB_(x) SLAB_(y) SLAB_(z)
#if CLBOX_DIM == 4
        SLAB_(w)
#endif
#undef SLAB_
    }
    if (br > (real)0) {
        /* |a + t b|^2 = br^2 */
        const lane_t bb = v_dot(b, b), ab = v_dot(a, b), c = v_dot(a, a) - br * br;
        const lane_t disc = ab * ab - bb * c;
        const lane_t sq = L_SQRT(L_MAX(disc, L(0)));
        lo = L_SEL(disc < (real)0, L(INFINITY), L_MAX(lo, (-ab - sq) / bb));
        hi = L_MIN(hi, (-ab + sq) / bb);
    }
    *t0 = lo;
    *t1 = hi;
}

/* What a ray's march leaves for its shading, per lane: the distance reached, the surface threshold
 * there, the steps counted for glow, whether it hit, and the orbit trap of its last DE. */
typedef struct {
    lane_t total, eps, steps;
    mask_t hit;
    clbox_trap_t trap;
} clbox_march_t;

/* The march state of one ray per lane (clbox_march_begin, clbox_march_step): what clbox_march_t keeps,
 * the end of the ray's span, its DE steps so far and whether it still marches. */
typedef struct {
    clbox_march_t m;
    lane_t t_end, n;
    mask_t act;
} clbox_ray_t;

/* The start of the march of the rays from `from` along (dx, dy, dz) of the lanes in `valid`: the part of
 * each ray inside the scene's bound only (clbox_bound_span), at most to max_distance, from `start` on
 * (0, or where its tile's cone showed the ray free of the set). */
static void clbox_march_begin(clbox_lanes3_t from, lane_t dx, lane_t dy, lane_t dz, mask_t valid, lane_t start,
                              const clbox_frac_t *F, __global const real *restrict P, clbox_ray_t *r) {
    r->m.trap = clbox_trap_start();
    r->m.total = r->m.eps = r->m.steps = r->n = L(0);
    r->t_end = L(P[CLBOX_SL_MAX_DIST]);
    r->m.hit = MASK_FALSE;
    mask_t act = valid;
    const real bx = P[CLBOX_SL_BOUND_X], br = P[CLBOX_SL_BOUND_R];
    if (bx > (real)0 || br > (real)0) {
        lane_t t0;
        clbox_bound_span(from, dx, dy, dz, F, bx, br, &t0, &r->t_end);
        act = act & (t0 <= r->t_end);
        r->m.total = L_SEL(act, t0, r->m.total);
    }
    /* the packet cone's reach (clbox_cone_start): every ray is free of the set up to it */
    r->m.total = L_SEL(act, L_MAX(r->m.total, start), r->m.total);
    act = act & !(r->m.total > r->t_end);
    r->act = (int)P[CLBOX_SL_MAX_STEPS] > 0 ? act : MASK_FALSE;
}

/* One DE step of the marching lanes; a lane stops at a hit, past its span's end or after max_steps. */
CLBOX_FN void clbox_march_step(clbox_lanes3_t from, lane_t dx, lane_t dy, lane_t dz, const clbox_frac_t *F,
                               __global const real *restrict P, clbox_ray_t *r, clbox_work_t *work) {
    const real detail = P[CLBOX_SL_DETAIL];
    const real fudge = P[CLBOX_SL_FUDGE];
    const mask_t act = r->act;
    lane_t total = r->m.total;
    clbox_trap_t t = clbox_trap_start();
    lane_t d = clbox_de3(from.x + total * dx, from.y + total * dy, from.z + total * dz, act, F, P, &t, work) * fudge;
    lane_t nt = total + d;
    lane_t ne = nt * detail;
    mask_t h = act & (d < ne);
    r->m.total = L_SEL(act, L_SEL(h, nt - (ne - d), nt), total);
    r->m.eps = L_SEL(act, ne, r->m.eps);
    r->m.trap = clbox_trap_sel(act, t, r->m.trap);
    r->m.hit = r->m.hit | h;
#ifdef CLBOX_COUNT
    work->steps += L_SEL(act, L(1), L(0));
#endif
    const mask_t go = act & !h & !(nt > r->t_end);
    r->m.steps += L_SEL(go, L(1), L(0));
    r->n = L_SEL(act, r->n + (real)1, r->n);
    r->act = go & (r->n < (real)(int)P[CLBOX_SL_MAX_STEPS]);
}

/* One ray per lane marched to its end (clbox_march_begin, then steps until no lane marches). */
static void clbox_march(clbox_lanes3_t from, lane_t dx, lane_t dy, lane_t dz, mask_t valid, lane_t start,
                        const clbox_frac_t *F, __global const real *restrict P, clbox_march_t *out,
                        clbox_work_t *work) {
    clbox_ray_t r;
    clbox_march_begin(from, dx, dy, dz, valid, start, F, P, &r);
    while (L_ANY(r.act)) clbox_march_step(from, dx, dy, dz, F, P, &r, work);
    *out = r.m;
}

/* The colour and passes of the rays from `from` along (dx, dy, dz) once marched (*mr); (cx, cy) the
 * screen coordinate (background gradient). */
static void clbox_shade(clbox_lanes3_t from, lane_t dx, lane_t dy, lane_t dz, lane_t cx, lane_t cy,
                        const clbox_march_t *mr, const clbox_frac_t *F, __global const real *restrict P,
                        clbox_sample3d_t *out, clbox_work_t *work) {
    const int max_steps = (int)P[CLBOX_SL_MAX_STEPS];
    const real fudge = P[CLBOX_SL_FUDGE];
    const real max_dist = P[CLBOX_SL_MAX_DIST];
    const lane_t total = mr->total, eps = mr->eps, steps = mr->steps;
    const mask_t hit = mr->hit;
    clbox_trap_t trap = mr->trap;
    /* background: BackgroundColor darkened radially by GradientBackground */
    col_t back = c_splat3(clbox_load3(P, CLBOX_SL_BACKGROUND));
    const real grad = P[CLBOX_SL_GRADIENT];
    if (grad > 0) back = c_mix(back, c_make(L(0), L(0), L(0)), L_SQRT(cx * cx + cy * cy) * grad);
    out->steps = steps;
    out->colour = back;
    /* glow (the reference's, DE-Raytracer): rays that miss after many steps passed close to the set */
    const real4 glow = clbox_load4(P, CLBOX_SL_GLOW);
    if (glow.w > (real)0) {
        const lane_t g = glow.w * L_CLAMP(steps / P[CLBOX_SL_GLOW_MAX], L(0), L(1));
        out->colour = c_make(back.x + glow.x * g, back.y + glow.y * g, back.z + glow.z * g);
    }
    out->z = out->depth = L(INFINITY);
    out->hx = out->hy = out->hz = L(0);
    out->albedo = c_make(L(0), L(0), L(0));
    out->nx = out->ny = out->nz = L(0);
    out->trap.x = out->trap.y = out->trap.z = out->trap.w = L(0);
    if (!L_ANY(hit)) return;

    const lane_t hx = from.x + total * dx, hy = from.y + total * dy, hz = from.z + total * dz;
    /* normal at hit - eps*dir, h = max(eps/2, 1e-7); the trap keeps its min */
    const lane_t h = L_MAX(eps * (real)0.5, L(1e-7));
    const lane_t px = hx - eps * dx, py = hy - eps * dy, pz = hz - eps * dz;
    lane_t nx, ny, nz;
#ifdef CLBOX_NORMAL4
    /* tetrahedral: sum over k of k * DE(p + h k), k = (1,-1,-1), (-1,-1,1), (-1,1,-1), (1,1,1) */
    {
        const lane_t d0 = clbox_de3(px + h, py - h, pz - h, hit, F, P, &trap, work);
        const lane_t d1 = clbox_de3(px - h, py - h, pz + h, hit, F, P, &trap, work);
        const lane_t d2 = clbox_de3(px - h, py + h, pz - h, hit, F, P, &trap, work);
        const lane_t d3 = clbox_de3(px + h, py + h, pz + h, hit, F, P, &trap, work);
        nx = (d0 - d1) + (d3 - d2);
        ny = (d2 - d1) + (d3 - d0);
        nz = (d1 - d0) + (d3 - d2);
    }
#else
    /* central differences */
    nx = clbox_de3(px + h, py, pz, hit, F, P, &trap, work) - clbox_de3(px - h, py, pz, hit, F, P, &trap, work);
    ny = clbox_de3(px, py + h, pz, hit, F, P, &trap, work) - clbox_de3(px, py - h, pz, hit, F, P, &trap, work);
    nz = clbox_de3(px, py, pz + h, hit, F, P, &trap, work) - clbox_de3(px, py, pz - h, hit, F, P, &trap, work);
#endif
    {
        lane_t nl = L_SQRT(nx * nx + ny * ny + nz * nz);
        mask_t ok = nl > (real)0;
        nx = L_SEL(ok, nx / nl, -dx);
        ny = L_SEL(ok, ny / nl, -dy);
        nz = L_SEL(ok, nz / nl, -dz);
    }
    /* orbit-trap colour */
    clbox_trap_t t = trap;
    t.w = L_SQRT(t.w);
    const real4 X = clbox_load4(P, CLBOX_SL_TRAP_X), Y = clbox_load4(P, CLBOX_SL_TRAP_Y);
    const real4 Z = clbox_load4(P, CLBOX_SL_TRAP_Z), R = clbox_load4(P, CLBOX_SL_TRAP_R);
    col_t orbit;
    if (P[CLBOX_SL_CYCLE] != (real)0) {
        const real cy = P[CLBOX_SL_CYCLES];
#define ORBIT_(c) (clbox_cycle(X.c, t.x, cy) * X.w * t.x + clbox_cycle(Y.c, t.y, cy) * Y.w * t.y \
                 + clbox_cycle(Z.c, t.z, cy) * Z.w * t.z + clbox_cycle(R.c, t.w, cy) * R.w * t.w)
        orbit = c_make(ORBIT_(x), ORBIT_(y), ORBIT_(z));
#undef ORBIT_
    } else {
#define ORBIT_(c) (X.c * X.w * t.x + Y.c * Y.w * t.y + Z.c * Z.w * t.z + R.c * R.w * t.w)
        orbit = c_make(ORBIT_(x), ORBIT_(y), ORBIT_(z));
#undef ORBIT_
    }
    orbit = c_make((real)3 * orbit.x, (real)3 * orbit.y, (real)3 * orbit.z);
    col_t colour = c_mix(c_splat3(clbox_load3(P, CLBOX_SL_BASE_COLOR)), orbit, L(P[CLBOX_SL_ORBIT_STRENGTH]));
    colour = c_pow(c_clamp01(colour), P[CLBOX_SL_GAMMA]);
    out->albedo = c_sel(hit, colour, out->albedo);
    /* 5-tap ambient occlusion along the normal */
    const real ao_w = P[CLBOX_SL_AO];
    if (ao_w > 0) {
        clbox_trap_t scratch = clbox_trap_start();
        const real ao_eps = P[CLBOX_SL_AO_DETAIL];
        const lane_t de0 = clbox_de3(hx, hy, hz, hit, F, P, &scratch, work);
        lane_t ao = L(0);
        real wsum = 0, w = 1;
        for (int i = 1; i < 6; i++) {
            real d = (real)(i * i) * ao_eps;
            lane_t D = (clbox_de3(hx + nx * d, hy + ny * d, hz + nz * d, hit, F, P, &scratch, work) - de0) / d;
            w *= (real)0.6;
            ao += w * L_CLAMP((real)1 - D, L(0), L(1));
            wsum += w;
        }
        ao = L_CLAMP(ao_w * ao / wsum, L(0), L(1));
        colour = c_mix(colour, c_splat3(clbox_load3(P, CLBOX_SL_AO_COLOR)), ao);
    }
    /* lighting: spot light (diffuse + specular) and camera headlight */
    const real3 Ls = clbox_load3(P, CLBOX_SL_SPOT_L);
    const real4 spot = clbox_load4(P, CLBOX_SL_SPOT_LIGHT), cam = clbox_load4(P, CLBOX_SL_CAM_LIGHT);
    const real e = P[CLBOX_SL_SPEC_EXP];
    lane_t ndl = L_MAX(L(0), nx * Ls.x + ny * Ls.y + nz * Ls.z);
    lane_t hvx = Ls.x - dx, hvy = Ls.y - dy, hvz = Ls.z - dz;
    {
        lane_t hl = L_SQRT(hvx * hvx + hvy * hvy + hvz * hvz);
        hvx = hvx / hl;
        hvy = hvy / hl;
        hvz = hvz / hl;
    }
    lane_t diffuse = ndl * spot.w;
    lane_t ambient = L_MAX(L(P[CLBOX_SL_CAM_LIGHT_MIN]), (-nx) * dx + (-ny) * dy + (-nz) * dz) * cam.w;
    lane_t hdn = L_MAX(L(0), nx * hvx + ny * hvy + nz * hvz);
    lane_t spec = ((e + (real)2) / (real)8) * L_POW(hdn, L(e)) * (e + ((real)1 - e) * L_POW((real)1 - hdn, L(5)))
                * ndl * P[CLBOX_SL_SPECULAR];
    spec = L_MIN(L(P[CLBOX_SL_SPEC_MAX]), spec);
    const real shadows = P[CLBOX_SL_SHADOWS];
    if (shadows > 0) {
        /* Quilez soft shadow towards the spot light, from just off the surface */
        const real soft = P[CLBOX_SL_SHADOW_SOFT];
        clbox_trap_t scratch = clbox_trap_start();
        lane_t s = L(1), st = (real)2 * eps, strength = L(-1);
        const lane_t sx = hx + nx * eps, sy = hy + ny * eps, sz = hz + nz * eps;
        mask_t go = hit;
        for (int k = 0; k < max_steps; k++) {
            go = go & (st < max_dist);
            if (!L_ANY(go)) break;
            lane_t d = clbox_de3(sx + st * Ls.x, sy + st * Ls.y, sz + st * Ls.z, go, F, P, &scratch, work);
            mask_t blocked = go & (d < eps);
            strength = L_SEL(blocked, L(1), strength);
            go = go & !blocked;
            s = L_SEL(go, L_MIN(s, soft * L_SQRT(d / st)), s);
            st = L_SEL(go, st + d * fudge, st);
        }
        strength = L_SEL(strength < (real)0, (real)1 - L_CLAMP(s, L(0), L(1)), strength);
        ambient = L_MIX(ambient, L(0), shadows * strength);
        diffuse = L_MIX(diffuse, L(0), shadows * strength);
        spec = L_SEL(strength > (real)0, L(0), spec);
    }
    lane_t ds = diffuse + spec;
    colour = c_make((spot.x * ds + cam.x * ambient) * colour.x, (spot.y * ds + cam.y * ambient) * colour.y,
                    (spot.z * ds + cam.z * ambient) * colour.z);
    /* exp^2 fog to the background */
    const real fog = P[CLBOX_SL_FOG];
    colour = c_mix(colour, back, (real)1 - L_EXP(-((fog * fog) * (fog * fog)) * total * total));
    out->colour = c_sel(hit, colour, out->colour);
    out->z = L_SEL(hit, total, out->z);
    out->hx = L_SEL(hit, hx, L(0));
    out->hy = L_SEL(hit, hy, L(0));
    out->hz = L_SEL(hit, hz, L(0));
    out->nx = L_SEL(hit, nx, L(0));
    out->ny = L_SEL(hit, ny, L(0));
    out->nz = L_SEL(hit, nz, L(0));
    out->trap = clbox_trap_sel(hit, t, out->trap);
}

/* A hash of a pixel's image coordinates to [0, 1) (Wang-style integer mixing; 24 bits, exact in float):
 * the per-pixel rotation of the lens samples, so neighbouring pixels decorrelate and a tile, a region or
 * a farm task gives the pixel the same samples as the whole frame. */
CLBOX_FN real clbox_pixel_hash(uint x, uint y, uint salt) {
    uint h = x * 0x8da6b343u ^ y * 0xd8163841u ^ salt * 0xcb1ab31fu;
    h ^= h >> 16;
    h *= 0x7feb352du;
    h ^= h >> 15;
    h *= 0x846ca68bu;
    h ^= h >> 16;
    return (real)(h >> 8) * (real)(1.0 / 16777216.0);
}

/* The k-th point of a low-discrepancy sequence's dimension with step `a` (Roberts' R_d sequences:
 * a = 1/phi_d^i), computed once for all lanes: the same scalar code in every build, so no lane can get
 * it through a fused multiply-add that another build does not use. */
CLBOX_FN real clbox_rseq(int k, real a) {
    real u = (real)k * a;
    return u - floor(u);
}

/* The thin lens (math as pbrt's perspective camera): the lens point of a sample, a point of the disc of
 * radius `aperture` (Shirley-Chiu concentric mapping of the sample's lens point (uk, vk), rotated per
 * pixel by (ru, rv)), in the camera's right/up plane; the ray goes from there through the pinhole ray's point at
 * distance t (perspective: where it meets the plane at the focus distance along the view axis, so that
 * plane stays sharp; fisheye and equirect: the sphere of that radius). */
static void clbox_thin_lens(lane_t uk, lane_t vk, lane_t ru, lane_t rv, real aperture, int blades, real rot, lane_t t,
                            real3 eye, real3 right, real3 up, lane_t *dx, lane_t *dy, lane_t *dz,
                            clbox_lanes3_t *from) {
    lane_t u = ru + uk, v = rv + vk;
    u = u - L_FLOOR(u);
    v = v - L_FLOOR(v);
    lane_t lu, lv;
    if (blades >= 3) {
        /* a regular polygon of `blades` sides (circumradius `aperture`, a vertex at `rot`): u picks one
         * of its triangles (centre, vertex k, vertex k+1), (sqrt(u'), v) a point uniform in its area */
        const lane_t sk = u * (real)blades, k = L_FLOOR(sk), a = L_SQRT(sk - k);
        const real step = (real)2 * (real)M_PI / (real)blades;
        const lane_t a0 = rot + k * step, a1 = a0 + step;
        lu = aperture * a * (((real)1 - v) * L_COS(a0) + v * L_COS(a1));
        lv = aperture * a * (((real)1 - v) * L_SIN(a0) + v * L_SIN(a1));
    } else {
        /* the disc: Shirley-Chiu's concentric map of the square [-1, 1]^2 */
        u = (real)2 * u - (real)1;
        v = (real)2 * v - (real)1;
        const mask_t wide = L_ABS(u) > L_ABS(v);
        lane_t r = L_SEL(wide, u, v);
        lane_t phi = L_SEL(wide, (real)M_PI_4 * (v / u), (real)M_PI_2 - (real)M_PI_4 * (u / v));
        phi = L_SEL(r == (real)0, L(0), phi);
        lu = aperture * r * L_COS(phi);
        lv = aperture * r * L_SIN(phi);
    }
    from->x = eye.x + lu * right.x + lv * up.x;
    from->y = eye.y + lu * right.y + lv * up.y;
    from->z = eye.z + lu * right.z + lv * up.z;
    lane_t ex = eye.x + t * *dx - from->x, ey = eye.y + t * *dy - from->y, ez = eye.z + t * *dz - from->z;
    const lane_t el = L_SQRT(ex * ex + ey * ey + ez * ez);
    *dx = ex / el;
    *dy = ey / el;
    *dz = ez / el;
}

/* The passes other than the colour come from the sample with the nearest hit (the first if all miss):
 * clbox_no_sample starts the choice (every field set, as a select still reads it), clbox_keep_nearest
 * takes a sample, clbox_store_passes writes lane k's choice to pixel o of the tile's pass buffers. */
CLBOX_FN void clbox_no_sample(clbox_sample3d_t *best) {
    best->z = L(-1);
    best->depth = best->hx = best->hy = best->hz = L(0);
    best->albedo = c_make(L(0), L(0), L(0));
    best->nx = best->ny = best->nz = best->steps = L(0);
    best->trap.x = best->trap.y = best->trap.z = best->trap.w = L(0);
}

CLBOX_FN void clbox_keep_nearest(clbox_sample3d_t *best, const clbox_sample3d_t *s) {
    const mask_t better = (best->z < (real)0) | (s->z < best->z);
    best->z = L_SEL(better, s->z, best->z);
    best->depth = L_SEL(better, s->depth, best->depth);
    best->hx = L_SEL(better, s->hx, best->hx);
    best->hy = L_SEL(better, s->hy, best->hy);
    best->hz = L_SEL(better, s->hz, best->hz);
    best->albedo = c_sel(better, s->albedo, best->albedo);
    best->nx = L_SEL(better, s->nx, best->nx);
    best->ny = L_SEL(better, s->ny, best->ny);
    best->nz = L_SEL(better, s->nz, best->nz);
    best->steps = L_SEL(better, s->steps, best->steps);
    best->trap = clbox_trap_sel(better, s->trap, best->trap);
}

CLBOX_FN void clbox_store_passes(const clbox_sample3d_t *best, int k, int o, int passmask,
                                 __global float *restrict zbuf, __global float *restrict nbuf,
                                 __global float *restrict stepbuf, __global float *restrict trapbuf,
                                 __global float *restrict distbuf, __global float *restrict pbuf,
                                 __global float *restrict albedobuf) {
    if (passmask & 2) zbuf[o] = (float)L_LANE(best->depth, k);
    if (passmask & 128) distbuf[o] = (float)L_LANE(best->z, k);
    if (passmask & 256) {
        pbuf[3 * o] = (float)L_LANE(best->hx, k);
        pbuf[3 * o + 1] = (float)L_LANE(best->hy, k);
        pbuf[3 * o + 2] = (float)L_LANE(best->hz, k);
    }
    if (passmask & 512) {
        albedobuf[3 * o] = (float)L_LANE(best->albedo.x, k);
        albedobuf[3 * o + 1] = (float)L_LANE(best->albedo.y, k);
        albedobuf[3 * o + 2] = (float)L_LANE(best->albedo.z, k);
    }
    if (passmask & 4) {
        nbuf[3 * o] = (float)L_LANE(best->nx, k);
        nbuf[3 * o + 1] = (float)L_LANE(best->ny, k);
        nbuf[3 * o + 2] = (float)L_LANE(best->nz, k);
    }
    if (passmask & 8) stepbuf[o] = (float)L_LANE(best->steps, k);
    if (passmask & 16) {
        trapbuf[4 * o] = (float)L_LANE(best->trap.x, k);
        trapbuf[4 * o + 1] = (float)L_LANE(best->trap.y, k);
        trapbuf[4 * o + 2] = (float)L_LANE(best->trap.z, k);
        trapbuf[4 * o + 3] = (float)L_LANE(best->trap.w, k);
    }
}

/* The camera of one time stratum (its parameter set). Stereo renders one eye per launch (a packed frame
 * eye by eye, each at its own size and pixel coordinates): a perspective eye's `eye` is its own position
 * and `shift` its sensor shift, an omni-directional eye's `ods` its signed half separation (0: mono). */
typedef struct {
    real3 eye, fwd, right, up;
    real fov, aperture, focus, half_angle, blade_rot, shift, ods;
    int projection, blades;
} clbox_cam_t;

CLBOX_FN void clbox_load_cam(clbox_cam_t *c, __global const real *restrict P) {
    c->eye = clbox_load3(P, CLBOX_SL_EYE);
    c->fwd = clbox_load3(P, CLBOX_SL_DIR);
    c->right = clbox_load3(P, CLBOX_SL_RIGHT);
    c->up = clbox_load3(P, CLBOX_SL_UP);
    c->fov = P[CLBOX_SL_FOV];
    c->aperture = P[CLBOX_SL_APERTURE];
    c->focus = P[CLBOX_SL_FOCUS];
    c->half_angle = P[CLBOX_SL_FISHEYE_HALF];
    c->projection = (int)P[CLBOX_SL_PROJECTION];
    c->blades = (int)P[CLBOX_SL_APERTURE_BLADES];
    c->blade_rot = P[CLBOX_SL_APERTURE_ROT];
    c->shift = P[CLBOX_SL_EYE_SHIFT];
    c->ods = P[CLBOX_SL_EYE_OFFSET];
}

/* The per-pixel rotations of a pixel's sample sequences (salt: which sequence), one per lane. */
CLBOX_FN lane_t clbox_lane_hash(lane_t px, lane_t py, uint salt) {
    lane_t r = L(0);
    for (int k = 0; k < CLBOX_W; k++)
        L_SETLANE(r, k, clbox_pixel_hash((uint)L_LANE(px, k), (uint)L_LANE(py, k), salt));
    return r;
}

/* The eye ray of a sample at image point (fx, fy) in [0, 1]^2 with lens point (uk, vk): its origin (the
 * eye, or a point of the lens), unit direction, screen coordinate (cx, cy) for the background gradient,
 * and which lanes see the scene at all (a fisheye's circle). (ru, rv): the pixel's lens rotation.
 * Stereo (one eye): perspective, off-axis parallel stereo: the ray leaves the eye's own position (cam->eye)
 * toward the point where the rig centre's ray meets the convergence plane, direction f + (cx - shift) r +
 * cy u; fisheye and equirect, omni-directional stereo: the direction stays the mono one, d = a r + b u + c f,
 * and the origin moves by ods (c r - a f), sideways along the horizontal circle of radius
 * |ods| cos(elevation) (the lens, if any, moves with it). */
static mask_t clbox_eye_ray(const clbox_cam_t *cam, real aspect, lane_t fx, lane_t fy, lane_t uk, lane_t vk,
                            lane_t ru, lane_t rv,
                            mask_t valid, clbox_lanes3_t *from, lane_t *pdx, lane_t *pdy, lane_t *pdz,
                            lane_t *pcx, lane_t *pcy) {
    const real3 fwd = cam->fwd, right = cam->right, up = cam->up;
    lane_t cx, cy, dx, dy, dz, ox = L(0), oy = L(0), oz = L(0);
    mask_t inside = valid;
    if (cam->projection == 0) {
        /* perspective: screen coordinates in [-1, 1] (x times the aspect ratio), times FOV = tan(fov/2) */
        cx = (((real)2 * fx - (real)1) * aspect) * cam->fov;
        cy = ((real)1 - (real)2 * fy) * cam->fov;
        const lane_t sx = cx - cam->shift;  /* a stereo eye's shifted sensor (mono: shift 0, sx = cx) */
        dx = fwd.x + sx * right.x + cy * up.x;
        dy = fwd.y + sx * right.y + cy * up.y;
        dz = fwd.z + sx * right.z + cy * up.z;
        lane_t dl = L_SQRT(dx * dx + dy * dy + dz * dz);
        dx = dx / dl;
        dy = dy / dl;
        dz = dz / dl;
    } else {
        /* fisheye (equidistant: the angle from the view axis grows with the distance from the centre
         * of the inscribed circle, fisheye_angle/2 at its rim) or equirect (longitude across the
         * width, -180..180 degrees, latitude down the height, 90..-90, the view axis at the centre) */
        cx = ((real)2 * fx - (real)1) * L_MAX(L(aspect), L(1));
        cy = ((real)1 - (real)2 * fy) * L_MAX(L((real)1 / aspect), L(1));
        lane_t a, b, c;  /* the direction's right, up and forward components */
        if (cam->projection == 1) {
            const lane_t r = L_SQRT(cx * cx + cy * cy);
            inside = inside & (r <= (real)1);
            const lane_t theta = r * cam->half_angle;
            const lane_t rs = L_SEL(r > (real)0, L_SIN(theta) / r, L(0));
            a = cx * rs;
            b = cy * rs;
            c = L_COS(theta);
        } else {
            const lane_t lon = ((real)2 * fx - (real)1) * (real)M_PI, lat = ((real)0.5 - fy) * (real)M_PI;
            const lane_t cl = L_COS(lat);
            a = cl * L_SIN(lon);
            b = L_SIN(lat);
            c = cl * L_COS(lon);
        }
        dx = c * fwd.x + a * right.x + b * up.x;
        dy = c * fwd.y + a * right.y + b * up.y;
        dz = c * fwd.z + a * right.z + b * up.z;
        if (cam->ods != (real)0) {
            ox = cam->ods * (c * right.x - a * fwd.x);
            oy = cam->ods * (c * right.y - a * fwd.y);
            oz = cam->ods * (c * right.z - a * fwd.z);
        }
    }
    from->x = L(cam->eye.x);
    from->y = L(cam->eye.y);
    from->z = L(cam->eye.z);
    if (cam->aperture > (real)0) {
        const lane_t t = cam->projection == 0 ? cam->focus / (dx * fwd.x + dy * fwd.y + dz * fwd.z) : L(cam->focus);
        clbox_thin_lens(uk, vk, ru, rv, cam->aperture, cam->blades, cam->blade_rot, t, cam->eye, right, up, &dx, &dy,
                        &dz, from);
    }
    if (cam->ods != (real)0) {  /* the ODS eye: the ray (and its lens) moved sideways, its direction kept */
        from->x = from->x + ox;
        from->y = from->y + oy;
        from->z = from->z + oz;
    }
    *pdx = dx;
    *pdy = dy;
    *pdz = dz;
    *pcx = cx;
    *pcy = cy;
    return inside;
}

/* ---- cone marching: a tile's rays marched as one cone ------------------------------------------------
 * The rays of one sample of the pixels of an 8x4 tile of the image (CLBOX_CONE_TW x CLBOX_CONE_TH, in
 * image coordinates: the same tiles whatever the packet shape, render tile or region) are neighbours:
 * they leave points within rho0 of their mean origin o in directions within chord of their mean axis a,
 * so at distance t every one of them passes within rho0 + t chord of the axis point o + t a. Where the DE
 * there (times fudge, the march's own trust) exceeds that radius by w, the ball it clears holds every
 * ray's segment [t - w, t + w]. The cone advances speculatively: a round evaluates the DE at
 * CLBOX_CONE_K axis points t_j = reach + j h (h = CLBOX_CONE_ALPHA x the last free half-width; the first
 * round one point) and chains their segments in order, from the reach so far, up to the first gap or
 * the first point whose free half-width is below CLBOX_CONE_KEEP of its DE (the cone is as wide as the
 * DE there); then every ray marches on by itself from the reach. Tiles whose rays spread by more than
 * CLBOX_CONE_WIDEST x fudge (a small image's large pixels: 160x90 at 44 degrees) are not coned: their cone
 * is at once as wide as the DE and costs more than it saves. Used where every ray starts at the eye or
 * its lens (t = 0: the eye inside the bound, or no bound); an exterior view's rays start at the bound,
 * close to the surface, where the cone is at once too wide.
 * Packet builds only: a packet evaluates a round in CLBOX_CONE_K / CLBOX_W calls (one at 32 lanes), and
 * every packet shape, lane count, render tile and region gives the same reach (a chain of the same DEs
 * of the same tile). The scalar kernel marches every ray from its start instead: evaluating the chain
 * point by point for each of the tile's pixels cost it 30-50% on interior views (docs/performance.md),
 * so its pixels differ from the packet kernel's within the march's tolerance where tiles are coned.
 * CLBOX_CONE_SCALAR (a test's build option) makes the scalar kernel march the same cones, bit for bit
 * as the packet kernels. */
#define CLBOX_CONE_TW 8
#define CLBOX_CONE_TH 4
#define CLBOX_CONE_N (CLBOX_CONE_TW * CLBOX_CONE_TH)
#define CLBOX_CONE_K 32
#define CLBOX_CONE_ROUNDS 16
#define CLBOX_CONE_KEEP ((real)0.1)
#define CLBOX_CONE_ALPHA ((real)0.6)
#define CLBOX_CONE_WIDEST ((real)0.07)

/* Where a sample's rays start: the pixel (lanes) and the sample's sub-pixel offset and lens point, and
 * whether its tile's cone is marched (0: the adaptive kernel, whose packets are not tiles). */
typedef struct {
    lane_t px, py;
    real ox, oy;
    int W, H, cone;
} clbox_pixel_t;

#if CLBOX_W > 1 || defined(CLBOX_CONE_SCALAR)
#define CLBOX_CONE_MARCH 1
#else
#define CLBOX_CONE_MARCH 0
#endif

#if CLBOX_CONE_MARCH
/* The cone of tile (tx, ty) of sample (ox, oy, uk, vk): its mean origin o, unit axis a, rho0 and chord,
 * and its first pixel that sees the scene (*owner, the tile's k: its work counters hold the cone's work);
 * 0 if fewer than two of its rays see the scene (pixels outside the image and a fisheye's outside do not
 * count). The rays come from clbox_eye_ray, CLBOX_W at a time: the arithmetic every build does for them. */
static int clbox_cone_geometry(const clbox_cam_t *cam, real aspect, const clbox_pixel_t *px, real tx, real ty,
                               real uk, real vk, real *o, real *a, real *rho0, real *chord, int *owner) {
    real ro[CLBOX_CONE_N][3], rd[CLBOX_CONE_N][3];
    int ok[CLBOX_CONE_N];
    for (int c0 = 0; c0 < CLBOX_CONE_N; c0 += CLBOX_W) {
        lane_t qx = L(0), qy = L(0);
        for (int l = 0; l < CLBOX_W; l++) {
            const int k = min(c0 + l, CLBOX_CONE_N - 1);
            L_SETLANE(qx, l, tx + (real)(k % CLBOX_CONE_TW));
            L_SETLANE(qy, l, ty + (real)(k / CLBOX_CONE_TW));
        }
        const mask_t in_image = (qx < (real)px->W) & (qy < (real)px->H);
        const lane_t ru = cam->aperture > (real)0 ? clbox_lane_hash(qx, qy, 1u) : L(0);
        const lane_t rv = cam->aperture > (real)0 ? clbox_lane_hash(qx, qy, 2u) : L(0);
        const lane_t fx = (qx + px->ox) / (real)px->W, fy = (qy + px->oy) / (real)px->H;
        clbox_lanes3_t from;
        lane_t dx, dy, dz, cx, cy;
        const mask_t seen = clbox_eye_ray(cam, aspect, fx, fy, L(uk), L(vk), ru, rv, in_image, &from, &dx, &dy, &dz,
                                          &cx, &cy);
        for (int l = 0; l < CLBOX_W && c0 + l < CLBOX_CONE_N; l++) {
            const int k = c0 + l;
            ok[k] = L_LANE(seen, l) != 0;
            ro[k][0] = L_LANE(from.x, l);
            ro[k][1] = L_LANE(from.y, l);
            ro[k][2] = L_LANE(from.z, l);
            rd[k][0] = L_LANE(dx, l);
            rd[k][1] = L_LANE(dy, l);
            rd[k][2] = L_LANE(dz, l);
        }
    }
    real s[6] = {0, 0, 0, 0, 0, 0};
    int n = 0;
    *owner = -1;
    for (int k = 0; k < CLBOX_CONE_N; k++) {
        if (!ok[k]) continue;
        if (*owner < 0) *owner = k;
        for (int c = 0; c < 3; c++) {
            s[c] += ro[k][c];
            s[3 + c] += rd[k][c];
        }
        n++;
    }
    if (n < 2) return 0;
    const real al = L_SQRT1(s[3] * s[3] + s[4] * s[4] + s[5] * s[5]);
    if (!(al > (real)0)) return 0;
    for (int c = 0; c < 3; c++) {
        o[c] = s[c] / (real)n;
        a[c] = s[3 + c] / al;
    }
    real r0 = 0, ch = 0;
    for (int k = 0; k < CLBOX_CONE_N; k++) {
        if (!ok[k]) continue;
        const real ex = ro[k][0] - o[0], ey = ro[k][1] - o[1], ez = ro[k][2] - o[2];
        const real fx = rd[k][0] - a[0], fy = rd[k][1] - a[1], fz = rd[k][2] - a[2];
        r0 = fmax(r0, L_SQRT1(ex * ex + ey * ey + ez * ez));
        ch = fmax(ch, L_SQRT1(fx * fx + fy * fy + fz * fz));
    }
    /* a little wider than measured: the rays' own rounding */
    *rho0 = r0 * (real)1.0001;
    *chord = ch * (real)1.0001;
    return 1;
}

/* How far the cone (o, a, rho0, chord) clears every one of its rays (see above); 0 if not at all. */
static real clbox_cone_reach(const real *o, const real *a, real rho0, real chord, const clbox_frac_t *F,
                             __global const real *restrict P, real *seen_fold, real *seen_de, clbox_work_t *work) {
    const real fudge = P[CLBOX_SL_FUDGE], max_dist = P[CLBOX_SL_MAX_DIST], detail = P[CLBOX_SL_DETAIL];
    real reach = 0, h = 0;
    for (int round = 0; round < CLBOX_CONE_ROUNDS && reach < max_dist; round++) {
        const int m = h > (real)0 ? CLBOX_CONE_K : 1;
        real nr = reach, wl = -1;
        int gap = 0;
        for (int c0 = 0; c0 < m && !gap; c0 += CLBOX_W) {
            lane_t tj = L(0);
            for (int l = 0; l < CLBOX_W; l++) L_SETLANE(tj, l, reach + (real)(c0 + l) * h);
            clbox_trap_t scratch = clbox_trap_start();
            clbox_work_t cw;
            cw.fold = cw.de = cw.steps = L(0);
            cw.trips = cw.calls = 0;
            const lane_t D = clbox_de3(o[0] + tj * a[0], o[1] + tj * a[1], o[2] + tj * a[2], MASK_TRUE, F, P,
                                       &scratch, &cw) * fudge;
            const lane_t w = D - (rho0 + tj * chord);
            int l = 0;
            for (; l < CLBOX_W && c0 + l < m; l++) {
                const real wk = L_LANE(w, l), t = L_LANE(tj, l), dk = L_LANE(D, l);
                /* a gap, a cone as wide as the DE, or an axis point the march would take for the surface */
                if (!(wk > CLBOX_CONE_KEEP * dk) || t - wk > nr || dk < (t + dk) * detail) {
                    gap = 1;
                    break;
                }
                nr = fmax(nr, t + wk);
                wl = wk;
            }
#ifdef CLBOX_COUNT
            /* the work of the points the chain looked at, which every build evaluates; lanes past
             * them were speculation that did not pay (idle lanes: in trips only) */
            for (int q = 0; q < l + gap; q++) {
                *seen_fold += L_LANE(cw.fold, q);
                *seen_de += L_LANE(cw.de, q);
            }
            work->trips += cw.trips;
            work->calls += cw.calls;
#else
            (void)l;
            (void)cw;
#endif
        }
        if (!(wl > (real)0)) break;
        reach = nr;
        h = CLBOX_CONE_ALPHA * wl;
    }
    return fmin(reach, max_dist);
}
#endif

/* Per lane, where its ray may start marching: its tile's cone reach, where the cone is marched (the
 * scene's CONE slot, and every ray starting at t = 0: the eye, with its lens, inside the bound); else 0. */
static lane_t clbox_cone_start(const clbox_cam_t *cam, real aspect, const clbox_pixel_t *px, real uk, real vk,
                               mask_t valid, const clbox_frac_t *F, __global const real *restrict P,
                               clbox_work_t *work) {
    lane_t start = L(0);
#if CLBOX_CONE_MARCH
    if (!px->cone || P[CLBOX_SL_CONE] == (real)0) return start;
    const real bx = P[CLBOX_SL_BOUND_X], br = P[CLBOX_SL_BOUND_R];
    if (bx > (real)0 || br > (real)0) {
        /* every origin (the eye, or a lens point within the aperture of it; an ODS eye's within |ods|
         * more) well inside the bound */
        const vec_t e = clbox_lift(L(cam->eye.x), L(cam->eye.y), L(cam->eye.z), F);
        const real m = cam->aperture + fabs(cam->ods);
        if (bx > (real)0 && !(L_LANE(v_hmax(v_abs(e)), 0) + m < bx * (real)0.999)) return start;
        if (br > (real)0 && !(L_LANE(v_len(e), 0) + m < br * (real)0.999)) return start;
    }
    /* a perspective image whose tiles are all too wide (the tile's corner rays 3.8 pixels from its
     * centre, a pixel 2 fov / H across at the centre, less elsewhere): no tile is coned */
    if (cam->projection == 0 && (real)3.8 * (real)2 * cam->fov / (real)px->H > (real)1.2 * CLBOX_CONE_WIDEST * P[CLBOX_SL_FUDGE])
        return start;
    /* the distinct tiles among the packet's lanes (one for an 8x4 packet that is a tile) */
    const lane_t tx = L_FLOOR(px->px / (real)CLBOX_CONE_TW) * (real)CLBOX_CONE_TW;
    const lane_t ty = L_FLOOR(px->py / (real)CLBOX_CONE_TH) * (real)CLBOX_CONE_TH;
    mask_t todo = MASK_TRUE;
    for (int k = 0; k < CLBOX_W; k++) {
        if (!L_LANE(todo, k)) continue;
        const real kx = L_LANE(tx, k), ky = L_LANE(ty, k);
        const mask_t mine = (tx == kx) & (ty == ky);
        todo = todo & !mine;
        real o[3], a[3], rho0, chord, seen_fold = 0, seen_de = 0;
        int owner;
        if (!clbox_cone_geometry(cam, aspect, px, kx, ky, uk, vk, o, a, &rho0, &chord, &owner)) continue;
        /* a cone of large pixels (a small image) is wide from the start: not worth its rounds */
        if (!(chord < CLBOX_CONE_WIDEST * P[CLBOX_SL_FUDGE])) continue;
        start = L_SEL(mine, L(clbox_cone_reach(o, a, rho0, chord, F, P, &seen_fold, &seen_de, work)), start);
#ifdef CLBOX_COUNT
        /* the cone's work, once per tile whatever the build: on the lane of its first pixel */
        const mask_t at = valid & (px->px == kx + (real)(owner % CLBOX_CONE_TW))
                        & (px->py == ky + (real)(owner / CLBOX_CONE_TW));
        work->fold += L_SEL(at, L(seen_fold), L(0));
        work->de += L_SEL(at, L(seen_de), L(0));
#endif
    }
#else
    (void)cam, (void)aspect, (void)px, (void)uk, (void)vk, (void)valid, (void)F, (void)P, (void)work;
#endif
    return start;
}

/* The shading of one sample once marched (*m): the fisheye's outside is black and hits nothing; Z. */
static void clbox_shade_sample(const clbox_cam_t *cam, clbox_lanes3_t from, lane_t dx, lane_t dy, lane_t dz,
                               lane_t cx, lane_t cy, mask_t inside, const clbox_march_t *m, const clbox_frac_t *F,
                               __global const real *restrict Pt, clbox_sample3d_t *s, clbox_work_t *work) {
    clbox_shade(from, dx, dy, dz, cx, cy, m, F, Pt, s, work);
    if (cam->projection == 1) s->colour = c_sel(inside, s->colour, c_make(L(0), L(0), L(0)));
    /* Z: the hit's camera-space depth, along the view axis as compositors expect (fisheye and
     * equirect, whose rays leave the front half-space: the distance from the eye) */
    const lane_t ex = s->hx - cam->eye.x, ey = s->hy - cam->eye.y, ez = s->hz - cam->eye.z;
    const lane_t depth = cam->projection == 0 ? ex * cam->fwd.x + ey * cam->fwd.y + ez * cam->fwd.z
                                              : L_SQRT(ex * ex + ey * ey + ez * ez);
    s->depth = L_SEL(s->z < L(INFINITY), depth, L(INFINITY));
}

/* ---- refill: a packet's lanes march their own pixels' samples, each at its own pace ---------------------
 * With a lens, a packet build's samples of one time stratum are marched CLBOX_REFILL at a time (grid
 * renders; adaptive rounds without motion blur): each lane marches its pixel's samples one after
 * another, and a lane whose ray ends (a hit, the span's end, max_steps) stores what the march found and
 * starts its pixel's next sample at once, so the packet no longer waits for its slowest ray before any
 * lane moves on (with depth of field the rays of neighbouring pixels part: their lens points differ).
 * Then every sample is shaded, the packet's lanes together, in the samples' order. Each ray gets exactly
 * the operations it had marched alone (the eye ray, its tile's cone start, the march), so the pixels are
 * the same bits as sample by sample, and as the scalar kernel's. Without a lens a packet's rays stay
 * together and refill costs what it saves (docs/performance.md): not used. */
#define CLBOX_REFILL 16

/* The grid sample k of an n x n pixel: its sub-pixel offset and R2 lens point. */
CLBOX_FN void clbox_grid_sample(int k, int n, real *ox, real *oy, real *uk, real *vk) {
    *ox = ((real)(k % n) + (real)0.5) / (real)n;
    *oy = ((real)(k / n) + (real)0.5) / (real)n;
    /* the lens point: the R2 sequence (Roberts; 1/phi_2, 1/phi_2^2) at the sample's index */
    *uk = clbox_rseq(k, (real)0.7548776662466927);
    *vk = clbox_rseq(k, (real)0.5698402909980532);
}

/* The eye rays of up to CLBOX_REFILL samples of every lane's pixel and their marches: begun the
 * packet's lanes together (clbox_begin_sample), then marched with refill, each ray[q].m ending as what
 * sample q's march found; the rays are kept for the shading. */
typedef struct {
    clbox_lanes3_t from[CLBOX_REFILL];
    lane_t dir[CLBOX_REFILL][3], cx[CLBOX_REFILL], cy[CLBOX_REFILL];
    mask_t inside[CLBOX_REFILL];
    clbox_ray_t ray[CLBOX_REFILL];
} clbox_begun_t;

/* Sample q's eye ray at image point (fx, fy), lens point (uk, vk), and the start of its march from
 * `start` (the tile's cone reach, or 0). */
CLBOX_FN void clbox_begin_sample(clbox_begun_t *b, int q, const clbox_cam_t *cam, real aspect, lane_t fx, lane_t fy,
                                 real uk, real vk, lane_t ru, lane_t rv, mask_t valid, lane_t start,
                                 const clbox_frac_t *F, __global const real *restrict Pt) {
    b->inside[q] = clbox_eye_ray(cam, aspect, fx, fy, L(uk), L(vk), ru, rv, valid, &b->from[q], &b->dir[q][0],
                                 &b->dir[q][1], &b->dir[q][2], &b->cx[q], &b->cy[q]);
    clbox_march_begin(b->from[q], b->dir[q][0], b->dir[q][1], b->dir[q][2], b->inside[q], start, F, Pt, &b->ray[q]);
}

/* Sample q's shading once marched. */
CLBOX_FN void clbox_shade_begun(const clbox_begun_t *b, int q, const clbox_cam_t *cam, const clbox_frac_t *F,
                                __global const real *restrict Pt, clbox_sample3d_t *s, clbox_work_t *work) {
    clbox_shade_sample(cam, b->from[q], b->dir[q][0], b->dir[q][1], b->dir[q][2], b->cx[q], b->cy[q], b->inside[q],
                       &b->ray[q].m, F, Pt, s, work);
}

/* Lane l of a march's result *s into *d. */
CLBOX_FN void clbox_copy_march_lane(int l, const clbox_march_t *s, clbox_march_t *d) {
    L_SETLANE(d->total, l, L_LANE(s->total, l));
    L_SETLANE(d->eps, l, L_LANE(s->eps, l));
    L_SETLANE(d->steps, l, L_LANE(s->steps, l));
    L_SETLANE(d->hit, l, L_LANE(s->hit, l));
    L_SETLANE(d->trap.x, l, L_LANE(s->trap.x, l));
    L_SETLANE(d->trap.y, l, L_LANE(s->trap.y, l));
    L_SETLANE(d->trap.z, l, L_LANE(s->trap.z, l));
    L_SETLANE(d->trap.w, l, L_LANE(s->trap.w, l));
}

/* Lane l of begun sample q (origin, direction, march state) into the marching lanes. */
CLBOX_FN void clbox_take_lane(int l, const clbox_begun_t *b, int q, clbox_lanes3_t *from, lane_t *dir, clbox_ray_t *r) {
    L_SETLANE(from->x, l, L_LANE(b->from[q].x, l));
    L_SETLANE(from->y, l, L_LANE(b->from[q].y, l));
    L_SETLANE(from->z, l, L_LANE(b->from[q].z, l));
    for (int c = 0; c < 3; c++) L_SETLANE(dir[c], l, L_LANE(b->dir[q][c], l));
    clbox_copy_march_lane(l, &b->ray[q].m, &r->m);
    L_SETLANE(r->t_end, l, L_LANE(b->ray[q].t_end, l));
    L_SETLANE(r->n, l, L_LANE(b->ray[q].n, l));
    L_SETLANE(r->act, l, L_LANE(b->ray[q].act, l));
}

/* Lane l's first sample from q on (of count) that has anything to march, or count. */
CLBOX_FN int clbox_next_marching(int l, int q, int count, const clbox_begun_t *b) {
    while (q < count && !L_LANE(b->ray[q].act, l)) q++;
    return q;
}

/* The begun samples 0 .. count - 1 of every lane marched with refill: a lane marches its samples that
 * have anything to march (a ray that misses the bound has not; its begun state is its result) in
 * order, and a lane whose ray ends is stored into its sample's ray[q].m and given its next sample at
 * once. */
static void clbox_march_refill(clbox_begun_t *b, int count, const clbox_frac_t *F, __global const real *restrict Pt,
                               clbox_work_t *work) {
    clbox_lanes3_t from = b->from[0];
    lane_t dir[3] = {b->dir[0][0], b->dir[0][1], b->dir[0][2]};
    clbox_ray_t r = b->ray[0];
    r.act = MASK_FALSE;
    int at[CLBOX_W];  /* each lane's sample */
    for (int l = 0; l < CLBOX_W; l++) {
        at[l] = clbox_next_marching(l, 0, count, b);
        if (at[l] < count) clbox_take_lane(l, b, at[l], &from, dir, &r);
    }
    mask_t held = r.act;  /* the lanes marching a sample not stored yet */
    for (;;) {
        if (L_ANY(held & !r.act)) {  /* rays that ended: stored, and their lanes given their next samples */
            for (int l = 0; l < CLBOX_W; l++) {
                if (at[l] >= count || L_LANE(r.act, l)) continue;
                clbox_copy_march_lane(l, &r.m, &b->ray[at[l]].m);
                at[l] = clbox_next_marching(l, at[l] + 1, count, b);
                if (at[l] < count) clbox_take_lane(l, b, at[l], &from, dir, &r);
            }
            held = r.act;
        }
        if (!L_ANY(r.act)) break;
        clbox_march_step(from, dir[0], dir[1], dir[2], F, Pt, &r, work);
    }
}

/* Grid samples k0 .. k1 - 1 (at most CLBOX_REFILL, one time stratum) of every lane's pixel, begun (eye
 * ray, tile cone, span) and marched with refill into *b. */
static void clbox_march_grid(const clbox_cam_t *cam, real aspect, const clbox_pixel_t *pix, int n, int k0, int k1,
                             lane_t ru, lane_t rv, mask_t valid, const clbox_frac_t *F,
                             __global const real *restrict Pt, clbox_begun_t *b, clbox_work_t *work) {
    for (int q = 0; q < k1 - k0; q++) {
        real ox, oy, uk, vk;
        clbox_grid_sample(k0 + q, n, &ox, &oy, &uk, &vk);
        const clbox_pixel_t p = {pix->px, pix->py, ox, oy, pix->W, pix->H, 1};
        const lane_t start = clbox_cone_start(cam, aspect, &p, uk, vk, valid, F, Pt, work);
        clbox_begin_sample(b, q, cam, aspect, (pix->px + ox) / (real)pix->W, (pix->py + oy) / (real)pix->H, uk, vk,
                           ru, rv, valid, start, F, Pt);
    }
    clbox_march_refill(b, k1 - k0, F, Pt, work);
}

/* The trace of one sample: the fisheye's outside is black and hits nothing. */
static void clbox_sample3d(const clbox_cam_t *cam, real aspect, lane_t fx, lane_t fy, real uk, real vk,
                           lane_t ru, lane_t rv, mask_t valid, const clbox_pixel_t *pix, const clbox_frac_t *F,
                           __global const real *restrict Pt, clbox_sample3d_t *s, clbox_work_t *work) {
    clbox_lanes3_t from;
    lane_t dx, dy, dz, cx, cy;
    const mask_t inside = clbox_eye_ray(cam, aspect, fx, fy, L(uk), L(vk), ru, rv, valid, &from, &dx, &dy, &dz, &cx,
                                        &cy);
    const lane_t start = clbox_cone_start(cam, aspect, pix, uk, vk, valid, F, Pt, work);
    clbox_march_t m;
    clbox_march(from, dx, dy, dz, inside, start, F, Pt, &m, work);
    clbox_shade_sample(cam, from, dx, dy, dz, cx, cy, inside, &m, F, Pt, s, work);
}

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
