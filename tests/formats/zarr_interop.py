#!/usr/bin/python3
"""Interop with Debian's zarr-python 2.13, both ways.

  zarr_interop.py write DIR   writes arrays with zarr-python (dtypes, chunk shapes, codecs, fill
                              values, both dimension separators, missing chunks) and, for each,
                              DIR/<name>.raw with the expected values (C order, little-endian)
                              and DIR/manifest.json
  zarr_interop.py check DIR   reads what omla wrote (listed in DIR/manifest.json) with zarr-python
                              and compares every value with the .raw file beside it
"""
import json
import sys

import numcodecs
import numpy as np
import zarr


def cases():
    rng = np.random.default_rng(0)
    codecs = {
        "none": None,
        "zstd": numcodecs.Zstd(level=3),
        "blosc-lz4": numcodecs.Blosc(cname="lz4", clevel=5, shuffle=numcodecs.Blosc.SHUFFLE),
        "blosc-zstd-bit": numcodecs.Blosc(cname="zstd", clevel=3, shuffle=numcodecs.Blosc.BITSHUFFLE),
        "blosc-blosclz-noshuffle": numcodecs.Blosc(cname="blosclz", clevel=5, shuffle=numcodecs.Blosc.NOSHUFFLE),
    }
    dtypes = ["|u1", "|i1", "<u2", "<i2", "<u4", "<i4", "<u8", "<i8", "<f2", "<f4", "<f8", "|b1", ">f4", ">i8"]
    shapes = [((37, 5, 3), (8, 2, 3)), ((19, 7), (4, 7)), ((50,), (16,)), ((6, 4, 4, 3), (2, 3, 4, 1))]
    k = 0
    for codec_name, codec in codecs.items():
        for dt in dtypes:
            shape, chunks = shapes[k % len(shapes)]
            sep = "/" if k % 2 else "."
            k += 1
            dtype = np.dtype(dt)
            if dtype.kind == "f":
                values = (rng.standard_normal(shape) * 100).astype(dtype)
                fill = float("nan") if k % 3 == 0 else 1.5
            elif dtype.kind == "b":
                values = rng.integers(0, 2, shape).astype(bool)
                fill = False
            else:
                info = np.iinfo(dtype)
                values = rng.integers(info.min, info.max, shape, dtype=dtype.newbyteorder("="), endpoint=True).astype(dtype)
                fill = -1 if dtype.kind == "i" else 7
            yield f"{codec_name}_{dt.replace('<', 'le').replace('>', 'be').replace('|', '')}", values, chunks, codec, fill, sep


def write(root):
    manifest = []
    for name, values, chunks, codec, fill, sep in cases():
        arr = zarr.open_array(f"{root}/{name}", mode="w", shape=values.shape, chunks=chunks, dtype=values.dtype,
                              compressor=codec, fill_value=fill, dimension_separator=sep)
        expected = values.copy()
        # leave the last chunk row unwritten: it must read back as the fill value
        stop = ((values.shape[0] - 1) // chunks[0]) * chunks[0]
        arr[:stop] = values[:stop]
        expected[stop:] = fill
        expected.astype(expected.dtype.newbyteorder("<")).tofile(f"{root}/{name}.raw")
        manifest.append({"name": name, "dtype": values.dtype.newbyteorder("<").str if values.dtype.itemsize > 1 else values.dtype.str,
                         "shape": list(values.shape)})
    with open(f"{root}/manifest.json", "w") as f:
        json.dump(manifest, f)
    print(f"wrote {len(manifest)} arrays")


def check(root):
    with open(f"{root}/manifest.json") as f:
        manifest = json.load(f)
    failures = 0
    for entry in manifest:
        arr = zarr.open_array(f"{root}/{entry['array']}", mode="r")
        expected = np.fromfile(f"{root}/{entry['raw']}", dtype=np.dtype(entry["dtype"])).reshape(entry["shape"])
        got = arr[:]
        if got.dtype.newbyteorder("<") != expected.dtype.newbyteorder("<") or got.shape != expected.shape:
            print(f"MISMATCH {entry['array']}: {got.dtype}{got.shape} vs {expected.dtype}{expected.shape}")
            failures += 1
        elif not np.array_equal(got, expected, equal_nan=got.dtype.kind == "f"):
            print(f"MISMATCH {entry['array']}: values differ")
            failures += 1
    # the store is a diffusion_policy-style replay buffer: data/ arrays + meta/episode_ends
    if "store" in manifest[0]:
        g = zarr.open(f"{root}/{manifest[0]['store']}", mode="r")
        ends = g["meta/episode_ends"][:]
        steps = {g["data"][k].shape[0] for k in g["data"].array_keys()}
        if steps != {int(ends[-1])}:
            print(f"MISMATCH store: data lengths {steps} vs episode_ends[-1] {ends[-1]}")
            failures += 1
        if "omla" not in g.attrs or g.attrs["omla"]["format_version"] != 1:
            print("MISMATCH store: no omla attributes")
            failures += 1
    print(f"checked {len(manifest)} arrays, {failures} mismatches")
    return 1 if failures else 0


if __name__ == "__main__":
    mode, root = sys.argv[1], sys.argv[2]
    sys.exit(write(root) if mode == "write" else check(root))
