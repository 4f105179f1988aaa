/* The cone marching of render3d.cl: a packet tile's rays marched as one cone where they start at
 * the eye, and the shading of one marched sample.
 * Included by render3d.cl only, in this order: clbox_march.h, clbox_shade.h, clbox_camera.h,
 * clbox_cone.h, clbox_refill.h (each uses what the ones before it define). */
#ifndef CLBOX_CONE_H
#define CLBOX_CONE_H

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
        real a_qx[CLBOX_W], a_qy[CLBOX_W];
        for (int l = 0; l < CLBOX_W; l++) {
            const int k = min(c0 + l, CLBOX_CONE_N - 1);
            a_qx[l] = tx + (real)(k % CLBOX_CONE_TW);
            a_qy[l] = ty + (real)(k / CLBOX_CONE_TW);
        }
        lane_t qx, qy;
        L_LOAD(qx, a_qx);
        L_LOAD(qy, a_qy);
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

#endif

/* (The chain below exists in every build: the grid's scalar kernel does not march cones, but the
 * adaptive kernel's tile cones, clbox_tile_cones, are the same bits in every build.) */
/* How far the cone (o, a, rho0, chord) clears every one of its rays (see above); 0 if not at all. */
static real clbox_cone_reach(const real *o, const real *a, real rho0, real chord, const clbox_frac_t *F,
                             __global const real *restrict P, real *seen_fold, real *seen_de, clbox_work_t *work) {
    /* the trust (the DE x the march's step factor) clears; the surface test is the march's (DE x fudge) */
    const real fudge = P[CLBOX_SL_FUDGE], step = P[CLBOX_SL_STEP], max_dist = P[CLBOX_SL_MAX_DIST];
    const real detail = P[CLBOX_SL_DETAIL];
    real reach = 0, h = 0;
    for (int round = 0; round < CLBOX_CONE_ROUNDS && reach < max_dist; round++) {
        const int m = h > (real)0 ? CLBOX_CONE_K : 1;
        real nr = reach, wl = -1;
        int gap = 0;
        for (int c0 = 0; c0 < m && !gap; c0 += CLBOX_W) {
            real a_tj[CLBOX_W];
            for (int l = 0; l < CLBOX_W; l++) a_tj[l] = reach + (real)(c0 + l) * h;
            lane_t tj;
            L_LOAD(tj, a_tj);
            clbox_trap_t scratch = clbox_trap_start();
            clbox_work_t cw;
            cw.fold = cw.de = cw.steps = L(0);
            cw.trips = cw.calls = 0;
            const lane_t E = clbox_de3(o[0] + tj * a[0], o[1] + tj * a[1], o[2] + tj * a[2], MASK_TRUE, F, P,
                                       &scratch, &cw);
            const lane_t D = E * step, N = E * fudge;
            const lane_t w = D - (rho0 + tj * chord);
            int l = 0;
            for (; l < CLBOX_W && c0 + l < m; l++) {
                const real wk = L_LANE(w, l), t = L_LANE(tj, l), dk = L_LANE(D, l), nk = L_LANE(N, l);
                /* a gap, a cone as wide as the DE, or an axis point the march would take for the surface */
                if (!(wk > CLBOX_CONE_KEEP * dk) || t - wk > nr || nk < (t + nk) * detail) {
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

/* The cone of every ray through any point of image tile (tx, ty) (CLBOX_CONE_TW x CLBOX_CONE_TH pixels, cut
 * at the image's edge) of a perspective pinhole: its origin the eye, its axis the mean of the rays
 * through the tile's four corners, its chord the largest of theirs (the corners bound every direction
 * of the tile: the cosine to the axis is quasi-concave over the image plane, so its least is at a
 * corner). 0 if the tile is outside the image. */
static int clbox_footprint_cone(const clbox_cam_t *cam, real aspect, int W, int H, real tx, real ty, real *o, real *a,
                                real *chord) {
    const real x1 = fmin(tx + (real)CLBOX_CONE_TW, (real)W), y1 = fmin(ty + (real)CLBOX_CONE_TH, (real)H);
    if (!(tx < x1 && ty < y1)) return 0;
    real d[4][3], s[3] = {0, 0, 0};
    for (int c = 0; c < 4; c++) {
        const real fx = (c & 1 ? x1 : tx) / (real)W, fy = (c & 2 ? y1 : ty) / (real)H;
        const real cx = ((real)2 * fx - (real)1) * aspect * cam->fov - cam->shift, cy = ((real)1 - (real)2 * fy) * cam->fov;
        real v[3] = {cam->fwd.x + cx * cam->right.x + cy * cam->up.x, cam->fwd.y + cx * cam->right.y + cy * cam->up.y,
                     cam->fwd.z + cx * cam->right.z + cy * cam->up.z};
        const real l = L_SQRT1(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
        for (int k = 0; k < 3; k++) {
            d[c][k] = v[k] / l;
            s[k] += d[c][k];
        }
    }
    const real sl = L_SQRT1(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]);
    real ch = 0;
    for (int k = 0; k < 3; k++) a[k] = s[k] / sl;
    for (int c = 0; c < 4; c++) {
        const real ex = d[c][0] - a[0], ey = d[c][1] - a[1], ez = d[c][2] - a[2];
        ch = fmax(ch, L_SQRT1(ex * ex + ey * ey + ez * ez));
    }
    o[0] = cam->eye.x;
    o[1] = cam->eye.y;
    o[2] = cam->eye.z;
    *chord = ch * (real)1.0001;  /* a little wider: the rays' own rounding */
    return 1;
}

/* Whether the scene's rays are coned at all: its CONE slot, and every ray starting at t = 0 (every
 * origin, the eye or a lens point within the aperture of it, an ODS eye's within |ods| more, well inside
 * the bound, if there is one). */
CLBOX_FN int clbox_cone_from_eye(const clbox_cam_t *cam, const clbox_frac_t *F, __global const real *restrict P) {
    if (P[CLBOX_SL_CONE] == (real)0) return 0;
    const real bx = P[CLBOX_SL_BOUND_X], br = P[CLBOX_SL_BOUND_R];
    if (bx > (real)0 || br > (real)0) {
        const vec_t e = clbox_lift(L(cam->eye.x), L(cam->eye.y), L(cam->eye.z), F);
        const real m = cam->aperture + fabs(cam->ods);
        if (bx > (real)0 && !(L_LANE(v_hmax(v_abs(e)), 0) + m < bx * (real)0.999)) return 0;
        if (br > (real)0 && !(L_LANE(v_len(e), 0) + m < br * (real)0.999)) return 0;
    }
    return 1;
}

/* Per lane, where its ray may start marching: its tile's cone reach, where the cone is marched (the
 * scene's CONE slot, and every ray starting at t = 0: the eye, with its lens, inside the bound); else 0. */
static lane_t clbox_cone_start(const clbox_cam_t *cam, real aspect, const clbox_pixel_t *px, real uk, real vk,
                               mask_t valid, const clbox_frac_t *F, __global const real *restrict P,
                               clbox_work_t *work) {
    lane_t start = L(0);
#if CLBOX_CONE_MARCH
    if (!px->cone || !clbox_cone_from_eye(cam, F, P)) return start;
    /* a perspective image whose tiles are all too wide (the tile's corner rays 3.8 pixels from its
     * centre, a pixel 2 fov / H across at the centre, less elsewhere): no tile is coned */
    if (cam->projection == 0 && (real)3.8 * (real)2 * cam->fov / (real)px->H > (real)1.2 * CLBOX_CONE_WIDEST * P[CLBOX_SL_STEP])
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
        if (!(chord < CLBOX_CONE_WIDEST * P[CLBOX_SL_STEP])) continue;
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

#endif
