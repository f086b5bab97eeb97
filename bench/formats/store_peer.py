#!/usr/bin/python3
"""The Python side of bench/formats/store_bench: the same work with numpy and zarr-python.

  store_peer.py windows ROWS_DIR C BATCH SECONDS   numpy vectorised gather + zarr-python per-window slicing
  store_peer.py decode STORE KEY...                  zarr-python reading whole image arrays
Prints one JSON object.
"""
import json
import sys
import time

import numpy as np
import zarr


def windows(root, C, batch, seconds):
    meta = json.load(open(f"{root}/rows.json"))
    ends = np.fromfile(f"{root}/episode_ends.raw", dtype="<i8")
    feats = np.fromfile(f"{root}/features.raw", dtype="<f2").reshape(-1, 2, 64)
    state = np.fromfile(f"{root}/state.raw", dtype="<f4").reshape(-1, 9)
    action = np.fromfile(f"{root}/action.raw", dtype="<f4").reshape(-1, 7)
    starts = np.concatenate([[0], ends[:-1]])
    lengths = ends - starts
    counts = lengths  # windows per episode: every step starts one (pad C-1 after)
    cum = np.cumsum(counts)
    rng = np.random.default_rng(0)
    steps = np.arange(C)

    def one_batch():
        w = rng.integers(0, cum[-1], batch)
        ep = np.searchsorted(cum, w, side="right")
        start = w - (cum[ep] - counts[ep])
        t = start[:, None] + steps[None, :]
        mask = t < lengths[ep][:, None]
        rows = starts[ep][:, None] + np.minimum(t, lengths[ep][:, None] - 1)
        return feats[rows], state[rows], action[rows], mask

    one_batch()
    n = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        one_batch()
        n += batch
    numpy_rate = n / (time.perf_counter() - t0)

    # zarr-python, one window at a time (what a naive Dataset.__getitem__ does)
    g = zarr.open(meta["store"], mode="r")
    za = [g[k] for k in meta["keys"]]
    n = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        w = int(rng.integers(0, cum[-1]))
        ep = int(np.searchsorted(cum, w, side="right"))
        s = int(starts[ep] + w - (cum[ep] - counts[ep]))
        e = min(s + C, int(ends[ep]))
        for a in za:
            x = a[s:e]
            if e - s < C:
                x = np.concatenate([x, np.repeat(x[-1:], C - (e - s), axis=0)])
        n += 1
    zarr_rate = n / (time.perf_counter() - t0)
    print(json.dumps({"numpy_windows_per_s": numpy_rate, "zarr_windows_per_s": zarr_rate}))


def decode(store, keys):
    g = zarr.open(store, mode="r")
    out = {}
    for k in keys:
        a = g["data"][k]
        a[:100]  # warm
        best = 0.0
        for _ in range(3):
            t0 = time.perf_counter()
            x = a[:]
            best = max(best, x.shape[0] / (time.perf_counter() - t0))
        out[k] = best
    print(json.dumps(out))


if __name__ == "__main__":
    if sys.argv[1] == "windows":
        windows(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), float(sys.argv[5]))
    else:
        decode(sys.argv[2], sys.argv[3:])
