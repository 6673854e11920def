// Row i of an [N,3] f32 array read through a texel view: one vec3 texel where the view holds
// vec3s (VEC3, the includer's constant: `Texels::features(buf, 3)` gives them where the device
// has R32G32B32 texels), else three float texels.
vec3 fetch3(textureBuffer t, uint i) {
    if (VEC3) return texelFetch(t, int(i)).xyz;
    return vec3(texelFetch(t, int(3u * i)).x, texelFetch(t, int(3u * i + 1u)).x, texelFetch(t, int(3u * i + 2u)).x);
}
