"""Convex decomposition of object meshes (CoACD), cached on disk per mesh and parameters.

MuJoCo collides meshes through their convex hulls, so a concave object (a mug, a duck) needs
several convex parts to be grasped faithfully. CoACD runs in a child process with a time limit;
when it fails or runs out of time the object falls back to its single convex hull, the result
records which method produced it, and a :class:`DecompositionWarning` says so: a hull fills a mug's
cavity and handle, so every finger inside them counts as penetrating. A failure is cached (the same
mesh fails again); a time-out is not, because it depends on the machine and its load rather than
on the mesh, and a later call tries again. Convex meshes skip CoACD altogether.

The demo objects' decompositions ship with goag (``objects/decompositions/``, written by
:func:`ship_decompositions`): they are read before anything is computed, whatever CoACD version is
installed, so the first physics test of a demo object does not wait for CoACD on any machine.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import subprocess
import sys
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from ...files import atomic_write
from ...paths import CACHE_DIR, OBJECTS_ROOT

_CACHE_FORMAT = "goag-decomposition-v1"

_TIMED_OUT = "CoACD ran over"
"""Start of the note of a time-out fallback: such cache entries (written before time-outs stopped
being cached) are computed again."""


class DecompositionWarning(UserWarning):
    """An object is simulated as its single convex hull because CoACD failed or ran out of time."""


_COACD_SCRIPT = """
import sys
import numpy as np
import coacd
coacd.set_log_level("error")
data = np.load(sys.argv[1])
mesh = coacd.Mesh(data["vertices"], data["faces"])
parts = coacd.run_coacd(
    mesh, threshold=float(data["threshold"]), max_convex_hull=int(data["max_parts"]), seed=int(data["seed"])
)
out = {}
for i, (v, f) in enumerate(parts):
    out[f"vertices_{i}"] = np.asarray(v, dtype=np.float64)
    out[f"faces_{i}"] = np.asarray(f, dtype=np.int64)
np.savez(sys.argv[2], count=np.int64(len(parts)), **out)
"""


@dataclass(frozen=True, eq=False)
class ConvexDecomposition:
    """Convex parts of an object mesh, in the mesh frame.

    ``parts`` holds (vertices (V_i, 3) [m], faces (T_i, 3)) per part; ``method`` is ``"convex"``
    (the mesh is convex and is its own single part), ``"coacd"`` or ``"convex_hull"`` (the
    fallback; ``note`` says why); ``key`` is the cache key (mesh hash + parameters).
    """

    parts: tuple[tuple[np.ndarray, np.ndarray], ...]
    method: str
    key: str
    note: str = ""

    def __len__(self) -> int:
        return len(self.parts)


SHIPPED_DIR: Path = OBJECTS_ROOT / "decompositions"
"""The shipped decompositions of the demo objects (``<mesh hash>-<parameter hash>.npz``)."""


def default_cache_dir() -> Path:
    """``decompositions/`` in goag's cache folder (:mod:`goag.paths`)."""
    return CACHE_DIR / "decompositions"


def mesh_hash(mesh: trimesh.Trimesh) -> str:
    """Hash of a mesh's vertices and faces (exact bytes; the same file gives the same hash)."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    return h.hexdigest()[:20]


def _coacd_version() -> str:
    try:
        return importlib.metadata.version("coacd")
    except importlib.metadata.PackageNotFoundError:
        return "missing"


def _hull_part(mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    hull = mesh.convex_hull
    return np.asarray(hull.vertices, dtype=np.float64), np.asarray(hull.faces, dtype=np.int64)


def _run_coacd(
    mesh: trimesh.Trimesh, threshold: float, max_parts: int, timeout: float | None, seed: int
) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """CoACD in a child Python process (killed after ``timeout`` seconds)."""
    with tempfile.TemporaryDirectory(prefix="goag-coacd-") as tmp:
        src, dst = Path(tmp) / "in.npz", Path(tmp) / "out.npz"
        np.savez(
            src,
            vertices=np.asarray(mesh.vertices, dtype=np.float64),
            faces=np.asarray(mesh.faces, dtype=np.int64),
            threshold=np.float64(threshold),
            max_parts=np.int64(max_parts),
            seed=np.int64(seed),
        )
        proc = subprocess.run(
            [sys.executable, "-c", _COACD_SCRIPT, str(src), str(dst)],
            capture_output=True,
            text=True,
            timeout=timeout,
            check=False,
        )
        if proc.returncode != 0:
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["no output"]
            raise RuntimeError(f"CoACD exited with status {proc.returncode}: {tail[0]}")
        with np.load(dst) as out:
            count = int(out["count"])
            parts = tuple((out[f"vertices_{i}"], out[f"faces_{i}"]) for i in range(count))
    parts = tuple((v, f) for v, f in parts if len(v) >= 4)
    if not parts:
        raise RuntimeError("CoACD returned no part with 4 or more vertices")
    return parts


def _keys(mesh: trimesh.Trimesh, threshold: float, max_parts: int, seed: int) -> tuple[str, str]:
    """(cache key, shipped key) of a mesh's decomposition: the cache's names the CoACD version
    too (a new version computes again), the shipped one does not (it is used by every version)."""
    params = f"{threshold!r}|{max_parts}|{seed}"
    digest = mesh_hash(mesh)

    def key(text: str) -> str:
        return f"{digest}-{hashlib.sha256(text.encode()).hexdigest()[:8]}"

    return key(f"{params}|coacd {_coacd_version()}"), key(params)


def _save(path: Path, dec: ConvexDecomposition) -> None:
    arrays: dict[str, np.ndarray] = {
        "format": np.array(_CACHE_FORMAT),
        "method": np.array(dec.method),
        "note": np.array(dec.note),
        "coacd": np.array(_coacd_version()),
        "count": np.array(len(dec.parts), dtype=np.int64),
    }
    for i, (v, f) in enumerate(dec.parts):
        arrays[f"vertices_{i}"] = v
        arrays[f"faces_{i}"] = f
    atomic_write(path, lambda f: np.savez_compressed(f, **arrays))  # type: ignore[arg-type]


def _load(path: Path, key: str) -> ConvexDecomposition | None:
    try:
        with np.load(path, allow_pickle=False) as data:
            if str(data["format"]) != _CACHE_FORMAT:
                return None
            if str(data["note"]).startswith(_TIMED_OUT):
                return None
            count = int(data["count"])
            parts = tuple((data[f"vertices_{i}"], data[f"faces_{i}"]) for i in range(count))
            return ConvexDecomposition(parts, str(data["method"]), key, str(data["note"]))
    except (OSError, KeyError, ValueError):
        return None


def convex_decomposition(
    mesh: trimesh.Trimesh,
    *,
    threshold: float = 0.05,
    max_parts: int = 16,
    timeout: float | None = 600.0,
    seed: int = 0,
    cache_dir: Path | str | None = None,
    use_cache: bool = True,
    shipped_dir: Path | str | None = SHIPPED_DIR,
) -> ConvexDecomposition:
    """Convex parts of ``mesh`` for collision (mesh frame), from the cache when possible.

    Args:
        mesh: object surface [m].
        threshold: CoACD concavity threshold (smaller: more, tighter parts).
        max_parts: CoACD's maximum number of convex hulls after merging.
        timeout: seconds CoACD may run before the convex hull is used instead (not cached, and
            warned about); None: no limit.
        seed: CoACD's random seed (the decomposition is deterministic for a given seed).
        cache_dir: cache folder (default :func:`default_cache_dir`); files are
            ``<mesh hash>-<parameter hash>.npz``, written atomically.
        use_cache: read and write the cache.
        shipped_dir: folder of shipped decompositions, read first (default :data:`SHIPPED_DIR`,
            the demo objects'; None: none).
    """
    key, shipped_key = _keys(mesh, threshold, max_parts, seed)
    if shipped_dir is not None and (Path(shipped_dir) / f"{shipped_key}.npz").is_file():
        shipped = _load(Path(shipped_dir) / f"{shipped_key}.npz", shipped_key)
        if shipped is not None:
            return shipped
    path = Path(cache_dir if cache_dir is not None else default_cache_dir()) / f"{key}.npz"
    if use_cache and path.is_file():
        cached = _load(path, key)
        if cached is not None:
            return cached

    if mesh.is_watertight and mesh.is_convex:
        dec = ConvexDecomposition((_hull_part(mesh),), "convex", key)
    else:
        try:
            dec = ConvexDecomposition(_run_coacd(mesh, threshold, max_parts, timeout, seed), "coacd", key)
        except subprocess.TimeoutExpired:
            dec = ConvexDecomposition((_hull_part(mesh),), "convex_hull", key, f"{_TIMED_OUT} {timeout:g} s")
        except (RuntimeError, OSError, ValueError) as exc:
            dec = ConvexDecomposition((_hull_part(mesh),), "convex_hull", key, f"CoACD failed: {exc}")
        if dec.method == "convex_hull":
            warnings.warn(
                f"mesh {key.split('-')[0]} ({len(mesh.faces)} faces) is simulated as its convex hull: "
                f"{dec.note}. Its concavities (a cup's cavity, a handle's hole) are solid to the "
                "physics test; give CoACD more time (PhysicsProtocol.coacd_timeout) or a cleaner mesh",
                DecompositionWarning,
                stacklevel=2,
            )
    if use_cache and not dec.note.startswith(_TIMED_OUT):
        _save(path, dec)
    return dec


def ship_decompositions(
    meshes: dict[str, trimesh.Trimesh],
    folder: Path | str = SHIPPED_DIR,
    *,
    threshold: float = 0.05,
    max_parts: int = 16,
    timeout: float | None = None,
    seed: int = 0,
) -> dict[str, Path]:
    """Decompose each mesh (name → mesh) and write it to ``folder`` under its shipped key, for
    :func:`convex_decomposition` to read on every machine; returns name → file written. Meshes
    whose decomposition fell back to the convex hull are refused (a shipped file must be the
    real one)."""
    written: dict[str, Path] = {}
    for name, mesh in meshes.items():
        dec = convex_decomposition(
            mesh,
            threshold=threshold,
            max_parts=max_parts,
            timeout=timeout,
            seed=seed,
            use_cache=False,
            shipped_dir=None,
        )
        if dec.method == "convex_hull":
            raise RuntimeError(f"{name}: CoACD gave no decomposition ({dec.note})")
        _, shipped_key = _keys(mesh, threshold, max_parts, seed)
        path = Path(folder) / f"{shipped_key}.npz"
        _save(path, ConvexDecomposition(dec.parts, dec.method, shipped_key, dec.note))
        written[name] = path
    return written
