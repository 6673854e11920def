// A loss reads K channels of a rendered image: element (p, k) is at p * stride + offset + k.
// Targets are packed [H,W,K]; the cotangent of the image has the image's own layout.
struct ImageView {
    uint stride;   // values per pixel in the image buffer
    uint offset;   // first channel
    uint channels; // K
    uint pixels;   // H * W
};
