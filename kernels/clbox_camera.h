/* The cameras and sample sequences of render3d.cl: pixel hashes, R_d sequences, the thin lens, the
 * nearest-hit passes a pixel keeps, a time stratum's camera and a sample's eye ray (every projection).
 * Included by render3d.cl only, in this order: clbox_march.h, clbox_shade.h, clbox_camera.h,
 * clbox_cone.h, clbox_refill.h (each uses what the ones before it define). */
#ifndef CLBOX_CAMERA_H
#define CLBOX_CAMERA_H

/* A hash of a pixel's image coordinates to [0, 1) (Wang-style integer mixing; 24 bits, exact in float):
 * the per-pixel rotation of the lens samples, so neighbouring pixels decorrelate and a tile, a region or
 * a farm task gives the pixel the same samples as the whole frame. */
/* The integer finaliser every hash of the kernels ends with (scalar or lane-wise words alike). */
#define CLBOX_MIX32(h) ((h) ^= (h) >> 16, (h) *= 0x7feb352du, (h) ^= (h) >> 15, (h) *= 0x846ca68bu, (h) ^= (h) >> 16)

CLBOX_FN real clbox_pixel_hash(uint x, uint y, uint salt) {
    uint h = x * 0x8da6b343u ^ y * 0xd8163841u ^ salt * 0xcb1ab31fu;
    CLBOX_MIX32(h);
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

#endif
