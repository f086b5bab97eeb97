"""Read an OMLA episode store from Python: episodes, training windows and feature caches.

Pure Python on numpy and zarr (v2); torch is imported only by torch_dataset(). The windows are
those of the C++ sampler (formats/window_sampler.h): the same (episode, start) for the same index,
the same rows with robomimic-style edge padding, the same pad mask and the same epoch_order.

    import omla_store  # python/ on sys.path (PYTHONPATH=python)
    store = omla_store.Store("out/quickstart/synth.zarr")
    windows = omla_store.Windows(store, ["action", "observation.images.agentview"])  # C=10, as in training
    sample = windows[0]  # {"action": (10, 7) float32, "observation.images.agentview": (10, H, W, 3) uint8, "pad": (10,) bool}
    dataset = omla_store.torch_dataset(store, ["action"])  # for torch.utils.data.DataLoader

Layout (README.md, "The episode store"): data/<key> holds every step of every episode
concatenated, meta/episode_ends the exclusive end row of each episode (the commit point: rows
past its last entry belong to an unfinished append and are never read), meta/episode_task and
meta/episode_source one entry per episode, root .zattrs["omla"] the description (features, fps,
tasks, sources, episode_sets), ragged/<key>/{values,step_ends} variable-length columns and
features/<encoder-id>/{tokens,f_ve} the feature caches.

Errors about the store are ValueErrors that name the file or array at fault; an index out of
range is an IndexError. Like the C++ reader, an array's chunk manifest (.omla-chunks, what the
commits wrote) is checked when the array is opened: a deleted or truncated chunk is an error, not
fill values. A Store only reads; it is a snapshot of the episodes committed when it
was opened (open a new one to see later commits).
"""

import bisect
import collections
import hashlib
import itertools
import json
import operator
import os
import struct
import threading

import numpy as np
import zarr

__all__ = ["Store", "WindowSpec", "Windows", "FeatureCache", "feature_cache", "torch_dataset", "FORMAT_VERSION"]

FORMAT_VERSION = 1  # formats/store_spec.h kStoreFormatVersion
CACHE_FORMAT_VERSION = 1  # features/cache_reader.h kCacheFormatVersion
AUTO_COLUMNS = ("episode_index", "frame_index", "task_index", "timestamp")


def _native(a):
    """`a` in the machine's byte order (zarr returns the stored one)."""
    return a if a.dtype.isnative else a.astype(a.dtype.newbyteorder("="))


MANIFEST_FILE = ".omla-chunks"  # formats/chunk_manifest.h ChunkManifest::kFile
_MANIFEST_MAGIC = b"OMLACHK1"
_MANIFEST_HEADER = struct.Struct("<8sqqIIQ")  # magic, rows, chunk_rows, tail_crc, 0, chunk count
_MANIFEST_RECORD = struct.Struct("<QII")  # encoded size, CRC-32, 0


def _read_manifest(directory):
    """formats::ChunkManifest::read: (rows, chunk_rows, [encoded size of each first-axis chunk]) of what
    the commits wrote, or None when the array has none (a foreign or older store, where zarr's rule
    holds: a missing chunk reads as the fill value). A malformed manifest is a ValueError naming it."""
    path = os.path.join(directory, MANIFEST_FILE)
    try:
        with open(path, "rb") as f:
            b = f.read()
    except FileNotFoundError:
        return None
    if len(b) < _MANIFEST_HEADER.size or b[:8] != _MANIFEST_MAGIC:
        raise ValueError(f"{path}: not an omla chunk manifest (bad header)")
    _, rows, chunk_rows, _, _, count = _MANIFEST_HEADER.unpack_from(b)
    if rows < 0 or chunk_rows <= 0:
        raise ValueError(f"{path}: chunk manifest has {rows} rows of {chunk_rows} per chunk")
    want = (rows + chunk_rows - 1) // chunk_rows
    if count != want or len(b) != _MANIFEST_HEADER.size + count * _MANIFEST_RECORD.size:
        raise ValueError(f"{path}: chunk manifest lists {count} chunks in {len(b)} bytes; {rows} rows need {want} "
                         f"(truncated?)")
    sizes = [_MANIFEST_RECORD.unpack_from(b, _MANIFEST_HEADER.size + i * _MANIFEST_RECORD.size)[0] for i in range(count)]
    return rows, chunk_rows, sizes


def _check_chunks(directory, array):
    """formats::ZarrArray::check_against_manifest for every chunk at once: each chunk file a commit wrote
    exists, and a complete one (all its rows committed, so never rewritten) has the size written. The
    last, partly filled chunk grows with later appends: only its presence is checked (`omla verify`
    checks its bytes)."""
    manifest = _read_manifest(directory)
    if manifest is None:
        return
    rows, chunk_rows, sizes = manifest
    complete = rows // chunk_rows
    separator = _read_json(os.path.join(directory, ".zarray")).get("dimension_separator", ".")
    # chunks along the other axes (one each in omla's stores) share their first-axis chunk's record
    others = list(itertools.product(*(range(-(-n // c)) for n, c in zip(array.shape[1:], array.chunks[1:]))))
    for i, want in enumerate(sizes):
        for rest in others:
            key = separator.join(str(k) for k in (i, *rest))
            path = os.path.join(directory, *key.split("/"))
            try:
                size = os.path.getsize(path)
            except OSError:
                raise ValueError(f"{path}: chunk file is missing, but a commit wrote it ({want} bytes): the store is "
                                 f"damaged (`omla verify {directory}` lists what)") from None
            if i < complete and size != want:
                raise ValueError(f"{path}: chunk file has {size} bytes, but the commit wrote {want}: altered or truncated "
                                 f"(`omla verify` checks every chunk)")


def _open_array(path, what):
    if not os.path.isfile(os.path.join(path, ".zarray")):
        raise ValueError(f"{path}: {what} is missing (no .zarray)")
    try:
        array = zarr.open_array(path, mode="r")
    except Exception as err:  # zarr's own message, with the path
        raise ValueError(f"{path}: cannot open {what}: {err}") from err
    _check_chunks(path, array)
    return array


def _read_json(path):
    try:
        with open(path, "rb") as f:
            return json.loads(f.read().decode("utf-8"))
    except FileNotFoundError:
        return {}
    except (ValueError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: not valid JSON: {err}") from err


class _ChunkCache:
    """Decoded first-axis chunks, least recently used dropped past `capacity` bytes. Thread-safe."""

    def __init__(self, capacity):
        self.capacity = int(capacity)
        self.bytes = 0
        self._items = collections.OrderedDict()
        self._lock = threading.Lock()

    def get(self, key, load):
        with self._lock:
            hit = self._items.get(key)
            if hit is not None:
                self._items.move_to_end(key)
                return hit
        value = load()
        with self._lock:
            if key not in self._items and value.nbytes <= self.capacity:
                self._items[key] = value
                self.bytes += value.nbytes
                while self.bytes > self.capacity:
                    _, old = self._items.popitem(last=False)
                    self.bytes -= old.nbytes
        return value

    def clear(self):
        with self._lock:
            self._items.clear()
            self.bytes = 0


class _Rows:
    """One store array read by first-axis rows; `rows` is how many of them the store's steps cover."""

    def __init__(self, store, rel, array, rows):
        self.store, self.rel, self.array, self.rows = store, rel, array, rows
        self.per = max(1, int(array.chunks[0]))
        self.row_shape = tuple(array.shape[1:])

    def read(self, lo, hi):
        """Rows [lo, hi) as a new native-order array (bulk: decoded straight, not through the cache)."""
        if lo < 0 or hi > self.rows or lo > hi:
            raise IndexError(f"{self.store.path}/{self.rel}: rows [{lo}, {hi}) are outside its {self.rows} rows")
        return _native(self.array[lo:hi])

    def cached(self, lo, hi):
        """Rows [lo, hi) through the store's chunk cache (for many small reads, like windows)."""
        if lo < 0 or hi > self.rows or lo >= hi:
            raise IndexError(f"{self.store.path}/{self.rel}: rows [{lo}, {hi}) are outside its {self.rows} rows")
        c0, c1 = lo // self.per, (hi - 1) // self.per
        parts = []
        for c in range(c0, c1 + 1):
            chunk = self.store._cache.get((self.rel, c), lambda c=c: _native(self.array[c * self.per:(c + 1) * self.per]))
            a, b = max(lo, c * self.per) - c * self.per, min(hi, (c + 1) * self.per) - c * self.per
            parts.append(chunk[a:b])
        return parts[0] if len(parts) == 1 else np.concatenate(parts)


class Store:
    """A read-only view of an episode store (a Zarr v2 directory) at its last commit.

    Store(path, cache_bytes=256 MiB): `cache_bytes` bounds the decoded chunks kept for window reads.
    """

    def __init__(self, path, cache_bytes=256 << 20):
        path = os.fspath(path)
        self.path = path
        if not os.path.exists(path):
            raise ValueError(f"{path}: store not found")
        if not os.path.isfile(os.path.join(path, ".zgroup")):
            raise ValueError(f"{path}: not an episode store (no .zgroup; a Zarr v2 directory store is expected)")
        # episode_ends first: it is the commit point, everything it covers is already on disk
        ends = _open_array(os.path.join(path, "meta", "episode_ends"), "meta/episode_ends (not an episode store?)")
        if ends.ndim != 1 or ends.dtype.kind != "i" or ends.dtype.itemsize != 8:
            raise ValueError(f"{path}/meta/episode_ends: must be a 1-d int64 array, is {ends.dtype} {ends.shape}")
        self.episode_ends = _native(ends[:]).astype(np.int64)
        root = _read_json(os.path.join(path, ".zattrs"))
        if not isinstance(root.get("omla"), dict):
            raise ValueError(f"{path}/.zattrs: not an omla episode store (no \"omla\" attributes)")
        self.attrs = root["omla"]
        version = self.attrs.get("format_version", 0)
        if version != FORMAT_VERSION:
            raise ValueError(f"{path}/.zattrs: store format version {version} is not supported "
                             f"(this reader reads version {FORMAT_VERSION})")
        if not isinstance(self.attrs.get("features"), dict):
            raise ValueError(f"{path}/.zattrs: omla.features is missing")
        self.features = self.attrs["features"]
        self.fps = float(self.attrs.get("fps", 20.0))
        self.tasks = [t.get("instruction", "") for t in self.attrs.get("tasks", [])]
        self.episode_sets = {k: [int(e) for e in v] for k, v in self.attrs.get("episode_sets", {}).items()}
        n = len(self.episode_ends)
        prev = np.concatenate((np.zeros(1, np.int64), self.episode_ends))[:n]
        bad = np.nonzero(self.episode_ends <= prev)[0]
        if bad.size:
            e = int(bad[0])
            raise ValueError(f"{path}/meta/episode_ends: not strictly increasing at episode {e} "
                             f"({int(prev[e])} then {int(self.episode_ends[e])})")
        self.episode_starts = prev.astype(np.int64)

        def meta(name):
            a = _open_array(os.path.join(path, "meta", name), f"meta/{name}")
            if a.ndim != 1 or a.dtype.kind != "i" or a.dtype.itemsize != 8 or a.shape[0] < n:
                raise ValueError(f"{path}/meta/{name}: must be a 1-d int64 array with one entry per episode "
                                 f"({n}), is {a.dtype} {a.shape}")
            return _native(a[:n]).astype(np.int64)

        self.episode_task = meta("episode_task")
        self.episode_source = meta("episode_source")
        bad = np.nonzero((self.episode_task < 0) | (self.episode_task >= len(self.tasks)))[0]
        if bad.size:
            e = int(bad[0])
            raise ValueError(f"{path}/meta/episode_task: episode {e} names task {int(self.episode_task[e])} "
                             f"but the store has {len(self.tasks)} tasks")
        for arr in (self.episode_ends, self.episode_starts, self.episode_task, self.episode_source):
            arr.setflags(write=False)
        self._cache = _ChunkCache(cache_bytes)
        self._rows_by_rel = {}
        self._lock = threading.Lock()
        # every data array must exist and cover the committed steps
        for key in self.features:
            if self.features[key].get("ragged"):
                self._rows(f"ragged/{key}/step_ends")
            else:
                self._rows(key)

    # -- pickling (DataLoader workers): the zarr arrays and the cache are reopened there
    def __getstate__(self):
        state = dict(self.__dict__)
        del state["_cache"], state["_rows_by_rel"], state["_lock"]
        state["_cache_bytes"] = self._cache.capacity
        return state

    def __setstate__(self, state):
        capacity = state.pop("_cache_bytes")
        self.__dict__.update(state)
        self._cache = _ChunkCache(capacity)
        self._rows_by_rel = {}
        self._lock = threading.Lock()

    def __repr__(self):
        return f"Store({self.path!r}: {self.num_episodes} episodes, {self.num_steps} steps, {len(self.tasks)} tasks)"

    @property
    def num_episodes(self):
        return int(len(self.episode_ends))

    @property
    def num_steps(self):
        return int(self.episode_ends[-1]) if len(self.episode_ends) else 0

    @property
    def keys(self):
        """The per-step (non-ragged) columns, data/<key>, the automatic ones included."""
        return [k for k, f in self.features.items() if not f.get("ragged")]

    def _check_episode(self, e):
        e = operator.index(e)
        if not 0 <= e < self.num_episodes:
            raise IndexError(f"episode {e} is out of range (the store {self.path} has {self.num_episodes})")
        return e

    def episode_start(self, e):
        return int(self.episode_starts[self._check_episode(e)])

    def episode_length(self, e):
        e = self._check_episode(e)
        return int(self.episode_ends[e] - self.episode_starts[e])

    def row(self, e, t):
        """Global row of step t of episode e."""
        T = self.episode_length(e)
        if not 0 <= t < T:
            raise IndexError(f"step {t} is out of range for episode {e} of {T} steps")
        return self.episode_start(e) + t

    def episodes_of_task(self, task):
        return [int(e) for e in np.nonzero(self.episode_task == task)[0]]

    def episode_set(self, name):
        """Episodes of the named set ("train", "valid"), as committed."""
        if name not in self.episode_sets:
            raise ValueError(f"{self.path}/.zattrs: the store has no episode set '{name}' "
                             f"(sets: {', '.join(sorted(self.episode_sets)) or 'none'})")
        return [e for e in self.episode_sets[name] if e < self.num_episodes]

    def _rel(self, key):
        if not isinstance(key, str) or not key:
            raise ValueError(f"{self.path}: an array key must be a non-empty string, not {key!r}")
        return key if "/" in key else f"data/{key}"

    def _rows(self, key):
        rel = self._rel(key)
        with self._lock:
            hit = self._rows_by_rel.get(rel)
        if hit is not None:
            return hit
        directory = os.path.join(self.path, *rel.split("/"))
        if not os.path.isfile(os.path.join(directory, ".zarray")):
            if rel.startswith("data/") and self.features.get(key, {}).get("ragged"):
                raise ValueError(f"{self.path}/{rel}: '{key}' is a ragged column (ragged/{key}/values, step_ends): "
                                 f"it has no fixed-size rows to window; read it with episode()")
            raise ValueError(f"{directory}: the store has no array '{key}' (columns: {', '.join(self.keys)})")
        array = _open_array(directory, f"array '{key}'")
        if array.ndim < 1:
            raise ValueError(f"{directory}: store arrays need a first (step) axis")
        rows = self.num_steps
        if rel.startswith("ragged/") and rel.endswith("/values"):
            ends = self._rows(rel[: -len("/values")] + "/step_ends")
            rows = int(ends.read(rows - 1, rows)[0]) if rows else 0
        if array.shape[0] < rows:
            raise ValueError(f"{directory}: has {array.shape[0]} rows but the store's episodes need {rows} "
                             f"(a truncated array?)")
        r = _Rows(self, rel, array, rows)
        with self._lock:
            return self._rows_by_rel.setdefault(rel, r)

    def array(self, key):
        """The zarr array of `key` (data/<key>, or a path from the root such as features/<id>/tokens).
        Rows past num_steps belong to an unfinished append."""
        return self._rows(key).array

    def episode(self, e, keys=None):
        """Episode e as {key: (T, ...) numpy array} for `keys` (default: every column).

        A ragged column gives key -> (values, ...) and key + ".step_ends" -> (T,) int64 exclusive ends
        of each step's values, counted from the episode's first value."""
        e = self._check_episode(e)
        lo, hi = int(self.episode_starts[e]), int(self.episode_ends[e])
        out = {}
        for key in (list(self.features) if keys is None else keys):
            if "/" not in key and self.features.get(key, {}).get("ragged"):
                step_ends = self._rows(f"ragged/{key}/step_ends").read(lo, hi).astype(np.int64)
                v0 = int(self._rows(f"ragged/{key}/step_ends").read(lo - 1, lo)[0]) if lo else 0
                out[key] = self._rows(f"ragged/{key}/values").read(v0, int(step_ends[-1]))
                out[key + ".step_ends"] = step_ends - v0
            else:
                out[key] = self._rows(key).read(lo, hi)
        return out


class WindowSpec:
    """How windows are formed (formats::WindowSpec): `length` steps (C); a window may start up to
    `pad_before` steps before its episode (repeating the first step) and run `pad_after` steps past
    its end (repeating the last); pad_after None or negative means length - 1. Training uses
    WindowSpec(C, 0, C - 1) (train/data.cpp training_window_spec)."""

    def __init__(self, length=10, pad_before=0, pad_after=None):
        self.length = operator.index(length)
        self.pad_before = operator.index(pad_before)
        self.pad_after = self.length - 1 if pad_after is None or pad_after < 0 else operator.index(pad_after)
        if self.length < 1:
            raise ValueError(f"window length: windows need at least one step (length {self.length})")
        if not (0 <= self.pad_before < self.length and self.pad_after < self.length):
            raise ValueError(f"window padding: padding must be between 0 and length - 1 "
                             f"(length {self.length}, pad_before {self.pad_before}, pad_after {self.pad_after})")

    def __repr__(self):
        return f"WindowSpec(length={self.length}, pad_before={self.pad_before}, pad_after={self.pad_after})"

    def __eq__(self, other):
        return isinstance(other, WindowSpec) and (self.length, self.pad_before, self.pad_after) == (
            other.length, other.pad_before, other.pad_after)


_M64 = (1 << 64) - 1


def _mix64(x):
    """splitmix64, as core/random.h mix64."""
    x = (x + 0x9E3779B97F4A7C15) & _M64
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & _M64
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & _M64
    return x ^ (x >> 31)


class _Rng:
    """core/random.h Rng (xoshiro256** seeded through splitmix64): the same draws for a seed."""

    def __init__(self, seed=0, stream=0):
        x = _mix64(seed & _M64) ^ _mix64((stream + 0x632BE59BD9B4E019) & _M64)
        self.s = []
        for _ in range(4):
            x = _mix64(x)
            self.s.append(x)

    def next(self):
        s0, s1, s2, s3 = self.s
        v = (s1 * 5) & _M64
        r = ((((v << 7) | (v >> 57)) & _M64) * 9) & _M64
        t = (s1 << 17) & _M64
        s2 ^= s0
        s3 ^= s1
        s1 ^= s2
        s0 ^= s3
        s2 ^= t
        s3 = ((s3 << 45) | (s3 >> 19)) & _M64
        self.s = [s0, s1, s2, s3]
        return r

    def below(self, n):
        return (self.next() * n) >> 64


class Windows:
    """The windows of formats::WindowSampler over `episodes` (default: all, in store order; a given
    list is used in its order), enumerated in (episode, start) order.

    windows[i] -> {key: (length, ...) numpy array, "pad": (length,) bool, True where the step is
    real}; a step outside the episode repeats its first or last step. `keys` are data/ columns or
    paths from the store root with the store's rows (features/<id>/tokens)."""

    def __init__(self, store, keys, length=10, pad_before=0, pad_after=None, episodes=None, spec=None):
        self.store = store if isinstance(store, Store) else Store(store)
        if isinstance(keys, str):
            keys = [keys]
        self.keys = list(keys)
        if "pad" in self.keys:
            raise ValueError("'pad' is the mask's name in a window; it cannot be a key")
        self.spec = spec if spec is not None else WindowSpec(length, pad_before, pad_after)
        for key in self.keys:
            self.store._rows(key)  # a missing key fails here, naming it
        n = self.store.num_episodes
        if episodes is None:
            self.episodes = list(range(n))
        else:
            self.episodes = [operator.index(e) for e in episodes]
        lengths = self.store.episode_ends - self.store.episode_starts
        acc, self._cumulative = 0, []
        C, pb, pa = self.spec.length, self.spec.pad_before, self.spec.pad_after
        for e in self.episodes:
            if not 0 <= e < n:
                raise ValueError(f"episode {e} is not in the store {self.store.path} ({n} episodes)")
            acc += max(0, int(lengths[e]) - C + 1 + pb + pa)
            self._cumulative.append(acc)

    def __len__(self):
        return self._cumulative[-1] if self._cumulative else 0

    def _index(self, i):
        i = operator.index(i)
        n = len(self)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError(f"window {i} is out of range ({n} windows)")
        return i

    def window(self, i):
        """(episode, start) of the i-th window; start may be < 0 or run past the episode's end."""
        i = self._index(i)
        k = bisect.bisect_right(self._cumulative, i)
        before = self._cumulative[k - 1] if k else 0
        return self.episodes[k], i - before - self.spec.pad_before

    def rows(self, i):
        """(length,) global rows the i-th window reads (clamped to its episode) and its pad mask."""
        e, start = self.window(i)
        base, T = int(self.store.episode_starts[e]), int(self.store.episode_ends[e] - self.store.episode_starts[e])
        steps = start + np.arange(self.spec.length, dtype=np.int64)
        return base + np.clip(steps, 0, T - 1), (steps >= 0) & (steps < T)

    def __getitem__(self, i):
        e, start = self.window(i)
        base, T = int(self.store.episode_starts[e]), int(self.store.episode_ends[e] - self.store.episode_starts[e])
        steps = start + np.arange(self.spec.length, dtype=np.int64)
        lo, hi = max(start, 0), min(start + self.spec.length, T)
        take = np.clip(steps, 0, T - 1) - lo  # positions in the rows [lo, hi) read once
        out = {}
        for key in self.keys:
            block = self.store._rows(key).cached(base + lo, base + hi)
            out[key] = block[take]
        out["pad"] = (steps >= 0) & (steps < T)
        return out

    def batch(self, indices):
        """{key: (n, length, ...)} and "pad" (n, length) for the windows `indices`."""
        items = [self[i] for i in indices]
        if not items:
            raise ValueError("batch: no window indices given")
        return {k: np.stack([it[k] for it in items]) for k in items[0]}

    def epoch_order(self, seed, epoch):
        """WindowSampler::epoch_order: the same shuffled (num_windows,) int64 order for (seed, epoch)."""
        n = len(self)
        order = list(range(n))
        rng = _Rng(operator.index(seed), (operator.index(epoch) + 0x5EED) & _M64)
        for i in range(n, 1, -1):
            j = rng.below(i)
            order[i - 1], order[j] = order[j], order[i - 1]
        return np.array(order, dtype=np.int64)


# -- torch (imported only here)

_TORCH_WINDOWS = None


def _torch_windows_class():
    global _TORCH_WINDOWS
    if _TORCH_WINDOWS is None:
        try:
            import torch
            from torch.utils.data import Dataset
        except ImportError as err:
            raise ImportError(f"omla_store.torch_dataset needs PyTorch, which is not importable here ({err}); "
                              f"install torch, or use omla_store.Windows (numpy and zarr only)") from err

        class TorchWindows(Dataset):
            """A map-style torch Dataset of Windows: {key: tensor (length, ...), "pad": bool (length,)}."""

            def __init__(self, windows, transform=None):
                self.windows, self.transform = windows, transform

            def __len__(self):
                return len(self.windows)

            def __getitem__(self, i):
                sample = {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in self.windows[i].items()}
                return self.transform(sample) if self.transform is not None else sample

        # picklable (DataLoader workers) as omla_store.TorchWindows, which the module __getattr__ makes
        TorchWindows.__module__, TorchWindows.__qualname__ = __name__, "TorchWindows"
        _TORCH_WINDOWS = TorchWindows
    return _TORCH_WINDOWS


def __getattr__(name):
    if name == "TorchWindows":
        return _torch_windows_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def torch_dataset(store, keys, length=10, pad_before=0, pad_after=None, episodes=None, transform=None):
    """A torch.utils.data.Dataset of Windows(store, keys, ...): each item a dict of tensors (uint8
    images stay uint8, (length, H, W, 3)) with "pad" a bool tensor; `transform(sample)` if given.
    The default collate stacks them to (batch, length, ...). Raises ImportError without torch."""
    cls = _torch_windows_class()
    return cls(Windows(store, keys, length, pad_before, pad_after, episodes), transform)


# -- feature caches (features/<encoder-id>/)


class FeatureCache:
    """A complete, current feature cache: tokens (steps, frame_tokens, D) and f_ve (steps, F) float32,
    rows indexed like the store's, and the group's attributes."""

    def __init__(self, encoder_id, group, attrs, tokens, f_ve):
        self.encoder_id, self.group, self.attrs = encoder_id, group, attrs
        self.tokens, self.f_ve = tokens, f_ve
        self.episodes_done = int(attrs.get("episodes_done", 0))
        self.frame_tokens = int(attrs.get("frame_tokens", 0))
        self.embed = int(attrs.get("embed", 0))
        self.visual_dim = int(attrs.get("visual_dim", 0))

    def __repr__(self):
        return (f"FeatureCache({self.group!r}: tokens {self.tokens.shape}, f_ve {self.f_ve.shape}, "
                f"{self.episodes_done} episodes)")


def list_caches(store):
    """Ids of the feature caches present (features/<id> groups), sorted."""
    root = os.path.join(store.path, "features")
    if not os.path.isdir(root):
        return []
    return sorted(d for d in os.listdir(root) if os.path.isfile(os.path.join(root, d, ".zgroup")))


def store_fingerprint(store, episodes):
    """features::store_fingerprint: identifies the store's first `episodes` episodes (its creation
    record, their ends and tasks); a cache made for other episodes is stale."""
    h = hashlib.sha256()
    created = store.attrs.get("created", {})
    # nlohmann's dump(): compact, keys sorted, UTF-8 unescaped
    h.update(json.dumps(created, separators=(",", ":"), sort_keys=True, ensure_ascii=False).encode("utf-8"))
    for e in range(episodes):
        h.update(struct.pack("<qq", int(store.episode_ends[e]), int(store.episode_task[e])))
    for e in range(episodes):
        h.update(store.tasks[int(store.episode_task[e])].encode("utf-8"))
    return h.hexdigest()


def feature_cache(store, encoder_id=None, verify=True):
    """The feature cache `encoder_id` (default: the only one) of `store` (a Store or a path), as float32
    numpy arrays. Like features::open_cache + read_cache_rows: the cache must be of this format
    version and cover every episode of the store as it is now (`verify` also checks the store
    fingerprint it was made for), and every value must be finite; otherwise a ValueError names the
    cache and says to rerun `omla features`."""
    store = store if isinstance(store, Store) else Store(store)
    hint = f"run `omla features --store {store.path} --base <base>`"
    ids = list_caches(store)
    if encoder_id is None:
        if not ids:
            raise ValueError(f"{store.path}/features: the store has no feature cache; {hint} first")
        if len(ids) > 1:
            raise ValueError(f"{store.path}/features: the store has {len(ids)} feature caches ({', '.join(ids)}); "
                             f"choose one with encoder_id=")
        encoder_id = ids[0]
    elif encoder_id not in ids:
        raise ValueError(f"{store.path}/features/{encoder_id}: the store has no feature cache '{encoder_id}' "
                         f"(caches present: {', '.join(ids) or 'none'}); {hint} first")
    group = f"{store.path}/features/{encoder_id}"
    attrs = _read_json(os.path.join(group, ".zattrs"))
    version = attrs.get("format_version", 0)
    if version != CACHE_FORMAT_VERSION:
        raise ValueError(f"{group}/.zattrs: the cache has format version {version} but this reader reads version "
                         f"{CACHE_FORMAT_VERSION}; {hint} to rebuild it")
    done = int(attrs.get("episodes_done", 0))
    if not 0 <= done <= store.num_episodes or (verify and attrs.get("store_fingerprint") != store_fingerprint(store, done)):
        raise ValueError(f"{group}: the store's episodes changed since the cache was made (it covers {done} episodes, "
                         f"the store has {store.num_episodes}); {hint} to rebuild it")
    if done != store.num_episodes:
        raise ValueError(f"{group}: the cache covers {done} of the store's {store.num_episodes} episodes; {hint} to complete it")
    T_tok, D, F = (int(attrs.get(k, 0)) for k in ("frame_tokens", "embed", "visual_dim"))
    out = {}
    for name, row_shape in (("tokens", (T_tok, D)), ("f_ve", (F,))):
        directory = f"{group}/{name}"
        if min(row_shape) <= 0:
            raise ValueError(f"{group}/.zattrs: the cache's attributes give {name} rows of shape {list(row_shape)} "
                             f"(frame_tokens, embed and visual_dim must be positive)")
        if not os.path.isfile(os.path.join(directory, ".zarray")):
            raise ValueError(f"{directory}: the cache has no array '{name}'; {hint} to rebuild it")
        a = _open_array(directory, f"the cache's {name}")
        if tuple(a.shape[1:]) != row_shape or a.ndim != len(row_shape) + 1:
            raise ValueError(f"{directory}: array shape {list(a.shape)} does not match the cache's attributes "
                             f"(steps, {list(row_shape)})")
        if a.dtype.kind != "f" or a.dtype.itemsize not in (2, 4):
            raise ValueError(f"{directory}: features must be float16 or float32, are {a.dtype}")
        if a.shape[0] < store.num_steps:
            raise ValueError(f"{directory}: has {a.shape[0]} rows, fewer than the {store.num_steps} the store's steps need "
                             f"(a truncated cache?); {hint} to rebuild it")
        values = _native(a[: store.num_steps]).astype(np.float32)
        finite = np.isfinite(values.reshape(store.num_steps, -1))
        if not finite.all():
            r, col = (int(x[0]) for x in np.nonzero(~finite))
            e = int(np.searchsorted(store.episode_ends, r, side="right"))
            raise ValueError(f"{directory}: row {r} (episode {e}, step {r - int(store.episode_starts[e])}) column {col} is "
                             f"{values.reshape(store.num_steps, -1)[r, col]}: the features must be finite; recompute them")
        out[name] = values
    return FeatureCache(encoder_id, group, attrs, out["tokens"], out["f_ve"])
