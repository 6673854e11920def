// The register-tiled product shared by the dense kernels (conv_fwd, conv_bwd): a workgroup of
// 64 invocations computes a GEMM_M x GEMM_N tile of C = A B (A: [M,K] weights, B: [K,N] columns
// gathered on the fly); each invocation holds 4 rows x 8 columns (32 accumulators, the
// register budget of `peak_fma`). K advances GEMM_K at a time through shared memory, so each
// gathered value is loaded once per workgroup instead of once per row, and the inner loop is
// 8 vec4 multiply-adds per 3 vec4 loads. A 1x1 convolution is a plain GEMM, so a dense layer
// (the deformation network's) can use the same tile.
//
// The including kernel requires GL_EXT_control_flow_attributes and defines
//   float gather_a(uint k, uint m)   // A[m, k]: zero outside [M, K]
//   void stage_b(uint k0)            // put_b(kk, B[k0 + kk, its column]) for kk < GEMM_K,
//                                    // zero outside; each invocation stages one column
// and calls gemm_tile(K, m0) with uniform control flow. Staging walks k incrementally
// because integer division per element would cost more than the multiply-adds.
const uint GEMM_M = 32u;  // rows (output channels) per workgroup
const uint GEMM_N = 64u;  // columns (pixels) per workgroup
const uint GEMM_K = 16u;  // depth per shared-memory stage

shared vec4 gemm_a[GEMM_K * GEMM_M / 4u]; // [GEMM_K][GEMM_M]
shared vec4 gemm_b[GEMM_K * GEMM_N / 4u]; // [GEMM_K][GEMM_N]

float gather_a(uint k, uint m);
void stage_b(uint k0);

void put_b(uint kk, float v) {
    uint t = gl_LocalInvocationID.x;
    gemm_b[(kk * GEMM_N + t) / 4u][t % 4u] = v;
}

// acc[j][r]: row 4 * (local % 8) + r, column 8 * (local / 8) + j of the tile.
vec4 gemm_acc[8];

void gemm_tile(uint K, uint m0) {
    uint t = gl_LocalInvocationID.x;
    uint tr = t % 8u, tc = t / 8u;
    [[unroll]] for (uint j = 0u; j < 8u; j++) gemm_acc[j] = vec4(0.0);
    for (uint k0 = 0u; k0 < K; k0 += GEMM_K) {
        barrier();
        // A: 512 values, 8 per invocation; B: this invocation's column, GEMM_K rows.
        [[unroll]] for (uint j = 0u; j < 8u; j++) {
            uint e = j * 64u + t;
            uint kk = e / GEMM_M, m = e % GEMM_M;
            gemm_a[(kk * GEMM_M + m) / 4u][m % 4u] = gather_a(k0 + kk, m0 + m);
        }
        stage_b(k0);
        barrier();
        [[unroll]] for (uint kk = 0u; kk < GEMM_K; kk++) {
            vec4 a = gemm_a[kk * (GEMM_M / 4u) + tr];
            vec4 b0 = gemm_b[kk * (GEMM_N / 4u) + 2u * tc];
            vec4 b1 = gemm_b[kk * (GEMM_N / 4u) + 2u * tc + 1u];
            gemm_acc[0] = fma(a, vec4(b0.x), gemm_acc[0]);
            gemm_acc[1] = fma(a, vec4(b0.y), gemm_acc[1]);
            gemm_acc[2] = fma(a, vec4(b0.z), gemm_acc[2]);
            gemm_acc[3] = fma(a, vec4(b0.w), gemm_acc[3]);
            gemm_acc[4] = fma(a, vec4(b1.x), gemm_acc[4]);
            gemm_acc[5] = fma(a, vec4(b1.y), gemm_acc[5]);
            gemm_acc[6] = fma(a, vec4(b1.z), gemm_acc[6]);
            gemm_acc[7] = fma(a, vec4(b1.w), gemm_acc[7]);
        }
    }
}
