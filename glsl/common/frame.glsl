// The per-frame constants every render kernel reads: camera, filters, sizes, background.
// Mirrors `persona_kernels::FrameParams` (scalar layout, 4-byte fields).
// Most feature channels a Gaussian carries.
const uint MAX_CHANNELS = 16u;
struct Frame {
    float rot[9];        // world-to-camera rotation, row-major
    float trans[3];      // world-to-camera translation
    float fx, fy, cx, cy;
    float filter2d;      // px^2 added to the projected covariance
    uint compensation;   // 1: Mip-Splatting opacity compensation
    float filter3d;      // world-space variance of the optional 3D filter (0: off)
    float near;          // Gaussians with camera z <= near are dropped
    uint width, height, tiles_x, tiles_y;
    uint n_gaussians, channels, isect_capacity, _pad0;
    float background[MAX_CHANNELS];
};
layout(buffer_reference, scalar, buffer_reference_align = 4) readonly buffer FrameIn { Frame f; };

const uint TILE = 16u;
