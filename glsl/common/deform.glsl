// Shared sizes of the deformation network's kernels.
const uint MAX_HIDDEN = 128u;
// Most hidden layers (deform_mlp: the first plus one uniform buffer each for up to three more).
const uint MAX_LAYERS = 4u;
