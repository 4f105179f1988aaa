/* The refill of render3d.cl: a packet's lanes marching their own pixels' samples, each at its own
 * pace (depth of field, the grid's samples), and one sample's whole trace.
 * Included by render3d.cl only, in this order: clbox_march.h, clbox_shade.h, clbox_camera.h,
 * clbox_cone.h, clbox_refill.h (each uses what the ones before it define). */
#ifndef CLBOX_REFILL_H
#define CLBOX_REFILL_H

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
                                 lane_t uk, lane_t vk, lane_t ru, lane_t rv, mask_t valid, lane_t start,
                                 const clbox_frac_t *F, __global const real *restrict Pt) {
    b->inside[q] = clbox_eye_ray(cam, aspect, fx, fy, uk, vk, ru, rv, valid, &b->from[q], &b->dir[q][0],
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
        clbox_begin_sample(b, q, cam, aspect, (pix->px + ox) / (real)pix->W, (pix->py + oy) / (real)pix->H, L(uk),
                           L(vk), ru, rv, valid, start, F, Pt);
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

/* The trace of one sample per lane, each lane with its own lens point, from `start` (the nested samples
 * of adaptive rounds: their tile's footprint cone reach, or 0). */
static void clbox_sample3d_lanes(const clbox_cam_t *cam, real aspect, lane_t fx, lane_t fy, lane_t uk, lane_t vk,
                                 mask_t valid, lane_t start, const clbox_frac_t *F, __global const real *restrict Pt,
                                 clbox_sample3d_t *s, clbox_work_t *work) {
    clbox_lanes3_t from;
    lane_t dx, dy, dz, cx, cy;
    const mask_t inside = clbox_eye_ray(cam, aspect, fx, fy, uk, vk, L(0), L(0), valid, &from, &dx, &dy, &dz, &cx,
                                        &cy);
    clbox_march_t m;
    clbox_march(from, dx, dy, dz, inside, start, F, Pt, &m, work);
    clbox_shade_sample(cam, from, dx, dy, dz, cx, cy, inside, &m, F, Pt, s, work);
}

#endif
