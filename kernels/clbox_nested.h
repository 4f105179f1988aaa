/* The nested stratified samples of adaptive renders (render.noise > 0): every pixel's samples extend
 * one pattern, so a pixel that stops after any power of two of samples holds a stratified set.
 *
 * Sample j's sub-pixel position is point j of the first two dimensions of Sobol's sequence, a
 * (0, 2)-sequence in base 2 (dimension 0 the bit-reversed index, dimension 1 the same index through the
 * Pascal matrix mod 2): every aligned block of 2^m of its points has one point in each of the 2^m
 * elementary intervals of each shape (for m = 2k: the 2^k x 2^k strata, once each). Each pixel scrambles
 * the two dimensions by its own nested uniform (Owen) scramble, which keeps that property and makes the
 * pixel's estimate unbiased; the scramble is hash based (Laine and Karras' idea, as Burley's "Practical
 * hash-based Owen scrambling", 2020): in the bit-reversed domain any chain of additions, multiplications
 * by odd numbers and x ^= x * even changes a bit by the bits below it only, so the digit at every level is
 * flipped by a function of the digits above it, which is what a nested scramble is.
 * The lens point is the same (0, 2)-sequence at a shuffled index (an Owen scramble of the index bits,
 * which maps every aligned block of 2^m indices onto another one), so a pixel's lens samples are
 * stratified too and not tied to its positions; the time stratum is the same for every pixel (a
 * packet's lanes that take the same sample share their parameter set): every run of nt samples takes
 * each of the nt strata once, in a shuffled order.
 * The positions take the top 24 bits (exact in float). Checked: tests/test_nested_samples.py. */
#ifndef CLBOX_NESTED_H
#define CLBOX_NESTED_H

/* 32-bit words, one per lane: every function below works lane-wise (integer arithmetic is exact, so
 * every build gives the same bits). */
#if CLBOX_W == 1
typedef uint ulane_t;
#define U_TO_REAL(x) ((real)(x))
#define CLBOX_TO_U(x) ((uint)(x))
#define CLBOX_UMIN(a, b) min((a), (b))
#else
typedef uint ulane_t __attribute__((ext_vector_type(CLBOX_W)));
#define U_TO_REAL(x) __builtin_convertvector((x), lane_t)
#define CLBOX_TO_U(x) __builtin_convertvector((x), ulane_t)  /* whole numbers held in lanes */
#define CLBOX_UMIN(a, b) ((a) < (ulane_t)(b) ? (a) : (ulane_t)(b))  /* lane-wise (OpenCL's vector select) */
#endif

CLBOX_FN ulane_t clbox_reverse_bits(ulane_t x) {
    x = ((x >> 1) & 0x55555555u) | ((x & 0x55555555u) << 1);
    x = ((x >> 2) & 0x33333333u) | ((x & 0x33333333u) << 2);
    x = ((x >> 4) & 0x0f0f0f0fu) | ((x & 0x0f0f0f0fu) << 4);
    x = ((x >> 8) & 0x00ff00ffu) | ((x & 0x00ff00ffu) << 8);
    return (x >> 16) | (x << 16);
}

/* A bijection of 32-bit words in which bit i depends on bits 0..i only (and on the seed): in the
 * bit-reversed domain, a nested uniform scramble. */
CLBOX_FN ulane_t clbox_scramble_up(ulane_t x, ulane_t seed) {
    x ^= seed;
    x += (seed >> 7) ^ (seed << 9);
    x ^= x * 0xa3e1c4b6u;
    x *= (seed >> 1) | 0x10001u;
    x ^= x * 0x5c9a3f12u;
    x += (seed >> 13) * 0x9e3779b9u;
    x ^= x * 0x2d8b7e94u;
    x ^= x * 0x97f1c32au;
    return x;
}

/* The Owen scramble of a point of [0, 1) held as a 32-bit binary fraction. */
CLBOX_FN ulane_t clbox_owen(ulane_t v, ulane_t seed) {
    return clbox_reverse_bits(clbox_scramble_up(clbox_reverse_bits(v), seed));
}

/* Point j of Sobol's dimension 1 as a 32-bit fraction (direction numbers v_0 = 2^31, v_{i+1} = v_i ^ v_i / 2);
 * `bits`: how many low bits of j may be set. */
CLBOX_FN ulane_t clbox_sobol1(ulane_t j, int bits) {
    ulane_t x = (ulane_t)(0u);
    uint v = 0x80000000u;
    for (int b = 0; b < bits; b++, v ^= v >> 1)
        x ^= (ulane_t)(v) & ((ulane_t)(0u) - ((j >> b) & 1u));
    return x;
}

/* A 32-bit fraction to [0, 1): its top 24 bits. */
CLBOX_FN lane_t clbox_unit24(ulane_t x) {
    return U_TO_REAL(x >> 8) * (real)(1.0 / 16777216.0);
}

/* A pixel's seed for one of its sequences (the 32-bit hash clbox_pixel_hash keeps 24 bits of). */
CLBOX_FN ulane_t clbox_pixel_seed(ulane_t x, ulane_t y, uint salt) {
    ulane_t h = (x * 0x8da6b343u) ^ (y * 0xd8163841u) ^ (salt * 0xcb1ab31fu);
    CLBOX_MIX32(h);
    return h;
}

/* The seeds of each lane's pixel's sequences. */
typedef struct { ulane_t x, y, lens, lu, lv; } clbox_nested_seeds_t;

CLBOX_FN clbox_nested_seeds_t clbox_nested_seeds(ulane_t px, ulane_t py) {
    const clbox_nested_seeds_t s = {clbox_pixel_seed(px, py, 11u), clbox_pixel_seed(px, py, 12u),
                                    clbox_pixel_seed(px, py, 13u), clbox_pixel_seed(px, py, 14u),
                                    clbox_pixel_seed(px, py, 15u)};
    return s;
}

/* Sample j (< 2^bits) of each lane's pixel: sub-pixel offset (ox, oy) and, if `lens`, lens point (uk, vk) in
 * [0, 1) (else 0: a pinhole camera has no use for it, and it is half the work). The lens index is shuffled
 * by an Owen scramble of the index bits, which maps every aligned block of 2^m indices onto another
 * aligned block of 2^m. */
CLBOX_FN void clbox_nested_point(ulane_t j, int bits, const clbox_nested_seeds_t *s, int lens, lane_t *ox, lane_t *oy,
                                 lane_t *uk, lane_t *vk) {
    /* dimension 0 is reverse(j): its scramble is reverse(scramble_up(j)) */
    *ox = clbox_unit24(clbox_reverse_bits(clbox_scramble_up(j, s->x)));
    *oy = clbox_unit24(clbox_owen(clbox_sobol1(j, bits), s->y));
    *uk = *vk = L(0);
    if (!lens) return;
    const ulane_t jl = clbox_owen(j, s->lens);
    *uk = clbox_unit24(clbox_reverse_bits(clbox_scramble_up(jl, s->lu)));
    *vk = clbox_unit24(clbox_owen(clbox_sobol1(jl, 32), s->lv));
}

/* A scalar hash of two words (the mixing of clbox_pixel_seed). */
CLBOX_FN uint clbox_hash2(uint a, uint b) {
    uint h = a * 0x8da6b343u ^ b * 0xd8163841u ^ 0x5bd1e995u;
    CLBOX_MIX32(h);
    return h;
}

/* Sample j's time stratum of nt, the same for every pixel: each run of nt samples from a multiple of nt
 * takes every stratum once, in an order of its own (the ranks of nt hashes of the run and the place), so
 * a pixel's first nt samples see the whole shutter and its times are not tied to its positions. */
CLBOX_FN int clbox_nested_time(uint j, int nt) {
    if (nt <= 1) return 0;
    const uint run = j / (uint)nt, r = j % (uint)nt, key = clbox_hash2(run, r);
    int rank = 0;
    for (uint i = 0; i < (uint)nt; i++) {
        const uint k = clbox_hash2(run, i);
        rank += (k < key) || (k == key && i < r);
    }
    return rank;
}

#endif
