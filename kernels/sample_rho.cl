/* Evaluates the generated radial function clbox_rho_main on a batch of directions: the kernel behind
 * `clbox shape sample` and the NumPy comparison tests. Directions are packed DIM reals apiece; one
 * direction per work-item (a scalar build, CLBOX_W = 1). */
#include "clbox_shapes.h"

/* Row i of a batch of points packed DIM reals apiece. */
CLBOX_FN vec_t clbox_row(__global const real *restrict rows, int i) {
    __global const real *d = rows + i * CLBOX_DIM;
#if CLBOX_DIM == 2
    return v_make(d[0], d[1]);
#elif CLBOX_DIM == 3
    return v_make(d[0], d[1], d[2]);
#else
    return v_make(d[0], d[1], d[2], d[3]);
#endif
}

__kernel void clbox_sample_rho(__global const real *restrict dirs, __global real *restrict out,
                               __global const real *restrict P, const int n) {
    int i = get_global_id(0);
    if (i >= n) return;
    out[i] = L_LANE(clbox_rho_main(clbox_row(dirs, i), P), 0);
}

#ifdef CLBOX_GAUGE_MAIN
/* The shape's squared gauge (|q|^2 / rho^2, the fold's form of a norm shape) at points, not directions:
 * packed DIM reals apiece, as above. */
__kernel void clbox_sample_gauge2(__global const real *restrict pts, __global real *restrict out,
                                  __global const real *restrict P, const int n) {
    int i = get_global_id(0);
    if (i >= n) return;
    out[i] = L_LANE(clbox_gauge2_main(clbox_row(pts, i), P), 0);
}
#endif

#ifdef CLBOX_GRAD_MAIN
/* The shape's radius and its gradient by the derivative rules (clbox_drho_main) at points: out holds
 * DIM + 1 reals a row, rho then grad rho. */
__kernel void clbox_sample_grad(__global const real *restrict pts, __global real *restrict out,
                                __global const real *restrict P, const int n) {
    int i = get_global_id(0);
    if (i >= n) return;
    vec_t g;
    const lane_t r = clbox_drho_main(clbox_row(pts, i), P, &g);
    __global real *o = out + i * (CLBOX_DIM + 1);
    o[0] = L_LANE(r, 0);
    o[1] = L_LANE(g.x, 0);
    o[2] = L_LANE(g.y, 0);
#if CLBOX_DIM >= 3
    o[3] = L_LANE(g.z, 0);
#endif
#if CLBOX_DIM == 4
    o[4] = L_LANE(g.w, 0);
#endif
}
#endif
