#!/usr/bin/python3
"""A straightforward LIBERO -> Zarr converter (the peer of `omla ingest libero` in the benchmark).

h5py reads each demo, images are flipped upright, zarr-python (v2 format) appends every column
with zstd level 3 into data/<key> (all episodes concatenated) plus meta/episode_ends.
Usage: python_converter.py OUT FILE.hdf5...   prints "steps <n> seconds <s>".
"""
import sys
import time

import h5py
import numcodecs
import numpy as np
import zarr

KEYS = {
    "obs/agentview_rgb": "observation.images.agentview",
    "obs/eye_in_hand_rgb": "observation.images.eye_in_hand",
    "obs/joint_states": "observation.state.joint",
    "obs/gripper_states": "observation.state.gripper",
    "obs/ee_states": "observation.state.ee",
    "obs/ee_pos": "observation.state.ee_pos",
    "obs/ee_ori": "observation.state.ee_ori",
    "actions": "action",
    "rewards": "reward",
    "dones": "done",
    "robot_states": "observation.state.robot",
}


def main():
    out, files = sys.argv[1], sys.argv[2:]
    t0 = time.perf_counter()
    root = zarr.open_group(out, mode="w")
    data = root.require_group("data")
    comp = numcodecs.Zstd(level=3)
    arrays = {}
    ends = []
    steps = 0
    for path in files:
        with h5py.File(path, "r") as f:
            demos = sorted(f["data"].keys(), key=lambda n: int(n.split("_")[-1]))
            for demo in demos:
                g = f["data"][demo]
                for src, key in KEYS.items():
                    if src not in g:
                        continue
                    x = g[src][()]
                    if key.startswith("observation.images."):
                        x = np.ascontiguousarray(x[:, ::-1])
                    elif key == "done":
                        x = x.astype(np.uint8)
                    else:
                        x = x.astype(np.float32)
                    if key not in arrays:
                        row = int(np.prod(x.shape[1:])) * x.dtype.itemsize
                        chunk = max(1, (256 << 10) // max(1, row))
                        arrays[key] = data.zeros(key, shape=(0,) + x.shape[1:], chunks=(chunk,) + x.shape[1:],
                                                 dtype=x.dtype, compressor=comp)
                    arrays[key].append(x)
                steps += g["actions"].shape[0]
                ends.append(steps)
    root.require_group("meta").array("episode_ends", np.array(ends, dtype=np.int64), compressor=comp, overwrite=True)
    print("steps %d seconds %.4f" % (steps, time.perf_counter() - t0))


if __name__ == "__main__":
    main()
