// Shared sizes of the deformation network's kernels.
const uint MAX_HIDDEN = 128u;
// Most hidden layers (deform_mlp: the first plus one uniform buffer each for up to three more).
const uint MAX_LAYERS = 4u;
// deform_dense's weights: at most MAX_HIDDEN rows of at most MAX_HIDDEN inputs as vec4s (64 KiB,
// the uniform range every device allows), then the biases (MAX_HIDDEN / 4 vec4s) in a second
// range; both multiples of 256 bytes (any device's uniform offset alignment).
const uint DENSE_W_VEC4 = 4096u;
// deform_norm's Misc block, vec4s: per hidden layer gamma and beta (H/4 each), then the output
// layer's weights (3 H/4) and bias (one). (The hidden biases are in deform_dense's ranges.)
const uint MISC_VEC4 = 1600u;
