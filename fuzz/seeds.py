#!/usr/bin/env python3
"""Writes the fuzzers' seed corpus (fuzz/corpus/<target>/): small valid files of each format the
readers accept, with the dtypes and optional entries real files carry. Standard library only."""
import io, json, math, os, struct, zipfile

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "corpus")


def npy(dtype, shape, values):
    """One .npy (version 1.0) of `values` (flat) in `dtype` ('<f4', '<f8', '<i4', '<i8', '|b1', '<U6')."""
    header = "{'descr': '%s', 'fortran_order': False, 'shape': (%s), }" % (dtype, "".join(f"{d}," for d in shape))
    header += " " * ((64 - (10 + len(header) + 1) % 64) % 64) + "\n"
    out = b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode()
    if dtype.startswith("<U"):
        n = int(dtype[2:])
        for v in values:
            out += v.ljust(n, "\0").encode("utf-32-le")
    else:
        fmt = {"<f4": "f", "<f8": "d", "<i4": "i", "<i8": "q", "|b1": "?", "|u1": "B"}[dtype]
        out += struct.pack("<%d%s" % (len(values), fmt), *values)
    return out


def npz(path, arrays, deflate=True):
    b = io.BytesIO()
    with zipfile.ZipFile(b, "w", zipfile.ZIP_DEFLATED if deflate else zipfile.ZIP_STORED) as z:
        for k, (dtype, shape, values) in arrays.items():
            z.writestr(k + ".npy", npy(dtype, shape, values))
    write(path, b.getvalue())


def write(path, data):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())


def seq(n, scale=0.1):
    return [round(math.sin(i * 1.7) * scale, 6) for i in range(n)]


J = 55
# npz: every dtype the reader knows, a string entry (AMASS `gender`), stored and deflated.
npz(f"{ROOT}/npz/dtypes.npz", {"f4": ("<f4", [2, 3], seq(6)), "f8": ("<f8", [4], seq(4)), "i4": ("<i4", [3], [1, -2, 3]),
                                "i8": ("<i8", [], [7]), "b1": ("|b1", [2], [True, False]), "gender": ("<U6", [], ["female"])})
npz(f"{ROOT}/npz/stored.npz", {"x": ("<f8", [2, 2], seq(4))}, deflate=False)
write(f"{ROOT}/npz/one.npy", npy("<f4", [3], [1.0, 2.0, 3.0]))
# scene: the fixture schema with 4 Gaussians.
n = 4
npz(f"{ROOT}/scene/four.npz", {
    "means": ("<f4", [n, 3], [0.0, 0.0, 3.0, 0.2, 0.1, 3.5, -0.3, 0.2, 4.0, 0.1, -0.2, 2.5]),
    "sigmas": ("<f4", [n], [0.1, 0.2, 0.15, 0.05]), "colors": ("<f4", [n, 3], [0.9, 0.1, 0.1] * n),
    "opacities": ("<f4", [n], [0.9, 0.5, 0.7, 0.99]), "R": ("<f8", [3, 3], [1, 0, 0, 0, 1, 0, 0, 0, 1]),
    "t": ("<f8", [3], [0, 0, 0]), "fx": ("<f8", [], [40.0]), "fy": ("<f8", [], [40.0]), "cx": ("<f8", [], [16.0]),
    "cy": ("<f8", [], [12.0]), "filter2d": ("<f8", [], [0.1]), "width": ("<i8", [], [32]), "height": ("<i8", [], [24]),
    "compensation": ("<i8", [], [1]), "background": ("<f4", [3], [1.0, 1.0, 1.0])})
# smplx: a one-triangle body with 55 joints (chain), 10 shape components, UVs and hand means.
v = 3
kin = [-1] + list(range(J - 1))
npz(f"{ROOT}/smplx/triangle.npz", {
    "v_template": ("<f8", [v, 3], [0, 0, 0, 0.1, 0, 0, 0, 0.1, 0]), "f": ("<i4", [1, 3], [0, 1, 2]),
    "weights": ("<f8", [v, J], [1.0 if j == 0 else 0.0 for _ in range(v) for j in range(J)]),
    "J_regressor": ("<f8", [J, v], [1.0 / v] * (J * v)), "kintree_table": ("<i8", [2, J], kin + list(range(J))),
    "shapedirs": ("<f8", [v, 3, 10], seq(v * 30, 0.01)), "vt": ("<f8", [3, 2], [0, 0, 1, 0, 0, 1]), "ft": ("<i4", [1, 3], [0, 1, 2]),
    "hands_meanl": ("<f8", [45], seq(45)), "hands_meanr": ("<f8", [45], seq(45)), "gender": ("<U6", [], ["neutral"])})
# amass: SMPL-X and SMPL-H widths, with the entries AMASS files carry.
npz(f"{ROOT}/amass/smplx.npz", {"poses": ("<f8", [2, 165], seq(330)), "trans": ("<f8", [2, 3], seq(6)), "betas": ("<f8", [10], seq(10)),
                                 "mocap_framerate": ("<f8", [], [60.0]), "gender": ("<U6", [], ["male"])})
npz(f"{ROOT}/amass/smplh.npz", {"poses": ("<f4", [1, 156], seq(156)), "trans": ("<f4", [1, 3], seq(3))})
# motion_json: a PERSONA frame, with and without expression.
frame = {"root_pose": seq(3), "body_pose": seq(63), "jaw_pose": seq(3), "leye_pose": [0, 0, 0], "reye_pose": [0, 0, 0],
         "lhand_pose": seq(45), "rhand_pose": seq(45), "trans": [0.0, 0.1, 2.0]}
write(f"{ROOT}/motion_json/frame.json", json.dumps(frame))
write(f"{ROOT}/motion_json/expr.json", json.dumps({**frame, "expr": seq(50), "betas": seq(10)}))
# ply: two isotropic Gaussians with SH colour; one with 8-bit colour and a face element.
props = ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]
head = "ply\nformat binary_little_endian 1.0\nelement vertex 2\n" + "".join(f"property float {p}\n" for p in props) + "end_header\n"
body = b"".join(struct.pack("<17f", *[0.1 * i, 0, 2, 0, 0, 1, 0.5, 0.2, -0.1, 1.0, -3, -3, -3, 1, 0, 0, 0]) for i in range(2))
write(f"{ROOT}/ply/sh.ply", head.encode() + body)
head = ("ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty double x\nproperty double y\nproperty double z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\nproperty float opacity\nproperty float scale_0\n"
        "element face 0\nproperty list uchar int vertex_indices\nend_header\n")
write(f"{ROOT}/ply/rgb.ply", head.encode() + struct.pack("<3d3B2f", 0, 0, 2, 200, 100, 50, 0.5, -2.5))
# safetensors: two tensors and metadata, as avatar files hold them.
tensors = {"mean_offsets": [2, 3], "log_scales": [2]}
header, data, off = {}, b"", 0
for k, shape in tensors.items():
    cnt = math.prod(shape)
    header[k] = {"dtype": "F32", "shape": shape, "data_offsets": [off, off + 4 * cnt]}
    data += struct.pack("<%df" % cnt, *seq(cnt))
    off += 4 * cnt
header["__metadata__"] = {"format": "persona-avatar", "version": "1"}
text = json.dumps(header).encode()
text += b" " * ((8 - len(text) % 8) % 8)
write(f"{ROOT}/safetensors/two.safetensors", struct.pack("<Q", len(text)) + text + data)
print("seeds in", ROOT)
