"""Where a tab's object comes from: the shared demo objects, the object given at start, or a file
uploaded in the tab (checked before it is loaded)."""

from __future__ import annotations

import re
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import trimesh

from goag.plan.objects import MESH_EXTENSIONS, GraspObject, ObjectLoadError, load_object

from .errors import WorkbenchError

if TYPE_CHECKING:
    from .state import Resources


@dataclass(frozen=True)
class UploadedObject:
    """An object uploaded in a tab."""

    label: str
    """The file's name, as uploaded."""
    obj: GraspObject
    """The loaded object."""


def _face_count(path: Path) -> int:
    """Triangles in a mesh file (0 for a point cloud or a file trimesh cannot read: the loader
    then says what is wrong), read without processing the mesh."""
    if path.suffix.lower() not in MESH_EXTENSIONS:
        return 0
    try:
        geometry = trimesh.load(path, process=False)
    except Exception:  # noqa: BLE001 - load_object reports unreadable files with its own message
        return 0
    parts = geometry.geometry.values() if isinstance(geometry, trimesh.Scene) else [geometry]
    return sum(len(getattr(part, "faces", ())) for part in parts)


class ObjectSource:
    """The object a tab shows and where it came from. A refused load raises
    :class:`WorkbenchError` and leaves the object shown in place."""

    def __init__(
        self,
        resources: Resources,
        object_name: str,
        max_upload_bytes: int = 20 * 1024 * 1024,
        max_upload_faces: int = 500_000,
    ) -> None:
        self.resources = resources
        self.max_upload_bytes = max_upload_bytes
        """Largest accepted upload [bytes]."""
        self.max_upload_faces = max_upload_faces
        """Most triangles an uploaded mesh may have."""
        self.obj: GraspObject = resources.demo_object(object_name)
        """The object shown."""
        self.label = object_name
        """Its name in the panel (a demo name, the path given at start, or the uploaded file's name)."""
        self.start_label = object_name
        """The object the tab started with (a demo name, or a path given at start)."""
        self.uploaded: UploadedObject | None = None
        """The tab's last uploaded object, which it can go back to."""

    def choices(self) -> list[str]:
        """The demo objects by name, and the object given at start if it is none of them."""
        names = list(self.resources.demo_objects())
        return names if self.start_label in names else [*names, self.start_label]

    @property
    def showing_upload(self) -> bool:
        """Whether the object shown is the tab's uploaded one."""
        return self.uploaded is not None and self.obj is self.uploaded.obj

    def load_demo(self, name: str) -> GraspObject:
        """Show a demo object (``WorkbenchError`` lists the known ones)."""
        return self._show(self.resources.demo_object(name), name)

    def load_uploaded_again(self) -> GraspObject:
        """Go back to the tab's last uploaded object."""
        if self.uploaded is None:
            raise WorkbenchError("no object was uploaded in this tab")
        return self._show(self.uploaded.obj, self.uploaded.label)

    def load_upload(self, filename: str, content: bytes) -> list[str]:
        """Load an uploaded mesh or point cloud and show it; returns the loader's warnings."""
        size_mb = len(content) / 2**20
        limit_mb = self.max_upload_bytes / 2**20
        if len(content) > self.max_upload_bytes:
            raise WorkbenchError(
                f"{filename}: {size_mb:.1f} MB is over the upload limit of {limit_mb:.0f} MB"
            )
        if not content:
            raise WorkbenchError(f"{filename}: the file is empty")
        base = Path(filename).name
        stem = re.sub(r"[^A-Za-z0-9_.\-]", "_", Path(base).stem) or "upload"
        with tempfile.TemporaryDirectory(prefix="goag-upload-") as folder:
            path = Path(folder) / f"{stem}{Path(base).suffix.lower()}"
            path.write_bytes(content)
            faces = _face_count(path)
            if faces > self.max_upload_faces:
                raise WorkbenchError(
                    f"{base}: {faces:,} faces is over the upload limit of {self.max_upload_faces:,} "
                    "(preparing the object would take minutes): simplify the mesh first, e.g. with "
                    "quadric edge collapse decimation in MeshLab or Blender's Decimate modifier"
                )
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                try:
                    obj = load_object(path, name=stem, cache_dir=None)
                except ObjectLoadError as exc:
                    raise WorkbenchError(str(exc).replace(str(path), base)) from exc
                except Exception as exc:  # noqa: BLE001 - a broken file must not take the tab down
                    raise WorkbenchError(
                        f"{base}: could not be loaded ({type(exc).__name__}: {exc})"
                    ) from exc
                if obj.mesh is None:
                    # The optimiser queries the SDF at every step: a grid beats a neighbour search.
                    obj = obj.with_sdf_grid()
        self.uploaded = UploadedObject(base, obj)
        self._show(obj, base)
        return [str(w.message).replace(str(path), base) for w in caught]

    def _show(self, obj: GraspObject, label: str) -> GraspObject:
        self.obj, self.label = obj, label
        return obj
