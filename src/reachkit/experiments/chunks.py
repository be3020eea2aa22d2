"""Resumable runs: results written to disk chunk by chunk, finished chunks skipped.

A long sweep (e.g. the millions of trajectories of a full-size run) maps a
function over the items in chunks. Each finished chunk is stored as
``folder/chunk_00012.npz``; a rerun after an interruption loads the chunks that
exist and computes only the others. ``folder/manifest.json`` records the
caller's configuration, the chunk size and a fingerprint of the items, so a
changed configuration never silently reuses stale chunks.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

Items = np.ndarray | Mapping[str, np.ndarray]
ChunkFunction = Callable[[Any], Mapping[str, np.ndarray]]

MANIFEST = "manifest.json"


def chunk_path(folder: Path, index: int) -> Path:
    """Where chunk `index` is stored: ``folder/chunk_00012.npz``."""
    return Path(folder) / f"chunk_{index:05d}.npz"


def _as_arrays(items: Items) -> dict[str, np.ndarray]:
    """The items as named arrays with one common leading (item) axis."""
    arrays = (
        {k: np.asarray(v) for k, v in items.items()}
        if isinstance(items, Mapping)
        else {"items": np.asarray(items)}
    )
    lengths = {k: (v.shape[0] if v.ndim else None) for k, v in arrays.items()}
    if not arrays or None in lengths.values() or len(set(lengths.values())) != 1:
        raise ValueError(f"items must be arrays with one common leading length, got {lengths}")
    return arrays


def _fingerprint(arrays: dict[str, np.ndarray]) -> str:
    """SHA-256 of the items' names, dtypes, shapes and bytes."""
    digest = hashlib.sha256()
    for key in sorted(arrays):
        value = np.ascontiguousarray(arrays[key])
        digest.update(f"{key}:{value.dtype.str}:{value.shape};".encode())
        digest.update(value.tobytes())
    return digest.hexdigest()


def _manifest(config: Mapping | None, chunk_size: int, arrays: dict[str, np.ndarray]) -> dict:
    """The manifest of a run, normalised through JSON (tuples become lists)."""
    manifest = {
        "config": {} if config is None else dict(config),
        "chunk_size": chunk_size,
        "n_items": len(next(iter(arrays.values()))),
        "items_sha256": _fingerprint(arrays),
    }
    try:
        return json.loads(json.dumps(manifest, sort_keys=True))
    except TypeError as error:
        raise TypeError(f"the chunked run's config must be JSON-serialisable: {error}") from None


def _prepare(folder: Path, manifest: dict, restart: bool) -> None:
    """Create `folder` with `manifest`, or check that the one there matches.

    A mismatch, or chunks without a manifest, raise ValueError unless `restart`,
    which discards the old chunks.
    """
    path = folder / MANIFEST
    chunks = sorted(folder.glob("chunk_*.npz"))
    stored = json.loads(path.read_text()) if path.exists() else None
    if stored == manifest:
        return
    if (stored is not None or chunks) and not restart:
        differing = (
            "no manifest"
            if stored is None
            else ", ".join(k for k in manifest if stored.get(k) != manifest[k])
        )
        raise ValueError(
            f"{folder} holds chunks of a different run ({differing} differ); "
            "delete the folder or pass restart=True to discard them"
        )
    for chunk in chunks:
        chunk.unlink()
    folder.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(manifest, indent=2, sort_keys=True))


def _save_atomically(path: Path, arrays: Mapping[str, np.ndarray]) -> None:
    """Write an .npz so that an interruption never leaves a partial chunk behind."""
    partial = path.with_name(path.name + ".partial")
    with open(partial, "wb") as file:
        np.savez(file, **arrays)
    os.replace(partial, path)


def _compute_chunk(fn: ChunkFunction, chunk: Any, length: int) -> dict[str, np.ndarray]:
    """fn(chunk) as NumPy arrays, checked to lead with the chunk's length."""
    out = {k: np.asarray(v) for k, v in fn(chunk).items()}
    wrong = {k: v.shape for k, v in out.items() if v.ndim == 0 or v.shape[0] != length}
    if not out or wrong:
        raise ValueError(
            f"a chunk function must return arrays leading with the chunk length {length}; "
            f"got {wrong or 'nothing'}"
        )
    return out


def run_chunks(
    items: Items,
    fn: ChunkFunction,
    folder: Path | None,
    chunk_size: int,
    *,
    config: Mapping | None = None,
    restart: bool = False,
    on_chunk: Callable[[int, int], None] | None = None,
) -> dict[str, np.ndarray]:
    """Map `fn` over `items` in chunks stored in `folder`, resuming a previous run.

    Main arguments
    --------------
    items: an array whose leading axis indexes the items, or a mapping of such
        arrays (all of one leading length).
    fn: maps a chunk (a slice of `items`: an array, or a dict of arrays) to a
        mapping of arrays that lead with the chunk's length. It must be
        deterministic for a resumed run to equal an uninterrupted one.
    folder: where the chunks (``chunk_00000.npz``, ...) and ``manifest.json`` go;
        None computes every chunk in memory and writes nothing (the same numbers,
        e.g. for the short runs of an experiment whose long run is resumable).
    chunk_size: items per chunk (the last chunk may be shorter).

    Other arguments
    ---------------
    config: JSON-serialisable parameters of the run, recorded in the manifest
        beside the chunk size and a fingerprint of the items. A rerun with a
        different manifest raises ValueError instead of reusing stale chunks.
    restart: discard the chunks of a different run instead of raising.
    on_chunk: called as on_chunk(done, total) after each chunk, loaded or
        computed (for a progress bar).

    Returns the chunks' arrays concatenated along the leading axis.
    """
    if not (isinstance(chunk_size, int) and chunk_size >= 1):
        raise ValueError(f"chunk_size must be a positive integer, got {chunk_size!r}")
    arrays = _as_arrays(items)
    if folder is not None:
        folder = Path(folder)
        _prepare(folder, _manifest(config, chunk_size, arrays), restart)
    n_items = len(next(iter(arrays.values())))
    starts = range(0, n_items, chunk_size)
    results = []
    for index, start in enumerate(starts):
        path = None if folder is None else chunk_path(folder, index)
        if path is not None and path.exists():
            with np.load(path) as stored:
                results.append(dict(stored))
        else:
            part = {k: v[start : start + chunk_size] for k, v in arrays.items()}
            chunk = part if isinstance(items, Mapping) else part["items"]
            results.append(_compute_chunk(fn, chunk, len(next(iter(part.values())))))
            if path is not None:
                _save_atomically(path, results[-1])
        if on_chunk is not None:
            on_chunk(index + 1, len(starts))
    return {k: np.concatenate([r[k] for r in results]) for k in results[0]} if results else {}
