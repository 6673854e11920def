// Layout of the deformation network's packed parameter buffer (`DeformNet::pack` on the host),
// after the first layer (which deform_triplane and deform_pose apply):
//   [GroupNorm gamma, beta] for hidden layers 0..L-1   2 L H
//   [W_l (H x H), b_l (H)] for hidden layers 1..L-1    (L - 1)(H H + H)
//   [W_out (3 x H), b_out (3)]                         3 H + 3
const uint MAX_HIDDEN = 128u;
const uint GN_GROUPS = 4u;
uint gn_gamma_at(uint l, uint H) { return 2u * l * H; }
uint gn_beta_at(uint l, uint H) { return 2u * l * H + H; }
uint hidden_w_at(uint l, uint H, uint L) { return 2u * L * H + (l - 1u) * (H * H + H); }
uint out_w_at(uint H, uint L) { return 2u * L * H + (L - 1u) * (H * H + H); }
