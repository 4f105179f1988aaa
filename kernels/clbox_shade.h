/* The shading of render3d.cl: a marched ray's colour and passes (normal, AO, shadows, lights, fog,
 * glow, orbit-trap colouring).
 * Included by render3d.cl only, in this order: clbox_march.h, clbox_shade.h, clbox_camera.h,
 * clbox_cone.h, clbox_refill.h (each uses what the ones before it define). */
#ifndef CLBOX_SHADE_H
#define CLBOX_SHADE_H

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

#endif
