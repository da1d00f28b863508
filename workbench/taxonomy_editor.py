"""Editing one gripper's taxonomy in a tab: the grasp type and region shown, the picked handprint
points, the edits with their undo, and the atomic save that refuses to lose another tab's edits."""

from __future__ import annotations

import hashlib
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from goag.files import atomic_write
from goag.hand.gripper import Gripper
from goag.hand.taxonomy import TAXONOMY_FILE, Region, Taxonomy, TaxonomyError
from goag.learn.data import SampleGenerator

from .errors import WorkbenchError

if TYPE_CHECKING:
    from .state import Resources

BACKUP_SUFFIX = ".bak"
"""Saving a taxonomy first keeps the previous file as ``taxonomy.json.bak``."""

UNDO_DEPTH = 100
"""Taxonomy edits that can be undone."""


class TaxonomyChangedOnDisk(WorkbenchError):
    """A save was refused: the taxonomy file changed since the session read it."""


def _read_text(path: Path) -> str | None:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None


def _text_digest(text: str | None) -> str | None:
    return None if text is None else hashlib.sha256(text.encode("utf-8")).hexdigest()


def read_taxonomy(gripper: Gripper) -> tuple[Taxonomy, str | None]:
    """The gripper's taxonomy file, parsed, and the fingerprint of the text it was parsed from
    (one read, so the two agree)."""
    path = gripper.folder / TAXONOMY_FILE
    text = _read_text(path)
    if text is None:
        raise TaxonomyError(f"{path}: no taxonomy file")
    return Taxonomy.from_json(text, gripper, where=str(path)), _text_digest(text)


class TaxonomyEditor:
    """One tab's edits of a gripper's taxonomy file. Edits raise :class:`WorkbenchError` (or
    ``TaxonomyError``) with a message for the panel when refused; the taxonomy is then unchanged.

    A save checks the file and writes it under ``resources.file_lock``, shared by every tab;
    ``generator`` draws the example contacts."""

    def __init__(self, gripper: Gripper, resources: Resources, generator: torch.Generator) -> None:
        self.gripper = gripper
        self.resources = resources
        self.generator = generator
        taxonomy, digest = read_taxonomy(gripper)
        self.taxonomy = taxonomy
        """The taxonomy as edited."""
        self.saved_taxonomy = taxonomy
        """The taxonomy of the file, as last read or written."""
        self._digest = digest
        self.history: list[Taxonomy] = []
        """Earlier taxonomies, for undo (at most ``UNDO_DEPTH``)."""
        self.grasp_type = taxonomy.grasp_type_names[0]
        """The grasp type shown."""
        self.region = taxonomy.region_names(self.grasp_type)[0]
        """The region being edited (of the shown type)."""
        self.selection = np.zeros(len(gripper.handprint.points), dtype=bool)
        """(N,) the picked handprint points."""
        self.examples = np.zeros(0, dtype=np.int64)
        """Handprint indices of the example contacts shown."""

    # What is shown ------------------------------------------------------------------------------

    def select_type(self, name: str) -> None:
        regions = self.taxonomy.region_names(name)
        self.grasp_type = name
        if self.region not in regions:
            self.region = regions[0]
        self.examples = np.zeros(0, dtype=np.int64)

    def select_region(self, name: str) -> None:
        if name not in self.taxonomy.region_names(self.grasp_type):
            raise WorkbenchError(f"grasp type '{self.grasp_type}' has no region '{name}'")
        self.region = name

    def type_mask(self) -> np.ndarray:
        """(N,) bool: the admissible points of the shown grasp type."""
        return self.taxonomy.type_mask(self.grasp_type).cpu().numpy()

    def region_mask(self) -> np.ndarray:
        """(N,) bool: the points of the region being edited."""
        return self.taxonomy.region_mask(self.grasp_type, self.region).cpu().numpy()

    def resample_examples(self, q: np.ndarray) -> np.ndarray:
        """Example contact points (handprint indices) of the shown type at joint values ``q`` (D,),
        drawn as the training data draws them."""
        basis = self.resources.workspace(self.gripper.name).points
        generator = SampleGenerator(self.gripper, self.taxonomy, basis)
        sets = generator.contact_sets(
            torch.as_tensor(q, dtype=torch.float32), self.grasp_type, self.generator
        )
        self.examples = torch.cat(sets).cpu().numpy() if sets else np.zeros(0, dtype=np.int64)
        return self.examples

    # Picking ------------------------------------------------------------------------------------

    def select_points(self, indices: np.ndarray | list[int], mode: str = "add") -> int:
        """Change the picked handprint points: ``add``, ``remove``, ``toggle`` or ``replace``;
        returns how many are picked."""
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        if len(idx) and (idx.min() < 0 or idx.max() >= len(self.selection)):
            raise WorkbenchError(f"handprint point indices must be in [0, {len(self.selection)})")
        if mode == "replace":
            self.selection[:] = False
            self.selection[idx] = True
        elif mode == "add":
            self.selection[idx] = True
        elif mode == "remove":
            self.selection[idx] = False
        elif mode == "toggle":
            self.selection[idx] = ~self.selection[idx]
        else:
            raise WorkbenchError(f"unknown selection mode '{mode}'")
        return int(self.selection.sum())

    def clear_selection(self) -> None:
        self.selection[:] = False

    def _selected(self) -> list[int]:
        picked = np.flatnonzero(self.selection).tolist()
        if not picked:
            raise WorkbenchError("no handprint points selected: click points or drag a rectangle first")
        return picked

    # Edits --------------------------------------------------------------------------------------

    def _apply(self, edited: Taxonomy) -> None:
        self.history.append(self.taxonomy)
        del self.history[:-UNDO_DEPTH]
        self.taxonomy = edited
        self._keep_shown_valid()
        self.examples = np.zeros(0, dtype=np.int64)

    def _keep_shown_valid(self) -> None:
        """The shown type and region, or the first ones where an edit removed them."""
        if self.grasp_type not in self.taxonomy.grasp_types:
            self.grasp_type = self.taxonomy.grasp_type_names[0]
        if self.region not in self.taxonomy.region_names(self.grasp_type):
            self.region = self.taxonomy.region_names(self.grasp_type)[0]

    def add_selection_to_region(self, region: str | None = None) -> None:
        """Put the picked points into a region of the shown type (a new name creates it)."""
        name = region or self.region
        self._apply(self.taxonomy.with_region_points(self.grasp_type, name, add=self._selected()))
        self.region = name
        self.clear_selection()

    def remove_selection_from_region(self) -> None:
        """Take the picked points out of the region being edited."""
        self._apply(self.taxonomy.with_region_points(self.grasp_type, self.region, remove=self._selected()))
        self.clear_selection()

    def add_link_to_region(self, link: str) -> None:
        self._apply(self.taxonomy.with_region_links(self.grasp_type, self.region, add=[link]))

    def remove_link_from_region(self, link: str) -> None:
        self._apply(self.taxonomy.with_region_links(self.grasp_type, self.region, remove=[link]))

    def delete_region(self) -> None:
        self._apply(self.taxonomy.without_region(self.grasp_type, self.region))

    def new_type(self, name: str) -> None:
        """A new grasp type whose one region ``contact`` holds the picked points."""
        name = name.strip()
        if name in self.taxonomy.grasp_types:
            raise WorkbenchError(f"a grasp type '{name}' exists already")
        self._apply(self.taxonomy.with_type(name, {"contact": Region(add_points=tuple(self._selected()))}))
        self.grasp_type, self.region = name, "contact"
        self.clear_selection()

    def rename_type(self, new: str) -> None:
        new = new.strip()
        self._apply(self.taxonomy.renamed_type(self.grasp_type, new))
        self.grasp_type = new

    def delete_type(self) -> None:
        self._apply(self.taxonomy.without_type(self.grasp_type))

    def undo(self) -> None:
        """Go back one taxonomy edit."""
        if not self.history:
            raise WorkbenchError("nothing to undo")
        self.taxonomy = self.history.pop()
        self._keep_shown_valid()

    # The file -----------------------------------------------------------------------------------

    @property
    def path(self) -> Path:
        """The gripper's taxonomy file."""
        return self.gripper.folder / TAXONOMY_FILE

    @property
    def dirty(self) -> bool:
        """Whether the taxonomy differs from the file it was loaded from or saved to."""
        return self.taxonomy != self.saved_taxonomy

    @property
    def changed_on_disk(self) -> bool:
        """Whether the taxonomy file differs from the one this editor last read or wrote
        (another tab, or an editor, saved it since)."""
        return _text_digest(_read_text(self.path)) != self._digest

    def save(self, overwrite: bool = False) -> Path:
        """Write the taxonomy file atomically, keeping the previous one as ``taxonomy.json.bak``;
        reads the written file back to check it. Returns the path.

        Refused (:class:`TaxonomyChangedOnDisk`, nothing written) when the file changed since this
        editor read or wrote it, unless ``overwrite``: then the other version is the backup."""
        path = self.path
        with self.resources.file_lock:  # the check and the write, atomic between tabs
            if not overwrite and self.changed_on_disk:
                when = (
                    time.strftime("%H:%M:%S", time.localtime(path.stat().st_mtime)) if path.is_file() else "?"
                )
                raise TaxonomyChangedOnDisk(
                    f"`{path.name}` changed on disk since this tab read it (saved at {when} by another "
                    "tab or program): nothing was written. **Reload taxonomy** takes the file's version "
                    "(your edits stay in Undo); **Overwrite taxonomy file** writes yours over it (the "
                    f"file's version is kept as `{path.name}{BACKUP_SUFFIX}`)."
                )
            if path.is_file():
                previous = path.read_bytes()
                atomic_write(path.with_name(path.name + BACKUP_SUFFIX), lambda f: f.write(previous))
            self.taxonomy.save(path)
            reloaded, digest = read_taxonomy(self.gripper)
        if reloaded != self.taxonomy:
            raise WorkbenchError(f"{path}: the file read back differs from the taxonomy written")
        self.saved_taxonomy = reloaded
        self._digest = digest
        return path

    def reload(self) -> None:
        """Drop unsaved edits: read the gripper's taxonomy file again (undo keeps the edits)."""
        taxonomy, digest = read_taxonomy(self.gripper)
        self._apply(taxonomy)
        self.saved_taxonomy = self.taxonomy
        self._digest = digest
