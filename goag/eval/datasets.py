"""Object datasets on disk: YCB and ContactDB/MultiDex folders, and set lists that name their objects.

goag ships no third-party object set; these loaders find the objects in folders the user downloaded.

Layouts (``root`` is the folder given by the user, e.g. ``--ycb-root``):

- **YCB** (``layout="ycb"``): one folder per object, ``<root>/<id>_<name>/`` (``011_banana``), holding
  one or several scans: ``google_16k/textured.obj``, ``google_16k/nontextured.stl``, ``tsdf/…``,
  ``poisson/…``. The best mesh per object is picked in the order of :data:`YCB_MESH_PREFERENCE`,
  then any other mesh in the folder (shallowest first). Folders without the numeric prefix
  (``<root>/<name>/<name>.stl``, as MultiDex repackages YCB) are accepted too.
- **ContactDB / MultiDex** (``layout="contactdb"``): ``<root>/<name>/<name>.stl`` or
  ``<root>/<name>.stl`` (any mesh extension of :data:`goag.plan.objects.MESH_EXTENSIONS`).

Dataset set lists (UTF-8, ``#`` comments, blank lines ignored) name one object per line as
``<dataset>/<name>`` (``contactdb/apple``, ``ycb/baseball``; a YCB name may keep its id,
``ycb/055_baseball``), resolved against one root per dataset by :func:`resolve_set_list`. A line
with a mesh or point-cloud extension is a path, relative to the list file (the format of
:func:`goag.plan.objects.load_object_set`), so plain and dataset entries can be mixed.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from ..errors import GoagError
from ..plan.objects import MESH_EXTENSIONS, SUPPORTED_EXTENSIONS

__all__ = [
    "DATASET_LAYOUTS",
    "YCB_MESH_PREFERENCE",
    "DatasetError",
    "DatasetObject",
    "find_contactdb_objects",
    "find_objects",
    "find_ycb_objects",
    "is_dataset_entry",
    "resolve_set_list",
]

Layout = Literal["ycb", "contactdb"]

DATASET_LAYOUTS: dict[str, Layout] = {"ycb": "ycb", "contactdb": "contactdb"}
"""The layout of each dataset name a set list may use."""

YCB_MESH_PREFERENCE: tuple[str, ...] = (
    "google_16k/textured.obj",
    "google_16k/nontextured.stl",
    "google_16k/nontextured.ply",
    "google_64k/textured.obj",
    "google_64k/nontextured.stl",
    "google_64k/nontextured.ply",
    "google_512k/textured.obj",
    "google_512k/nontextured.stl",
    "google_512k/nontextured.ply",
    "tsdf/textured.obj",
    "tsdf/nontextured.stl",
    "tsdf/nontextured.ply",
    "poisson/textured.obj",
    "poisson/nontextured.stl",
    "poisson/nontextured.ply",
)
"""Meshes of a YCB object folder, best first: the 16k-face Google scan is watertight, metric and
light enough for the SDF grid and the convex decomposition; the TSDF and Poisson reconstructions
(from the Kinect scans) are coarser."""

_YCB_ID = re.compile(r"^(\d{3})_(.+)$")


class DatasetError(GoagError):
    """A dataset root or set list that cannot be resolved; the message lists every problem."""


@dataclass(frozen=True)
class DatasetObject:
    """One object file found in a dataset folder or named by a set list."""

    name: str
    """Object name without a dataset id (``banana`` for YCB's ``011_banana``)."""
    path: Path
    """The mesh (or point-cloud) file, in metres as the dataset ships it."""
    source: str
    """Where it came from: the dataset name (``ycb``, ``contactdb``, …) or ``list`` / ``folder``."""


def _ycb_name(folder_name: str) -> str:
    match = _YCB_ID.match(folder_name)
    return match.group(2) if match else folder_name


def _meshes_under(folder: Path) -> list[Path]:
    """Mesh files under ``folder``, shallowest first, then by path."""
    found = [p for p in folder.rglob("*") if p.is_file() and p.suffix.lower() in MESH_EXTENSIONS]
    return sorted(found, key=lambda p: (len(p.relative_to(folder).parts), str(p)))


def _best_ycb_mesh(folder: Path) -> Path | None:
    for relative in YCB_MESH_PREFERENCE:
        candidate = folder / relative
        if candidate.is_file():
            return candidate
    meshes = _meshes_under(folder)
    named = [m for m in meshes if m.stem in (folder.name, _ycb_name(folder.name))]
    return (named or meshes or [None])[0]


def _check_root(root: Path, what: str) -> Path:
    root = Path(root).expanduser()
    if not root.is_dir():
        raise DatasetError(f"{what} root {root} is not a folder")
    return root


def find_ycb_objects(root: str | Path, source: str = "ycb") -> list[DatasetObject]:
    """Every object of a YCB-style folder (``<root>/<id>_<name>/…``), its best mesh each.

    Sub-folders without any mesh are skipped. Sorted by name.
    """
    root = _check_root(Path(root), "YCB")
    objects = []
    for folder in sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")):
        mesh = _best_ycb_mesh(folder)
        if mesh is not None:
            objects.append(DatasetObject(_ycb_name(folder.name), mesh, source))
    return sorted(objects, key=lambda o: o.name)


def find_contactdb_objects(root: str | Path, source: str = "contactdb") -> list[DatasetObject]:
    """Every object of a ContactDB/MultiDex-style folder: ``<root>/<name>/<name>.<ext>`` or
    ``<root>/<name>.<ext>`` (the folder form wins when both exist). Sorted by name."""
    root = _check_root(Path(root), "ContactDB")
    by_name: dict[str, Path] = {}
    for path in sorted(root.iterdir()):
        if path.is_file() and path.suffix.lower() in MESH_EXTENSIONS:
            by_name.setdefault(path.stem, path)
    for folder in sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")):
        meshes = _meshes_under(folder)
        named = [m for m in meshes if m.stem == folder.name]
        if named or meshes:
            by_name[folder.name] = (named or meshes)[0]
    return [DatasetObject(name, path, source) for name, path in sorted(by_name.items())]


def find_objects(
    root: str | Path, layout: Layout | Literal["auto"] = "auto", source: str | None = None
) -> list[DatasetObject]:
    """Every object in a dataset folder.

    Args:
        root: the folder.
        layout: ``ycb``, ``contactdb``, or ``auto``: a folder whose sub-folders are all dataset names
            (``ycb/``, ``contactdb/``, as GenDexGrasp's ``data/object``) is read as each of them;
            else YCB when a sub-folder is named ``<id>_<name>``, else ContactDB (which also reads
            a flat folder of meshes).
        source: the ``source`` of the returned objects (default: the layout's name, or ``folder``
            for ``auto``).
    """
    root = _check_root(Path(root), "object")
    if layout == "auto":
        subdirs = [p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")]
        if subdirs and all(p.name in DATASET_LAYOUTS for p in subdirs):
            return [
                o
                for p in sorted(subdirs)
                for o in find_objects(p, DATASET_LAYOUTS[p.name], source=source or p.name)
            ]
        is_ycb = any(_YCB_ID.match(p.name) for p in subdirs)
        layout = "ycb" if is_ycb else "contactdb"
        source = source or "folder"
    finder = find_ycb_objects if layout == "ycb" else find_contactdb_objects
    return finder(root, source or layout)


def is_dataset_entry(entry: str) -> bool:
    """True for a ``<dataset>/<name>`` set-list entry, False for a file path (it has a file extension)."""
    return Path(entry).suffix.lower() not in SUPPORTED_EXTENSIONS


def _entries(path: Path) -> list[tuple[int, str]]:
    out = []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        entry = line.split("#", 1)[0].strip()
        if entry:
            out.append((number, entry))
    return out


def resolve_set_list(
    path: str | Path,
    roots: Mapping[str, str | Path | None] | None = None,
) -> list[DatasetObject]:
    """The objects a set list names, found in the given dataset roots.

    Args:
        path: the set list (format in the module docstring).
        roots: dataset name → root folder (``{"ycb": "~/data/ycb", "contactdb": …}``); ``None``
            values count as not given. The layout of a dataset comes from :data:`DATASET_LAYOUTS`
            (an unknown dataset name is read with ``layout="auto"``).

    Returns:
        One :class:`DatasetObject` per entry, in the list's order.

    Raises:
        DatasetError: listing every entry that could not be resolved (with its line number), where it
            was looked for, and close names when there are any.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: no such set-list file")
    given = {k: Path(v).expanduser() for k, v in (roots or {}).items() if v is not None}
    entries = _entries(path)
    if not entries:
        raise DatasetError(f"{path}: the set list names no objects")
    indexes: dict[str, dict[str, DatasetObject]] = {}
    problems: list[str] = []
    out: list[DatasetObject] = []
    for number, entry in entries:
        where = f"{path}:{number}: {entry!r}"
        if not is_dataset_entry(entry):
            file = Path(entry) if Path(entry).is_absolute() else path.parent / entry
            if file.is_file():
                out.append(DatasetObject(file.stem, file, "list"))
            else:
                problems.append(f"{where} not found (looked for {file})")
            continue
        dataset, _, name = entry.partition("/")
        if not name or "/" in name:
            problems.append(f"{where} is neither a file path nor '<dataset>/<name>'")
            continue
        if dataset not in given:
            flag = f"--{dataset}-root" if dataset in DATASET_LAYOUTS else "a root for it"
            problems.append(f"{where} needs the {dataset} dataset: pass {flag}")
            continue
        if dataset not in indexes:
            try:
                found = find_objects(given[dataset], DATASET_LAYOUTS.get(dataset, "auto"), source=dataset)
            except DatasetError as error:
                problems.append(f"{where}: {error}")
                indexes[dataset] = {}
                continue
            indexes[dataset] = {o.name: o for o in found}
        index = indexes[dataset]
        key = _ycb_name(name) if DATASET_LAYOUTS.get(dataset) == "ycb" else name
        if key in index:
            out.append(index[key])
            continue
        close = difflib.get_close_matches(key, list(index), n=3)
        hint = f"; close names: {', '.join(close)}" if close else ""
        problems.append(
            f"{where} not found in {given[dataset]} ({len(index)} objects there, "
            f"{_layout_help(DATASET_LAYOUTS.get(dataset, 'auto'), key)}){hint}"
        )
    if problems:
        raise DatasetError(
            f"{path}: {len(problems)} of {len(entries)} objects could not be resolved:\n  "
            + "\n  ".join(problems)
        )
    return out


def _layout_help(layout: str, name: str) -> str:
    if layout == "ycb":
        return f"looked for <id>_{name}/ or {name}/ holding a mesh such as google_16k/textured.obj"
    if layout == "contactdb":
        return f"looked for {name}/{name}.stl or {name}.stl (any of {' '.join(MESH_EXTENSIONS)})"
    return f"looked for a mesh named {name}"
