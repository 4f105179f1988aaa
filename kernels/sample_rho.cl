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
