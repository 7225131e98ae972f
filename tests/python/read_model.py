"""numpy-only reader of a scanbooth model file (docs/model-format.md).

Usage: python3 read_model.py FILE  -> prints JSON {encoding, metadata_keys,
arrays: {name: {dtype, shape, sum}}} for tests/model_file.rs to compare.
       python3 read_model.py FILE --model  -> also "model": a statistical
model's summary (docs/model-format.md, "Statistical model"): components,
feature dimension, explained variance from the arrays, skin-weight count,
and the mean body's height for vertex models (tests/model_build.rs).
"""
import json, struct, sys, zlib
import numpy as np

DTYPES = {"f16": "<f2", "f32": "<f4", "f64": "<f8", "u32": "<u4", "i32": "<i4", "u8": "u1"}

def read_model(path):
    b = open(path, "rb").read()
    if b[:8] != b"SBMODEL\0":
        raise ValueError(f"{path}: not a scanbooth model file")
    version, header_len, file_len = struct.unpack_from("<IIQ", b, 8)
    if version != 1:
        raise ValueError(f"{path}: unsupported format version {version}")
    if file_len != len(b) or zlib.crc32(b[:-4]) != struct.unpack_from("<I", b, len(b) - 4)[0]:
        raise ValueError(f"{path}: truncated or corrupt (CRC-32 mismatch)")
    header = json.loads(b[24:24 + header_len])
    arrays = {}
    for a in header["arrays"]:
        dt = np.dtype(DTYPES[a["dtype"]])
        n = a["length"] // dt.itemsize
        arrays[a["name"]] = np.frombuffer(b, dt, n, a["offset"]).reshape(a["shape"])
    return header, arrays

if __name__ == "__main__":
    header, arrays = read_model(sys.argv[1])
    def total(v):  # None for sums that are not finite (JSON has no NaN)
        s = float(v.astype(np.float64).sum())
        return s if np.isfinite(s) else None
    out = {
        "encoding": header["encoding"],
        "metadata_keys": sorted(header["metadata"]),
        "arrays": {k: {"dtype": str(v.dtype), "shape": list(v.shape),
                       "sum": total(v)} for k, v in arrays.items()},
    }
    if "--model" in sys.argv[2:]:
        mean = arrays["pca_mean"]
        comps = arrays["pca_components"]
        var = arrays["pca_variances"]
        if comps.shape != (len(var), len(mean)):
            raise ValueError(f"{sys.argv[1]}: pca_components shape {comps.shape}")
        summary = {
            "components": int(len(var)),
            "feature_dim": int(len(mean)),
            "explained_variance": float(var.sum() / arrays["pca_total_variance"]),
            "skin_weights": int(len(arrays["skin_weight_value"])) if "skin_weight_value" in arrays else 0,
            "vertices": int(arrays["template_positions"].shape[0]),
            "triangles": int(arrays["template_triangles"].shape[0]),
        }
        if header["encoding"] == "vertex":
            body = mean.reshape(-1, 3)
            summary["mean_height_m"] = float(body[:, 1].max() - body[:, 1].min())
        out["model"] = summary
    print(json.dumps(out))
