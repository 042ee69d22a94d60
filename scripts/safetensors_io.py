"""Reading and writing `safetensors` files without numpy: the helpers of scripts/add_obs_integral.py
and scripts/put_actor.py. A file is an 8-byte little-endian header length, a JSON header (each
tensor's dtype, shape and byte range; `__metadata__` of strings) and the raw bytes."""
import json
import os
import shutil
import struct


def read(path):
    with open(path, "rb") as f:
        n = struct.unpack("<Q", f.read(8))[0]
        header = json.loads(f.read(n))
        body = f.read()
    meta = header.pop("__metadata__", {})
    tensors = {}
    for name, t in header.items():
        lo, hi = t["data_offsets"]
        tensors[name] = (t["dtype"], t["shape"], body[lo:hi])
    return tensors, meta


def write(path, tensors, meta):
    header, chunks, off = {}, [], 0
    for name in sorted(tensors):
        dtype, shape, data = tensors[name]
        header[name] = {"dtype": dtype, "shape": shape, "data_offsets": [off, off + len(data)]}
        chunks.append(data)
        off += len(data)
    header["__metadata__"] = meta
    h = json.dumps(header, separators=(",", ":")).encode()
    h += b" " * ((8 - len(h) % 8) % 8)
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        f.write(struct.pack("<Q", len(h)))
        f.write(h)
        for c in chunks:
            f.write(c)
    os.replace(tmp, path)


def write_run(src, dst, tensors, meta, config_toml):
    """Writes the run directory `dst` from an edited checkpoint of the run `src`: its
    checkpoint.safetensors and config.resolved.toml, and copies of src's metrics.csv and
    amendments.log (if any), so that `aerodash train --resume dst` continues with its history."""
    os.makedirs(dst, exist_ok=True)
    for f in ("metrics.csv", "amendments.log"):
        if os.path.exists(os.path.join(src, f)):
            shutil.copy(os.path.join(src, f), dst)
    write(os.path.join(dst, "checkpoint.safetensors"), tensors, meta)
    with open(os.path.join(dst, "config.resolved.toml"), "w") as f:
        f.write(config_toml)
