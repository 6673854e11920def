// The register-tiled product shared by the dense kernels (conv_fwd, conv_bwd): a workgroup of
// 64 invocations computes a GEMM_M x GEMM_N tile of C = A B (A: [M,K] weights, B: [K,N] columns
// gathered on the fly); each invocation holds 16 rows x 8 columns (4 with GEMM_NARROW, for
// products of at most 64 rows). K advances GEMM_K at a time through shared memory, so each
// gathered value is loaded once per workgroup instead of once per row. The wide tile is the
// faster one on lavapipe, whose every shared or storage load is a loop over the lanes: there
// loads, not multiply-adds, bound the kernel, and 128 accumulators (spilled or not) amortise
// each vec4 load over 21 vec4 multiply-adds, against 8 for 4 x 8. A 1x1 convolution is a
// plain GEMM, so a dense layer (the deformation network's) can use the same tile.
//
// The including kernel requires GL_EXT_control_flow_attributes and defines
//   float gather_a(uint k, uint m)   // A[m, k]: zero outside [M, K]
//   void stage_b(uint k0)            // put_b(kk, B[k0 + kk, its column]) for kk < GEMM_K,
//                                    // zero outside; each invocation stages one column
// and calls gemm_tile(K, m0) with uniform control flow. Staging walks k incrementally
// because integer division per element would cost more than the multiply-adds.
#ifdef GEMM_NARROW
const uint GEMM_M = 32u;  // rows (output channels) per workgroup
#else
const uint GEMM_M = 128u;
#endif
const uint GEMM_N = 64u;  // columns (pixels) per workgroup
const uint GEMM_K = 16u;  // depth per shared-memory stage
const uint GEMM_QUADS = GEMM_M / 32u; // vec4s of rows per invocation

shared vec4 gemm_a[GEMM_K * GEMM_M / 4u]; // [GEMM_K][GEMM_M]
shared vec4 gemm_b[GEMM_K * GEMM_N / 4u]; // [GEMM_K][GEMM_N]

float gather_a(uint k, uint m);
void stage_b(uint k0);

void put_b(uint kk, float v) {
    uint t = gl_LocalInvocationID.x;
    gemm_b[(kk * GEMM_N + t) / 4u][t % 4u] = v;
}

// gemm_acc[GEMM_QUADS * j + h][r]: row 4 * (GEMM_QUADS * (local % 8) + h) + r, column
// 8 * (local / 8) + j of the tile.
vec4 gemm_acc[8u * GEMM_QUADS];

// The accumulator of row q (< 4 * GEMM_QUADS) and column j (< 8) of this invocation.
float gemm_value(uint j, uint q) {
    return gemm_acc[GEMM_QUADS * j + q / 4u][q % 4u];
}

// First row and column of this invocation's part of the tile.
uint gemm_row0() { return 4u * GEMM_QUADS * (gl_LocalInvocationID.x % 8u); }
uint gemm_col0() { return 8u * (gl_LocalInvocationID.x / 8u); }

void gemm_tile(uint K, uint m0) {
    uint t = gl_LocalInvocationID.x;
    uint tr = t % 8u, tc = t / 8u;
    [[unroll]] for (uint j = 0u; j < 8u * GEMM_QUADS; j++) gemm_acc[j] = vec4(0.0);
    for (uint k0 = 0u; k0 < K; k0 += GEMM_K) {
        barrier();
        // A: GEMM_K x GEMM_M values over 64 invocations; B: this invocation's column.
        [[unroll]] for (uint j = 0u; j < GEMM_K * GEMM_M / 64u; j++) {
            uint e = j * 64u + t;
            uint kk = e / GEMM_M, m = e % GEMM_M;
            gemm_a[(kk * GEMM_M + m) / 4u][m % 4u] = gather_a(k0 + kk, m0 + m);
        }
        stage_b(k0);
        barrier();
        [[unroll]] for (uint kk = 0u; kk < GEMM_K; kk++) {
            vec4 a[GEMM_QUADS];
            [[unroll]] for (uint h = 0u; h < GEMM_QUADS; h++) a[h] = gemm_a[kk * (GEMM_M / 4u) + GEMM_QUADS * tr + h];
            vec4 b0 = gemm_b[kk * (GEMM_N / 4u) + 2u * tc];
            vec4 b1 = gemm_b[kk * (GEMM_N / 4u) + 2u * tc + 1u];
            [[unroll]] for (uint j = 0u; j < 4u; j++) {
                [[unroll]] for (uint h = 0u; h < GEMM_QUADS; h++) {
                    gemm_acc[GEMM_QUADS * j + h] = fma(a[h], vec4(b0[j]), gemm_acc[GEMM_QUADS * j + h]);
                    gemm_acc[GEMM_QUADS * (j + 4u) + h] = fma(a[h], vec4(b1[j]), gemm_acc[GEMM_QUADS * (j + 4u) + h]);
                }
            }
        }
    }
}
