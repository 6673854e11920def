// Shared sizes of the deformation network's kernels.
const uint MAX_HIDDEN = 128u;
