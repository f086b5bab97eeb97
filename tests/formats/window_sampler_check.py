#!/usr/bin/python3
"""Compares python/omla_store.py with what the C++ reader and window sampler wrote.

  window_sampler_check.py DIR EXPECTED   DIR holds the stores and the .raw files EXPECTED (JSON,
                                         written by window_sampler_py_test.cpp) names; exits 1 on
                                         any difference, printing each
"""
import os
import pickle
import sys

sys.dont_write_bytecode = True  # leave no __pycache__ in the source tree
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), "python"))

import numpy as np  # noqa: E402

import omla_store  # noqa: E402

failures = []


def check(cond, what):
    if not cond:
        failures.append(what)
        print(f"MISMATCH {what}")


def expect_error(kind, needle, fn, what):
    try:
        fn()
    except kind as err:
        check(needle in str(err), f"{what}: the error does not name {needle!r}: {err}")
        return
    except Exception as err:  # the wrong kind of error
        check(False, f"{what}: {type(err).__name__} instead of {kind.__name__}: {err}")
        return
    check(False, f"{what}: no {kind.__name__}")


def check_store(root, facts):
    store = omla_store.Store(os.path.join(root, facts["store"]))
    name = facts["store"]
    check(store.tasks == facts["tasks"], f"{name} tasks {store.tasks}")
    check(store.num_episodes == len(facts["episode_ends"]), f"{name} num_episodes {store.num_episodes}")
    check(store.num_steps == facts["num_steps"], f"{name} num_steps {store.num_steps}")
    check(store.episode_ends.tolist() == facts["episode_ends"], f"{name} episode_ends {store.episode_ends.tolist()}")
    check(store.episode_task.tolist() == facts["episode_task"], f"{name} episode_task {store.episode_task.tolist()}")
    for t, eps in enumerate(facts["episodes_of_task"]):
        check(store.episodes_of_task(t) == eps, f"{name} episodes_of_task({t}) {store.episodes_of_task(t)}")
    e = facts["episode"]
    episode = store.episode(e)
    for key, raw in facts["columns"].items():
        want = np.fromfile(os.path.join(root, raw), dtype=np.uint8)
        check(key in episode, f"{name} episode({e}) has no {key}")
        if key in episode:
            got = episode[key]
            check(got.shape[0] == store.episode_length(e), f"{name} episode({e})[{key}] has {got.shape[0]} steps")
            check(got.tobytes() == want.tobytes(), f"{name} episode({e})[{key}] values")
    return store


def check_case(root, k, case):
    C, pb, pa = case["spec"]
    what = f"case {k} ({case['store']}, spec {case['spec']}, episodes {case['episodes']})"
    windows = omla_store.Windows(os.path.join(root, case["store"]), case["keys"], length=C, pad_before=pb,
                                 pad_after=pa, episodes=case["episodes"])
    check(len(windows) == case["num_windows"], f"{what}: {len(windows)} windows, expected {case['num_windows']}")
    raw = {key: np.fromfile(os.path.join(root, f), dtype=np.uint8).reshape(len(case["indices"]), -1)
           for key, f in case["raw"].items()}
    for j, i in enumerate(case["indices"]):
        check(list(windows.window(i)) == case["windows"][j], f"{what}: window({i}) {windows.window(i)}, "
                                                             f"expected {case['windows'][j]}")
        got = windows[i]
        mask = np.array(case["mask"][j], dtype=bool)
        check(got["pad"].dtype == bool and got["pad"].shape == (C,), f"{what}: window {i} pad {got['pad'].dtype}")
        check(np.array_equal(got["pad"], mask), f"{what}: window {i} pad {got['pad'].astype(int).tolist()}, "
                                                 f"expected {mask.astype(int).tolist()}")
        rows, rmask = windows.rows(i)
        check(np.array_equal(rmask, mask), f"{what}: rows({i}) mask")
        for key in case["keys"]:
            a = got[key]
            check(a.shape[0] == C, f"{what}: window {i} {key} shape {a.shape}")
            want_dtype = np.dtype(case["dtype"][key])
            check(a.dtype == want_dtype.newbyteorder("="), f"{what}: window {i} {key} dtype {a.dtype} vs {want_dtype}")
            if a.tobytes() != raw[key][j].tobytes():
                check(False, f"{what}: window {i} {key} values differ")
            elif key == case["keys"][0]:
                # the rows it names hold the same values
                whole = windows.store.array(key)
                lo = int(rows.min())
                check(np.array_equal(omla_store._native(whole[lo:int(rows.max()) + 1])[rows - lo], a),
                      f"{what}: rows({i}) of {key}")
    if case["indices"]:
        b = windows.batch(case["indices"][:5])
        for key in case["keys"]:
            want = np.stack([windows[i][key] for i in case["indices"][:5]])
            check(np.array_equal(b[key], want) and b[key].dtype == want.dtype, f"{what}: batch {key}")
        check(b["pad"].shape == (min(5, len(case["indices"])), C), f"{what}: batch pad shape {b['pad'].shape}")
    for o in case["epoch_orders"]:
        got = windows.epoch_order(o["seed"], o["epoch"])
        check(got.tolist() == o["order"], f"{what}: epoch_order({o['seed']}, {o['epoch']})")
    if len(windows):
        check(windows[-1]["pad"].tolist() == windows[len(windows) - 1]["pad"].tolist(), f"{what}: windows[-1]")
        expect_error(IndexError, str(len(windows)), lambda: windows[len(windows)], f"{what}: windows[len]")
    return windows


def check_feature_cache(root, fc):
    store = omla_store.Store(os.path.join(root, fc["store"]))
    c = omla_store.feature_cache(store, fc["encoder_id"])
    steps = store.num_steps
    tokens = np.fromfile(os.path.join(root, fc["tokens"]), dtype=np.float32)
    f_ve = np.fromfile(os.path.join(root, fc["f_ve"]), dtype=np.float32)
    check(c.tokens.dtype == np.float32 and c.tokens.shape == (steps, fc["frame_tokens"], fc["embed"]),
          f"feature cache tokens {c.tokens.dtype} {c.tokens.shape}")
    check(c.f_ve.dtype == np.float32 and c.f_ve.shape == (steps, fc["visual_dim"]), f"feature cache f_ve {c.f_ve.dtype} {c.f_ve.shape}")
    check(c.tokens.tobytes() == tokens.tobytes(), "feature cache tokens values")
    check(c.f_ve.tobytes() == f_ve.tobytes(), "feature cache f_ve values")
    check(c.episodes_done == fc["episodes_done"] and c.encoder_id == fc["encoder_id"], f"feature cache header {c}")
    # the store fingerprint agrees with features::store_fingerprint (the stale cache differs from it)
    check(c.attrs["store_fingerprint"] == omla_store.store_fingerprint(store, c.episodes_done), "store fingerprint")
    stale = fc["stale"]
    expect_error(ValueError, f"features/{stale}", lambda: omla_store.feature_cache(store, stale), "a partial cache")
    expect_error(ValueError, "choose one", lambda: omla_store.feature_cache(store), "two caches and no encoder_id")
    expect_error(ValueError, "features/nope", lambda: omla_store.feature_cache(store, "nope"), "a missing cache")


def check_torch(windows):
    # without torch: a clear ImportError (torch imported lazily, nothing else needs it)
    saved = sys.modules.get("torch", False)
    sys.modules["torch"] = None
    try:
        expect_error(ImportError, "needs PyTorch", lambda: omla_store.torch_dataset(windows.store, ["action"]), "torch missing")
    finally:
        if saved is False:
            del sys.modules["torch"]
        else:
            sys.modules["torch"] = saved
    try:
        import torch
    except ImportError:
        print("torch is not importable: torch_dataset checked for its ImportError only")
        return
    ds = omla_store.torch_dataset(windows.store, windows.keys, windows.spec.length, windows.spec.pad_before,
                                  windows.spec.pad_after, windows.episodes)
    check(isinstance(ds, torch.utils.data.Dataset) and len(ds) == len(windows), "torch_dataset length")
    again = pickle.loads(pickle.dumps(ds))  # as DataLoader workers get it
    for i in (0, len(ds) // 2, len(ds) - 1):
        want = windows[i]
        for d in (ds, again):
            item = d[i]
            for key, v in want.items():
                check(np.array_equal(item[key].numpy(), v) and item[key].numpy().dtype == v.dtype, f"torch_dataset[{i}][{key}]")
    loader = torch.utils.data.DataLoader(ds, batch_size=4, shuffle=False, num_workers=0)
    batch = next(iter(loader))
    check(batch["pad"].dtype == torch.bool and tuple(batch["pad"].shape) == (4, windows.spec.length), "DataLoader batch pad")
    check(torch.equal(batch[windows.keys[0]][1], torch.from_numpy(windows[1][windows.keys[0]])), "DataLoader batch values")


def check_errors(root, store):
    missing = os.path.join(root, "no_such.zarr")
    expect_error(ValueError, missing, lambda: omla_store.Store(missing), "a missing store")
    expect_error(ValueError, root, lambda: omla_store.Store(root), "a folder that is no store")
    expect_error(ValueError, "nope", lambda: omla_store.Windows(store, ["action", "nope"]), "a missing window key")
    expect_error(ValueError, "data/nope", lambda: store.episode(0, ["nope"]), "a missing episode key")
    expect_error(ValueError, "padding", lambda: omla_store.WindowSpec(3, 3), "pad_before = length")
    expect_error(ValueError, "episode 99", lambda: omla_store.Windows(store, ["action"], episodes=[99]), "an episode not in the store")
    expect_error(IndexError, "episode 99", lambda: store.episode(99), "episode(99)")


def check_damaged(root, damaged):
    """Stores with a chunk deleted or truncated: opening them is an error naming the chunk, as reading it is in C++."""
    for d in damaged:
        path = os.path.join(root, d["store"])
        for needle in d["needles"]:
            expect_error(ValueError, needle, lambda: omla_store.Store(path).episode(0), f"damaged store {d['store']}")


def main(root, expected):
    import json
    with open(expected) as f:
        manifest = json.load(f)
    stores = [check_store(root, facts) for facts in manifest.get("stores", [])]
    windows = [check_case(root, k, case) for k, case in enumerate(manifest.get("cases", []))]
    if "feature_cache" in manifest:
        check_feature_cache(root, manifest["feature_cache"])
    if stores:
        check_errors(root, stores[-1])
    if windows:
        check_torch(windows[0])
    check_damaged(root, manifest.get("damaged", []))
    print(f"checked {len(stores)} stores, {len(windows)} window cases"
          f"{', a feature cache' if 'feature_cache' in manifest else ''}, {len(manifest.get('damaged', []))} damaged stores: "
          f"{len(failures)} mismatches")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
