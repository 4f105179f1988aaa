/* clbox common definitions: the `real` type switched by -DCLBOX_DOUBLE, the LANE type of a build, and
 * the point type of the scene's dimension (CLBOX_DIM, defined by the generated prelude). Hand-written;
 * generated shape code and the render kernels both include it.
 *
 * Lanes. Every value that differs per pixel is a `lane_t`: `real` in a scalar build (CLBOX_W = 1, one
 * pixel per work-item) and `realW` in a packet build (CLBOX_W = 4, 8 or 16 pixels per work-item, one per
 * vector lane). A point is a `vec_t`, a struct of CLBOX_DIM lanes (structure of arrays). Conditions are
 * `mask_t` values (comparison results: 0/1 in scalar builds, 0/-1 per lane in packet builds), combined
 * only with `&`, `|` and `!`, and consumed by L_SEL / L_ANY. The same source therefore compiles to the
 * scalar and the packet kernel, and every lane performs exactly the operations the scalar kernel
 * performs for its pixel.
 *
 * Why the helpers below instead of OpenCL builtins: PoCL passes -Dinline= (so `inline` means nothing)
 * and, on this PoCL build, its builtin library is compiled for another target CPU than the kernel, so
 * LLVM refuses to inline builtins: every dot(), clamp(), fabs(), fmax() or sqrt() in a loop is a real
 * function call that spills all vector registers. The L_* helpers compile to LLVM intrinsics (inline
 * instructions) instead; transcendental functions stay library calls (they are not in the hot loop).
 */
#ifndef CLBOX_COMMON_H
#define CLBOX_COMMON_H

#ifdef __clang__
/* A packet wider than the device's vectors (16 float lanes on AVX2: two ymm registers, the default
 * there) passes lane_t to functions in memory rather than registers, and clang says so for every such
 * function (-Wpsabi). Ours are all static and inlined within one program, so no ABI is crossed; the
 * warning would only turn into pyopencl's CompilerWarning on every build. */
#pragma clang diagnostic ignored "-Wpsabi"
#endif

#ifdef CLBOX_DOUBLE
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
typedef double real;
typedef double2 real2;
typedef double3 real3;
typedef double4 real4;
#define REAL_MAX DBL_MAX
#define REAL_TINY 1e-280
#define L_SQRT1(x) __builtin_sqrt(x)
#else
typedef float real;
typedef float2 real2;
typedef float3 real3;
typedef float4 real4;
#define REAL_MAX FLT_MAX
#define REAL_TINY 1e-30f
#define L_SQRT1(x) __builtin_sqrtf(x)
#endif

/* Functions that must be inlined (PoCL defines `inline` away). CLBOX_OCLGRIND (set by the Oclgrind
 * tests): Oclgrind's interpreter knows neither the noalias scope markers that forced inlining of
 * functions with restrict pointers leaves even at -O0, nor the LLVM min/max/abs/floor/sqrt
 * intrinsics, so there functions stay ordinary and the lane helpers use the OpenCL builtins. */
#ifdef CLBOX_OCLGRIND
#define CLBOX_FN static
#undef L_SQRT1
#define L_SQRT1(x) sqrt(x)
#else
#define CLBOX_FN static __attribute__((always_inline))
#endif

#ifndef CLBOX_W
#define CLBOX_W 1
#endif

#if CLBOX_W == 1
typedef real lane_t;
typedef int mask_t;
#define L_ANY(m) ((m) != 0)
#define L_SQRT(x) L_SQRT1(x)
/* Transcendental functions: PoCL's scalar exp, log and atan2 differ from its vector ones in the last
 * bit for up to ~10% of inputs, while its 4-, 8- and 16-wide versions agree bit for bit; the scalar
 * build therefore calls the 4-wide versions, so scalar and packet builds give the same bits. */
#define CLBOX_VIA4(name, f) CLBOX_FN real name(real x) { real4 v = f((real4)(x)); return v.x; }
CLBOX_VIA4(clbox_exp1, exp)
CLBOX_VIA4(clbox_log1, log)
CLBOX_VIA4(clbox_log2_1, log2)
CLBOX_VIA4(clbox_log1p1, log1p)
CLBOX_VIA4(clbox_cos1, cos)
CLBOX_VIA4(clbox_sin1, sin)
CLBOX_VIA4(clbox_tan1, tan)
CLBOX_FN real clbox_atan21(real y, real x) { real4 v = atan2((real4)(y), (real4)(x)); return v.x; }
CLBOX_FN real clbox_pow1(real x, real y) { real4 v = pow((real4)(x), (real4)(y)); return v.x; }
#define L_EXP(x) clbox_exp1(x)
#define L_LOG(x) clbox_log1(x)
#define L_LOG2(x) clbox_log2_1(x)
#define L_LOG1P(x) clbox_log1p1(x)
#define L_COS(x) clbox_cos1(x)
#define L_SIN(x) clbox_sin1(x)
#define L_TAN(x) clbox_tan1(x)
#define L_ATAN2(y, x) clbox_atan21((y), (x))
#define L_POW(x, y) clbox_pow1((x), (y))
#define L_LANE(v, k) (v)
#define L_SETLANE(v, k, x) ((v) = (x))
#define L_HSUM(v) (v)
#else
/* The lane and mask types of an n-wide packet build. */
#ifdef CLBOX_DOUBLE
#define CLBOX_LANE_TYPES(n) typedef double##n lane_t; typedef long##n mask_t;
#else
#define CLBOX_LANE_TYPES(n) typedef float##n lane_t; typedef int##n mask_t;
#endif
/* Per-lane correctly rounded square roots, written out lane by lane: the SLP vectorizer turns each
 * group into one vsqrtps/vsqrtpd (a vector sqrt() would be a library call, see above). */
#define CLBOX_SQRT4_(T, v) (T)(L_SQRT1(v.s0), L_SQRT1(v.s1), L_SQRT1(v.s2), L_SQRT1(v.s3))
#define CLBOX_SQRT8_(T, v) (T)(L_SQRT1(v.s0), L_SQRT1(v.s1), L_SQRT1(v.s2), L_SQRT1(v.s3), \
                               L_SQRT1(v.s4), L_SQRT1(v.s5), L_SQRT1(v.s6), L_SQRT1(v.s7))
#define CLBOX_SQRT16_(T, v) (T)(L_SQRT1(v.s0), L_SQRT1(v.s1), L_SQRT1(v.s2), L_SQRT1(v.s3), \
                                L_SQRT1(v.s4), L_SQRT1(v.s5), L_SQRT1(v.s6), L_SQRT1(v.s7), \
                                L_SQRT1(v.s8), L_SQRT1(v.s9), L_SQRT1(v.sa), L_SQRT1(v.sb), \
                                L_SQRT1(v.sc), L_SQRT1(v.sd), L_SQRT1(v.se), L_SQRT1(v.sf))
#if CLBOX_W == 4
CLBOX_LANE_TYPES(4)
CLBOX_FN lane_t L_SQRT(lane_t v) { return CLBOX_SQRT4_(lane_t, v); }
#elif CLBOX_W == 8
CLBOX_LANE_TYPES(8)
CLBOX_FN lane_t L_SQRT(lane_t v) { return CLBOX_SQRT8_(lane_t, v); }
#elif CLBOX_W == 16
CLBOX_LANE_TYPES(16)
CLBOX_FN lane_t L_SQRT(lane_t v) { return CLBOX_SQRT16_(lane_t, v); }
#elif CLBOX_W == 32 && !defined(CLBOX_DOUBLE)
/* Two 16-lane halves: LLVM interleaves their independent dependency chains (the fold loop is
 * latency-bound), with the same per-lane arithmetic. Library functions run on the two halves. */
typedef float lane_t __attribute__((ext_vector_type(32)));
typedef int mask_t __attribute__((ext_vector_type(32)));
CLBOX_FN float16 clbox_sqrt16(float16 v) { return CLBOX_SQRT16_(float16, v); }
CLBOX_FN lane_t L_SQRT(lane_t v) { return (lane_t)(clbox_sqrt16(v.lo), clbox_sqrt16(v.hi)); }
#define CLBOX_HALVES1(name, f) CLBOX_FN lane_t name(lane_t x) { return (lane_t)(f(x.lo), f(x.hi)); }
#define CLBOX_HALVES2(name, f) CLBOX_FN lane_t name(lane_t x, lane_t y) { return (lane_t)(f(x.lo, y.lo), f(x.hi, y.hi)); }
CLBOX_HALVES1(clbox_exp32, exp)
CLBOX_HALVES1(clbox_log32, log)
CLBOX_HALVES1(clbox_log2_32, log2)
CLBOX_HALVES1(clbox_log1p32, log1p)
CLBOX_HALVES1(clbox_cos32, cos)
CLBOX_HALVES1(clbox_sin32, sin)
CLBOX_HALVES1(clbox_tan32, tan)
CLBOX_HALVES2(clbox_atan2_32, atan2)
CLBOX_HALVES2(clbox_pow32, pow)
#else
#error "CLBOX_W must be 1, 4, 8 or 16 (or 32 in float)"
#endif
#define L_ANY(m) (__builtin_reduce_or(m) != 0)
#if CLBOX_W == 32
#define L_EXP(x) clbox_exp32(x)
#define L_LOG(x) clbox_log32(x)
#define L_LOG2(x) clbox_log2_32(x)
#define L_LOG1P(x) clbox_log1p32(x)
#define L_COS(x) clbox_cos32(x)
#define L_SIN(x) clbox_sin32(x)
#define L_TAN(x) clbox_tan32(x)
#define L_ATAN2(y, x) clbox_atan2_32((y), (x))
#define L_POW(x, y) clbox_pow32((x), (y))
#else
#define L_EXP(x) exp(x)
#define L_LOG(x) log(x)
#define L_LOG2(x) log2(x)
#define L_LOG1P(x) log1p(x)
#define L_COS(x) cos(x)
#define L_SIN(x) sin(x)
#define L_TAN(x) tan(x)
#define L_ATAN2(y, x) atan2((y), (x))
#if defined(CLBOX_DOUBLE) && CLBOX_W == 8
/* PoCL 3.0's double8/double16 pow returns wrong values in lanes beside a zero base; double4 is right. */
CLBOX_FN lane_t L_POW(lane_t x, lane_t y) { return (lane_t)(pow(x.lo, y.lo), pow(x.hi, y.hi)); }
#elif defined(CLBOX_DOUBLE) && CLBOX_W == 16
CLBOX_FN lane_t L_POW(lane_t x, lane_t y) {
    return (lane_t)(pow(x.lo.lo, y.lo.lo), pow(x.lo.hi, y.lo.hi), pow(x.hi.lo, y.hi.lo), pow(x.hi.hi, y.hi.hi));
}
#else
#define L_POW(x, y) pow((x), (y))
#endif
#endif /* CLBOX_W == 32 */
#define L_LANE(v, k) ((v)[k])
#define L_SETLANE(v, k, x) ((v)[k] = (x))
#define L_HSUM(v) clbox_hsum_lanes(v)
#endif

/* Lane helpers (scalar and packet builds alike). L_MAX/L_MIN have fmax/fmin semantics (a NaN operand
 * is ignored); L_CLAMP is OpenCL's clamp, fmin(fmax(x, lo), hi). */
#define L(x) ((lane_t)(x))
/* Lanes from a private array of CLBOX_W values (`real`, or what `v` holds), in one load: a loop of
 * L_SETLANE at a variable lane stores the vector, writes the lane and reloads it, a store-forwarding stall
 * a lane (perf put most of the adaptive kernel's own time in such loops: docs/performance.md, "Lanes
 * loaded, not inserted"). */
#define L_LOAD(v, arr) __builtin_memcpy(&(v), (arr), sizeof(v))
#define L_SEL(m, a, b) ((m) ? (a) : (b))
#define L_ABS(x) __builtin_elementwise_abs(x)
#define L_MAX(a, b) __builtin_elementwise_max((a), (b))
#define L_MIN(a, b) __builtin_elementwise_min((a), (b))
#define L_CLAMP(x, lo, hi) L_MIN(L_MAX((x), (lo)), (hi))
/* Single-instruction max/min (vmaxps/vminps) for values that are never NaN where it matters (the fold
 * loop's own arithmetic); with a NaN operand they return the second operand. */
#define L_FMAX(a, b) ((a) > (b) ? (a) : (b))
#define L_FMIN(a, b) ((a) < (b) ? (a) : (b))
#define L_FLOOR(x) __builtin_elementwise_floor(x)
#ifdef CLBOX_OCLGRIND /* the same semantics through OpenCL builtins Oclgrind can interpret */
#undef L_ABS
#undef L_MAX
#undef L_MIN
#undef L_FLOOR
#if CLBOX_W > 1
#undef L_ANY
#define L_ANY(m) any(m) /* masks are all-ones or zero, so the sign bit is the lane */
#endif
#define L_ABS(x) fabs(x)
#define L_MAX(a, b) fmax((a), (b))
#define L_MIN(a, b) fmin((a), (b))
#define L_FLOOR(x) floor(x)
#endif
#define L_MIX(a, b, t) ((a) + ((b) - (a)) * (t))
#define L_ISFINITE(x) (L_ABS(x) <= (lane_t)(REAL_MAX))
#if CLBOX_W > 1
static real clbox_hsum_lanes(lane_t v) {
    real s = 0;
    for (int k = 0; k < CLBOX_W; k++) s += v[k];
    return s;
}
#endif
#define MASK_TRUE ((mask_t)(-1))
#define MASK_FALSE ((mask_t)(0))
/* A mask_t holding whole numbers (a counter) as lanes of reals. */
#if CLBOX_W == 1
#define CLBOX_MASK_TO_LANE(m) ((real)(m))
#else
#define CLBOX_MASK_TO_LANE(m) __builtin_convertvector((m), lane_t)
#endif

#ifndef CLBOX_DIM
#error "CLBOX_DIM must be defined before clbox_common.h"
#endif

/* ---- points: vec_t, a struct of CLBOX_DIM lanes -------------------------------------------------- */
#if CLBOX_DIM == 2
typedef struct { lane_t x, y; } vec_t;
#define CLBOX_VMAP(E) { vec_t r_; r_.x = E(x); r_.y = E(y); return r_; }
#define CLBOX_VSUM(E) (E(x) + E(y))
#define CLBOX_VMAX(E) L_MAX(E(x), E(y))
CLBOX_FN vec_t v_make(lane_t x, lane_t y) { vec_t r; r.x = x; r.y = y; return r; }
#elif CLBOX_DIM == 3
typedef struct { lane_t x, y, z; } vec_t;
#define CLBOX_VMAP(E) { vec_t r_; r_.x = E(x); r_.y = E(y); r_.z = E(z); return r_; }
#define CLBOX_VSUM(E) (E(x) + E(y) + E(z))
#define CLBOX_VMAX(E) L_MAX(L_MAX(E(x), E(y)), E(z))
CLBOX_FN vec_t v_make(lane_t x, lane_t y, lane_t z) { vec_t r; r.x = x; r.y = y; r.z = z; return r; }
#elif CLBOX_DIM == 4
typedef struct { lane_t x, y, z, w; } vec_t;
#define CLBOX_VMAP(E) { vec_t r_; r_.x = E(x); r_.y = E(y); r_.z = E(z); r_.w = E(w); return r_; }
#define CLBOX_VSUM(E) (E(x) + E(y) + E(z) + E(w))
#define CLBOX_VMAX(E) L_MAX(L_MAX(E(x), E(y)), L_MAX(E(z), E(w)))
CLBOX_FN vec_t v_make(lane_t x, lane_t y, lane_t z, lane_t w) { vec_t r; r.x = x; r.y = y; r.z = z; r.w = w; return r; }
#else
#error "CLBOX_DIM must be 2, 3 or 4"
#endif

#define E_(c) s
CLBOX_FN vec_t v_splat(lane_t s) CLBOX_VMAP(E_)
#undef E_
#define E_(c) a.c + b.c
CLBOX_FN vec_t v_add(vec_t a, vec_t b) CLBOX_VMAP(E_)
#undef E_
#define E_(c) a.c - b.c
CLBOX_FN vec_t v_sub(vec_t a, vec_t b) CLBOX_VMAP(E_)
#undef E_
#define E_(c) a.c * b.c
CLBOX_FN vec_t v_mul(vec_t a, vec_t b) CLBOX_VMAP(E_)
#undef E_
#define E_(c) a.c / b.c
CLBOX_FN vec_t v_div(vec_t a, vec_t b) CLBOX_VMAP(E_)
#undef E_
#define E_(c) a.c * s
CLBOX_FN vec_t v_muls(vec_t a, lane_t s) CLBOX_VMAP(E_)
#undef E_
#define E_(c) a.c * s + b.c
CLBOX_FN vec_t v_fmas(vec_t a, lane_t s, vec_t b) CLBOX_VMAP(E_) /* a*s + b in one expression (FMA) */
#undef E_
#define E_(c) a.c / s
CLBOX_FN vec_t v_divs(vec_t a, lane_t s) CLBOX_VMAP(E_)
#undef E_
#define E_(c) L_ABS(a.c)
CLBOX_FN vec_t v_abs(vec_t a) CLBOX_VMAP(E_)
#undef E_
#define E_(c) L_POW(a.c, e)
CLBOX_FN vec_t v_pow(vec_t a, lane_t e) CLBOX_VMAP(E_)
#undef E_
#define E_(c) L_SEL(m, a.c, b.c)
CLBOX_FN vec_t v_sel(mask_t m, vec_t a, vec_t b) CLBOX_VMAP(E_)
#undef E_
#define E_(c) (a.c * b.c)
CLBOX_FN lane_t v_dot(vec_t a, vec_t b) { return CLBOX_VSUM(E_); }
#undef E_
#define E_(c) a.c
CLBOX_FN lane_t v_hmax(vec_t a) { return CLBOX_VMAX(E_); }
CLBOX_FN lane_t v_hsum(vec_t a) { return CLBOX_VSUM(E_); }
#undef E_
CLBOX_FN lane_t v_len(vec_t a) { return L_SQRT(v_dot(a, a)); }

/* The +x axis (the direction read for the zero vector). */
CLBOX_FN vec_t v_ex(void) {
    vec_t r = v_splat(L(0));
    r.x = L(1);
    return r;
}

#endif
