#!/usr/bin/env python3
"""Stream a recorded episode to `omla serve` and print every action and its latency.

The openpi websocket policy protocol (docs/serve.md), in the few lines a robot lab adapts: connect,
read the metadata frame, then per control step send msgpack(observation dict) and read
msgpack(action dict). numpy arrays travel with openpi_client's msgpack_numpy encoding (below), so
openpi's own `WebsocketClientPolicy` talks to the same server unchanged.

    /usr/bin/python3 tools/omla_client.py --url ws://127.0.0.1:8000 --store out/demo.zarr --episode 0

Needs numpy, msgpack and websockets (Debian: python3-numpy python3-msgpack python3-websockets) and
python/omla_store.py (with zarr) to read the store. A robot replaces the store with its cameras.
"""

import argparse
import asyncio
import functools
import os
import sys
import time

import msgpack
import numpy as np

try:  # websockets >= 13
    from websockets.asyncio.client import connect as ws_connect
    HEADERS_ARG = "additional_headers"
except ImportError:  # Debian 12's websockets 10
    from websockets import connect as ws_connect
    HEADERS_ARG = "extra_headers"

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "python"))


# openpi_client/msgpack_numpy.py: arrays as {b"__ndarray__": True, b"data", b"dtype", b"shape"}
def pack_array(obj):
    if isinstance(obj, (np.ndarray, np.generic)) and obj.dtype.kind in ("V", "O", "c"):
        raise ValueError(f"Unsupported dtype: {obj.dtype}")
    if isinstance(obj, np.ndarray):
        return {b"__ndarray__": True, b"data": obj.tobytes(), b"dtype": obj.dtype.str, b"shape": obj.shape}
    if isinstance(obj, np.generic):
        return {b"__npgeneric__": True, b"data": obj.item(), b"dtype": obj.dtype.str}
    return obj


def unpack_array(obj):
    if b"__ndarray__" in obj:
        return np.ndarray(buffer=obj[b"data"], dtype=np.dtype(obj[b"dtype"]), shape=obj[b"shape"])
    if b"__npgeneric__" in obj:
        return np.dtype(obj[b"dtype"]).type(obj[b"data"])
    return obj


packb = functools.partial(msgpack.packb, default=pack_array)
unpackb = functools.partial(msgpack.unpackb, object_hook=unpack_array)


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--url", default="ws://127.0.0.1:8000", help="the server (omla serve)")
    p.add_argument("--api-key", default="", help="sent as 'Authorization: Api-Key <key>'")
    p.add_argument("--store", required=True, help="episode store to stream from")
    p.add_argument("--episode", type=int, default=0, help="episode index in the store")
    p.add_argument("--steps", type=int, default=0, help="steps to send (0 = the whole episode)")
    p.add_argument("--image-key", default="observation.images.agentview", help="store column sent as observation/image")
    p.add_argument("--wrist-key", default="observation.images.eye_in_hand", help="store column sent as observation/wrist_image")
    p.add_argument("--state-keys", default="observation.state.joint,observation.state.gripper",
                   help="store columns concatenated into observation/state (cut to the server's state_dim)")
    p.add_argument("--prompt", default="", help="instruction (default: the episode's task in the store)")
    p.add_argument("--task", default=None, help="adapter name sent as 'task' (default: the server picks by prompt)")
    p.add_argument("--quiet", action="store_true", help="print the summary only")
    return p.parse_args(argv)


async def stream(args):
    import omla_store

    store = omla_store.Store(args.store)
    state_keys = [k for k in args.state_keys.split(",") if k]
    ep = store.episode(args.episode, [args.image_key, args.wrist_key, *state_keys])
    state = np.concatenate([ep[k].reshape(len(ep[k]), -1) for k in state_keys], axis=1).astype(np.float32)
    prompt = args.prompt or store.tasks[int(store.episode_task[args.episode])]
    steps = len(state) if args.steps <= 0 else min(args.steps, len(state))
    headers = {"Authorization": f"Api-Key {args.api_key}"} if args.api_key else None
    latencies = []
    async with ws_connect(args.url, compression=None, max_size=None, **{HEADERS_ARG: headers}) as ws:
        first = await ws.recv()
        if isinstance(first, str):
            print(f"omla_client: the server refused: {first}", file=sys.stderr)
            return 1
        metadata = unpackb(first)
        state_dim = int(metadata["policy"]["state_dim"])
        print(f"server: {metadata['server']} {metadata['version']}, policy {metadata['policy']['preset']}, "
              f"{'mode' if metadata['mode'] else 'sampling'}, adapters: {', '.join(metadata['adapters']) or 'none'}")
        print(f"episode {args.episode} ({steps} steps): {prompt}")
        for t in range(steps):
            obs = {
                "observation/image": np.ascontiguousarray(ep[args.image_key][t]),
                "observation/wrist_image": np.ascontiguousarray(ep[args.wrist_key][t]),
                "observation/state": state[t, :state_dim],
                "prompt": prompt,
            }
            if t == 0:
                obs["reset"] = True
            if args.task is not None:
                obs["task"] = args.task
            t0 = time.monotonic()
            await ws.send(packb(obs))
            reply = await ws.recv()
            ms = (time.monotonic() - t0) * 1000
            if isinstance(reply, str):
                print(f"omla_client: error from the server at step {t}: {reply}", file=sys.stderr)
                return 1
            action = unpackb(reply)
            latencies.append(ms)
            if not args.quiet:
                a = np.array2string(action["actions"][0], precision=3, suppress_small=True, max_line_width=200)
                print(f"step {t:4d}  action {a}  adapter {action['adapter'] or 'base'}  latency {ms:.2f} ms "
                      f"(infer {action['server_timing']['infer_ms']:.2f} ms)")
    lat = np.array(latencies)
    print(f"{len(lat)} actions, latency p50 {np.percentile(lat, 50):.2f} ms, p99 {np.percentile(lat, 99):.2f} ms, "
          f"mean {lat.mean():.2f} ms")
    return 0


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        return asyncio.run(stream(args))
    except (OSError, ValueError) as err:
        print(f"omla_client: error: {err}", file=sys.stderr)
        return 1
    except Exception as err:  # websockets' handshake and connection errors
        print(f"omla_client: error: {type(err).__name__}: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
