#!/usr/bin/python3
"""Writes zarr stores the way diffusion_policy's ReplayBuffer does, with Debian's zarr-python 2.13.

  dp_replay_buffer.py pusht DIR       Push-T keys: img (N,96,96,3) uint8, state (N,5), keypoint (N,9,2),
                                      n_contacts (N,1), action (N,2) float32; episodes appended one by one
                                      (add_episode: arrays resized, meta/episode_ends uncompressed)
  dp_replay_buffer.py robomimic DIR   robomimic image keys at the small preset: agentview_image and
                                      robot0_eye_in_hand_image (N,64,64,3) uint8, robot0_joint_pos (N,7),
                                      robot0_gripper_qpos (N,2), robot0_eef_pos (N,3), action (N,7); saved
                                      at once (save_to_path: meta arrays one chunk, zarr's default codec)
  dp_replay_buffer.py ours DIR        our own keys (observation.images.agentview, ...) without omla attributes

Every store has data/<key> arrays chunked along time only (about 2 MB per chunk, as diffusion_policy's
get_optimal_chunks picks for rows of that size) with blosc, and meta/episode_ends (int64, exclusive ends).
Values are functions of the global row r so the C++ side can check them:
  low-dim[r, k] = r * 0.5 + k (action: -r - k * 0.25), image[r, y, x, c] = (2x + y + 3r + 80c) mod 256.
"""
import math
import sys

import numcodecs
import numpy as np
import zarr

LENGTHS = [23, 31, 17]
DEFAULT = numcodecs.Blosc(cname="lz4", clevel=5, shuffle=numcodecs.Blosc.NOSHUFFLE)  # ReplayBuffer's 'default'
DISK = numcodecs.Blosc(cname="zstd", clevel=5, shuffle=numcodecs.Blosc.BITSHUFFLE)   # and its 'disk'


def time_chunks(shape, dtype, target=2e6):
    row = np.dtype(dtype).itemsize * int(np.prod(shape[1:]))
    return (max(1, math.ceil(target / row)),) + tuple(shape[1:])


def image(rows, size):
    y, x = np.meshgrid(np.arange(size), np.arange(size), indexing="ij")
    out = np.empty((len(rows), size, size, 3), np.uint8)
    for i, r in enumerate(rows):
        for c in range(3):
            out[i, :, :, c] = (2 * x + y + 3 * r + 80 * c) % 256
    return out


def lowdim(rows, dim, action=False):
    r = np.asarray(rows, np.float32)[:, None]
    k = np.arange(dim, dtype=np.float32)[None, :]
    return (-r - k * 0.25 if action else r * 0.5 + k).astype(np.float32)


def episodes(columns):
    start = 0
    for n in LENGTHS:
        rows = list(range(start, start + n))
        yield {key: make(rows) for key, make in columns.items()}
        start += n


def add_episodes(path, columns, compressors):
    root = zarr.group(store=zarr.DirectoryStore(path), overwrite=True)
    data = root.require_group("data")
    meta = root.require_group("meta")
    ends = meta.zeros("episode_ends", shape=(0,), dtype=np.int64, compressor=None)
    for ep in episodes(columns):
        old = int(ends[-1]) if len(ends) else 0
        n = len(next(iter(ep.values())))
        for key, value in ep.items():
            if key not in data:
                data.zeros(key, shape=(0,) + value.shape[1:], chunks=time_chunks(value.shape, value.dtype), dtype=value.dtype,
                           compressor=compressors.get(key, DEFAULT))
            arr = data[key]
            arr.resize((old + n,) + value.shape[1:])
            arr[old:] = value
        ends.resize(len(ends) + 1)
        ends[-1] = old + n


def save_at_once(path, columns, compressors):
    eps = list(episodes(columns))
    root = zarr.group(store=zarr.DirectoryStore(path), overwrite=True)
    meta = root.create_group("meta", overwrite=True)
    ends = np.cumsum(LENGTHS).astype(np.int64)
    meta.array(name="episode_ends", data=ends, shape=ends.shape, chunks=ends.shape)
    data = root.create_group("data", overwrite=True)
    for key in columns:
        value = np.concatenate([e[key] for e in eps])
        data.array(name=key, data=value, chunks=time_chunks(value.shape, value.dtype), compressor=compressors.get(key, DEFAULT))


def main():
    mode, path = sys.argv[1], sys.argv[2]
    if mode == "pusht":
        cols = {"img": lambda r: image(r, 96), "state": lambda r: lowdim(r, 5), "keypoint": lambda r: lowdim(r, 18).reshape(-1, 9, 2),
                "n_contacts": lambda r: lowdim(r, 1), "action": lambda r: lowdim(r, 2, True)}
        add_episodes(path, cols, {})
    elif mode == "robomimic":
        cols = {"agentview_image": lambda r: image(r, 64), "robot0_eye_in_hand_image": lambda r: image([x + 1000 for x in r], 64),
                "robot0_joint_pos": lambda r: lowdim(r, 7), "robot0_gripper_qpos": lambda r: lowdim(r, 2),
                "robot0_eef_pos": lambda r: lowdim(r, 3), "action": lambda r: lowdim(r, 7, True)}
        save_at_once(path, cols, {"agentview_image": DISK, "robot0_eye_in_hand_image": DISK})
    elif mode == "ours":
        cols = {"observation.images.agentview": lambda r: image(r, 64), "observation.images.eye_in_hand": lambda r: image(r, 64),
                "observation.state.joint": lambda r: lowdim(r, 7), "observation.state.gripper": lambda r: lowdim(r, 2),
                "action": lambda r: lowdim(r, 7, True)}
        add_episodes(path, cols, {})
    else:
        sys.exit(f"unknown mode {mode}")
    print(f"wrote {path} ({mode}, {sum(LENGTHS)} steps in {len(LENGTHS)} episodes)")


if __name__ == "__main__":
    main()
