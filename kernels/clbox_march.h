/* The march of render3d.cl: the DE at a point of the 3D view (the fold loop's one call site), the
 * scene's bound span, and sphere tracing one ray per lane (begin, step, march).
 * Included by render3d.cl only, in this order: clbox_march.h, clbox_shade.h, clbox_camera.h,
 * clbox_cone.h, clbox_refill.h (each uses what the ones before it define). */
#ifndef CLBOX_MARCH_H
#define CLBOX_MARCH_H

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
    const real fudge = P[CLBOX_SL_FUDGE], step = P[CLBOX_SL_STEP];
    const mask_t act = r->act;
    lane_t total = r->m.total;
    clbox_trap_t t = clbox_trap_start();
    const lane_t de = clbox_de3(from.x + total * dx, from.y + total * dy, from.z + total * dz, act, F, P, &t, work);
    /* the surface is DE x fudge < distance x detail (the hit and where it lands: the reference's march);
     * a ray steps by DE x step (render.step, "auto"'s measured factor; = fudge unless set) */
    lane_t d = de * fudge;
    lane_t nt = total + d;
    lane_t ne = nt * detail;
    mask_t h = act & (d < ne);
    const lane_t s = de * step; /* its own statement: no contraction into an FMA (step = fudge: s = d) */
    const lane_t ns = total + s;
    r->m.total = L_SEL(act, L_SEL(h, nt - (ne - d), ns), total);
    r->m.eps = L_SEL(act, ne, r->m.eps);
    r->m.trap = clbox_trap_sel(act, t, r->m.trap);
    r->m.hit = r->m.hit | h;
#ifdef CLBOX_COUNT
    work->steps += L_SEL(act, L(1), L(0));
#endif
    const mask_t go = act & !h & !(ns > r->t_end);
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

#endif
