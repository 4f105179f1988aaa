/* clbox common definitions: the `real` type switched by -DCLBOX_DOUBLE, and the point type of the
 * scene's dimension (CLBOX_DIM, defined by the generated prelude). Hand-written; generated shape
 * code and the render kernels both include it. */
#ifndef CLBOX_COMMON_H
#define CLBOX_COMMON_H

#ifdef CLBOX_DOUBLE
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
typedef double real;
typedef double2 real2;
typedef double3 real3;
typedef double4 real4;
#define REAL_MAX DBL_MAX
#define REAL_TINY 1e-280
#else
typedef float real;
typedef float2 real2;
typedef float3 real3;
typedef float4 real4;
#define REAL_MAX FLT_MAX
#define REAL_TINY 1e-30f
#endif

#ifndef CLBOX_DIM
#error "CLBOX_DIM must be defined before clbox_common.h"
#endif

#if CLBOX_DIM == 2
typedef real2 vec_t;
#define CLBOX_HMAX(a) fmax((a).x, (a).y)
#define CLBOX_HSUM(a) ((a).x + (a).y)
#define CLBOX_EX ((vec_t)((real)1, (real)0))
#elif CLBOX_DIM == 3
typedef real3 vec_t;
#define CLBOX_HMAX(a) fmax(fmax((a).x, (a).y), (a).z)
#define CLBOX_HSUM(a) ((a).x + (a).y + (a).z)
#define CLBOX_EX ((vec_t)((real)1, (real)0, (real)0))
#elif CLBOX_DIM == 4
typedef real4 vec_t;
#define CLBOX_HMAX(a) fmax(fmax((a).x, (a).y), fmax((a).z, (a).w))
#define CLBOX_HSUM(a) ((a).x + (a).y + (a).z + (a).w)
#define CLBOX_EX ((vec_t)((real)1, (real)0, (real)0, (real)0))
#else
#error "CLBOX_DIM must be 2, 3 or 4"
#endif

#endif
