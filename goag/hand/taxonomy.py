"""Grasp taxonomy: grasp types, each a set of named admissible regions on the handprint.

A **region** names the handprint points that may touch the object in a grasp of its type:

- ``links``: whole links (every handprint point of those links);
- ``parts``: part of a link, an axis-aligned box ``{link, min: [x, y, z], max: [x, y, z]}`` in that
  link's frame [m] (the handprint points of the link inside the box);
- ``add_points`` / ``remove_points``: handprint point indices added to / taken from the above,
  for edits made by clicking points in the workbench. Indices only name the same points on the
  same handprint, so a file with point edits records the gripper's :func:`handprint_hash` and
  loading checks it.

One human-editable JSON file per gripper, ``grippers/<name>/taxonomy.json``::

    {
      "format": "goag-taxonomy/1",
      "gripper": "allegro",
      "description": "...",
      "grasp_types": {
        "f34": {
          "description": "Two-digit pinch: thumb and index.",
          "regions": {
            "thumb": {"links": ["link_12.0", "link_13.0"]},
            "index": {"parts": [{"link": "link_3.0", "min": [-0.02, -0.02, 0.0], "max": [0.02, 0.02, 0.04]}]}
          }
        }
      }
    }

:func:`goag.hand.topology.default_taxonomy` builds the six default types of the design (c1, c6,
f27, f23, f34, f29) from the gripper's finger chains.
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from ..errors import TaxonomyError
from ..files import atomic_write
from .gripper import Gripper

FORMAT = "goag-taxonomy/1"
"""Value of the ``format`` key of every taxonomy file this module reads and writes."""

TAXONOMY_FILE = "taxonomy.json"
"""File name of a gripper's taxonomy inside its folder."""

_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.\-]*$")
_TOP_KEYS = ("format", "gripper", "description", "handprint_hash", "grasp_types")
_TYPE_KEYS = ("description", "regions")
_REGION_KEYS = ("links", "parts", "add_points", "remove_points")
_PART_KEYS = ("link", "min", "max")


@dataclass(frozen=True)
class Part:
    """The handprint points of ``link`` inside an axis-aligned box of that link's frame."""

    link: str
    """Link name (one of ``Gripper.link_names``)."""
    min: tuple[float, float, float]
    """Lower corner of the box in the link frame [m]."""
    max: tuple[float, float, float]
    """Upper corner of the box in the link frame [m]."""


@dataclass(frozen=True)
class Region:
    """A named group of handprint points: whole links, parts of links and point edits.

    The selected points are ``(links ∪ parts ∪ add_points) \\ remove_points``.
    """

    links: tuple[str, ...] = ()
    """Whole links."""
    parts: tuple[Part, ...] = ()
    """Boxes on links."""
    add_points: tuple[int, ...] = ()
    """Handprint point indices added to the region."""
    remove_points: tuple[int, ...] = ()
    """Handprint point indices taken out of the region (applied last)."""

    @property
    def has_point_edits(self) -> bool:
        """Whether the region names handprint points by index (tied to one handprint)."""
        return bool(self.add_points or self.remove_points)


@dataclass(frozen=True)
class GraspType:
    """A grasp type: its admissible regions, by name (treat the dict as read-only)."""

    regions: dict[str, Region]
    """Admissible regions, in file order."""
    description: str = ""
    """What the type is, for people."""


def handprint_hash(gripper: Gripper) -> str:
    """Short hash of the gripper's handprint template (points, normals, link labels and link
    names); point indices stored in a taxonomy are only meaningful for this handprint."""
    hp = gripper.handprint
    h = hashlib.sha256()
    h.update("\n".join(gripper.link_names).encode())
    # Rounded to 1 µm so that last-bit differences between platforms do not change the hash.
    for array in (hp.points, hp.normals):
        h.update(np.round(array.detach().cpu().numpy().astype(np.float64), 6).tobytes())
    h.update(hp.link_index.detach().cpu().numpy().astype(np.int64).tobytes())
    return h.hexdigest()[:16]


class Taxonomy:
    """The grasp types of one gripper, validated against it.

    Immutable in style: the ``with_*`` / ``renamed_type`` / ``without_type`` helpers return a new,
    validated taxonomy and raise :class:`TaxonomyError` for an invalid edit. Masks are over
    ``gripper.handprint`` (N points).
    """

    def __init__(
        self,
        gripper: Gripper,
        grasp_types: Mapping[str, GraspType],
        description: str = "",
        handprint_hash: str | None = None,
        gripper_name: str | None = None,
        *,
        _source: str | None = None,
        _where: str = "taxonomy",
    ) -> None:
        self.gripper = gripper
        self.grasp_types: dict[str, GraspType] = dict(grasp_types)
        self.description = description
        self.handprint_hash = handprint_hash
        self.gripper_name = gripper_name or gripper.name
        self._source = _source
        self._masks: dict[tuple[str, str], Tensor] = {}
        problems = _semantic_problems(self)
        if problems:
            raise TaxonomyError(format_problems(_where, problems))

    # Files ------------------------------------------------------------------------------------

    @classmethod
    def load(cls, path: Path | str, gripper: Gripper) -> Taxonomy:
        """Read and validate a taxonomy file; every problem is reported at once, with its location."""
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError as exc:
            raise TaxonomyError(f"{path}: no taxonomy file") from exc
        return cls.from_json(text, gripper, where=str(path))

    @classmethod
    def for_gripper(cls, gripper: Gripper) -> Taxonomy:
        """The taxonomy stored in the gripper's folder (``<folder>/taxonomy.json``)."""
        return cls.load(gripper.folder / TAXONOMY_FILE, gripper)

    @classmethod
    def from_json(cls, text: str, gripper: Gripper, where: str = "taxonomy") -> Taxonomy:
        """Parse and validate the text of a taxonomy file (``where`` prefixes the messages)."""
        try:
            raw = json.loads(text)
        except json.JSONDecodeError as exc:
            raise TaxonomyError(f"{where}:{exc.lineno}:{exc.colno}: not valid JSON: {exc.msg}") from exc
        problems: list[str] = []
        broken: set[str] = set()
        parsed = _parse(raw, problems, broken)
        if problems or parsed is None:
            # Link and point checks too, so that one pass reports everything that is wrong.
            if parsed is not None:
                problems += _semantic_problems_of(gripper, *parsed, broken=broken)
            raise TaxonomyError(format_problems(where, problems))
        description, hp_hash, gripper_name, grasp_types = parsed
        return cls(gripper, grasp_types, description, hp_hash, gripper_name, _source=text, _where=where)

    def to_json(self) -> str:
        """The file text: canonical formatting (2-space indent, short lists on one line)."""
        doc: dict[str, Any] = {
            "format": FORMAT,
            "gripper": self.gripper_name,
            "description": self.description,
        }
        if self.handprint_hash is not None:
            doc["handprint_hash"] = self.handprint_hash
        types: dict[str, Any] = {}
        for name, gtype in self.grasp_types.items():
            regions = {}
            for rname, region in gtype.regions.items():
                entry: dict[str, Any] = {}
                if region.links:
                    entry["links"] = list(region.links)
                if region.parts:
                    entry["parts"] = [
                        {"link": p.link, "min": list(p.min), "max": list(p.max)} for p in region.parts
                    ]
                if region.add_points:
                    entry["add_points"] = list(region.add_points)
                if region.remove_points:
                    entry["remove_points"] = list(region.remove_points)
                regions[rname] = entry
            types[name] = {"description": gtype.description, "regions": regions}
        doc["grasp_types"] = types
        return _dump(doc, 0) + "\n"

    def save(self, path: Path | str) -> None:
        """Write atomically (a temporary file renamed into place). A taxonomy loaded from a file
        and not edited is written back byte for byte; otherwise in the canonical form."""
        text = self._source if self._source is not None else self.to_json()
        atomic_write(Path(path), lambda f: f.write(text), binary=False)

    # Queries ----------------------------------------------------------------------------------

    @property
    def grasp_type_names(self) -> list[str]:
        """Grasp type names in file order (the index of a name is its label in training batches)."""
        return list(self.grasp_types)

    def region_names(self, type_name: str) -> list[str]:
        """Region names of a grasp type, in file order."""
        return list(self._type(type_name).regions)

    def region_mask(self, type_name: str, region_name: str) -> Tensor:
        """(N,) bool over ``gripper.handprint``: the points of one region."""
        key = (type_name, region_name)
        if key not in self._masks:
            regions = self._type(type_name).regions
            if region_name not in regions:
                raise TaxonomyError(
                    f"grasp type '{type_name}' has no region '{region_name}' (regions: {', '.join(regions)})"
                )
            self._masks[key] = _region_mask(self.gripper, regions[region_name])
        return self._masks[key].clone()

    def type_mask(self, type_name: str) -> Tensor:
        """(N,) bool over ``gripper.handprint``: the points of any region of a grasp type."""
        mask = torch.zeros(len(self.gripper.handprint.points), dtype=torch.bool, device=self.gripper.device)
        for region_name in self._type(type_name).regions:
            mask |= self.region_mask(type_name, region_name)
        return mask

    def admitted_links(self, type_name: str) -> Tensor:
        """(L,) bool over ``gripper.link_names``: the links a grasp of this type may touch with, those
        holding any point of its regions (the links whose field conditions its training samples)."""
        link_of_point = self.gripper.handprint.link_index.to(self.gripper.device)
        admitted = torch.zeros(len(self.gripper.link_names), dtype=torch.bool, device=self.gripper.device)
        admitted[link_of_point[self.type_mask(type_name)]] = True
        return admitted

    def closing_joints(self, type_name: str) -> Tensor:
        """(D,) bool over ``gripper.joint_names``: the joints that move a link the type admits (the
        fingers a grasp of this type closes; the others keep out of the way)."""
        moves = self.gripper.joint_link_moves.to(self.gripper.device)  # (D, L)
        return (moves & self.admitted_links(type_name)[None, :]).any(dim=1)

    def _type(self, type_name: str) -> GraspType:
        if type_name not in self.grasp_types:
            raise TaxonomyError(f"unknown grasp type '{type_name}' (types: {', '.join(self.grasp_types)})")
        return self.grasp_types[type_name]

    def _region(self, type_name: str, region_name: str) -> Region:
        regions = self._type(type_name).regions
        if region_name not in regions:
            raise TaxonomyError(
                f"grasp type '{type_name}' has no region '{region_name}' (regions: {', '.join(regions)})"
            )
        return regions[region_name]

    # Editing ----------------------------------------------------------------------------------

    def _edited(self, grasp_types: Mapping[str, GraspType], handprint_hash: str | None = None) -> Taxonomy:
        hp_hash = handprint_hash if handprint_hash is not None else self.handprint_hash
        if not any(r.has_point_edits for t in grasp_types.values() for r in t.regions.values()):
            hp_hash = None
        return Taxonomy(
            self.gripper, grasp_types, self.description, hp_hash, self.gripper_name, _where="edited taxonomy"
        )

    def with_region(self, type_name: str, region_name: str, region: Region) -> Taxonomy:
        """A copy with one region set (added at the end if the type lacks it)."""
        gtype = self._type(type_name)
        check_name(region_name, "region")
        regions = dict(gtype.regions)
        regions[region_name] = region
        types = dict(self.grasp_types)
        types[type_name] = replace(gtype, regions=regions)
        return self._edited(types, handprint_hash(self.gripper) if region.has_point_edits else None)

    def without_region(self, type_name: str, region_name: str) -> Taxonomy:
        """A copy without one region (a type keeps at least one)."""
        gtype = self._type(type_name)
        self._region(type_name, region_name)
        regions = {k: v for k, v in gtype.regions.items() if k != region_name}
        types = dict(self.grasp_types)
        types[type_name] = replace(gtype, regions=regions)
        return self._edited(types)

    def with_region_points(
        self, type_name: str, region_name: str, add: Iterable[int] = (), remove: Iterable[int] = ()
    ) -> Taxonomy:
        """A copy in which a region also selects the handprint points ``add`` and no longer
        selects ``remove`` (indices into ``gripper.handprint``; a missing region is created).

        The edit is stored in its smallest form: ``add_points`` are the selected points its links
        and parts do not cover, ``remove_points`` the covered points taken out; the file records
        the gripper's handprint hash.
        """
        n = len(self.gripper.handprint.points)
        add_idx, remove_idx = _indices(add, n, "add"), _indices(remove, n, "remove")
        overlap = sorted(set(add_idx) & set(remove_idx))
        if overlap:
            raise TaxonomyError(f"points {overlap[:10]} are both added and removed")
        regions = self._type(type_name).regions
        old = regions.get(region_name, Region())
        base = Region(links=old.links, parts=old.parts)
        covered = _region_mask(self.gripper, base) if (base.links or base.parts) else self._empty_mask()
        selected = _region_mask(self.gripper, old) if region_name in regions else self._empty_mask()
        selected[list(add_idx)] = True
        selected[list(remove_idx)] = False
        new = replace(
            base,
            add_points=tuple(int(i) for i in torch.nonzero(selected & ~covered).flatten().tolist()),
            remove_points=tuple(int(i) for i in torch.nonzero(covered & ~selected).flatten().tolist()),
        )
        return self.with_region(type_name, region_name, new)

    def with_region_links(
        self, type_name: str, region_name: str, add: Iterable[str] = (), remove: Iterable[str] = ()
    ) -> Taxonomy:
        """A copy in which a region also holds the whole links ``add`` and no longer the links
        ``remove`` (nor their parts); a missing region is created."""
        add, remove = list(add), list(remove)
        regions = self._type(type_name).regions
        old = regions.get(region_name, Region())
        links = [link for link in old.links if link not in remove]
        links += [link for link in add if link not in links]
        parts = tuple(p for p in old.parts if p.link not in remove)
        return self.with_region(type_name, region_name, replace(old, links=tuple(links), parts=parts))

    def with_region_parts(self, type_name: str, region_name: str, parts: Sequence[Part]) -> Taxonomy:
        """A copy in which a region's parts are ``parts`` (a missing region is created)."""
        old = self._type(type_name).regions.get(region_name, Region())
        return self.with_region(type_name, region_name, replace(old, parts=tuple(parts)))

    def with_type(self, name: str, regions: Mapping[str, Region], description: str | None = None) -> Taxonomy:
        """A copy with grasp type ``name`` set to ``regions`` (added at the end if new; an existing
        type keeps its place and, unless given, its description)."""
        check_name(name, "grasp type")
        old = self.grasp_types.get(name)
        desc = description if description is not None else (old.description if old else "")
        types = dict(self.grasp_types)
        types[name] = GraspType(regions=dict(regions), description=desc)
        edits = any(r.has_point_edits for r in regions.values())
        return self._edited(types, handprint_hash(self.gripper) if edits else None)

    def renamed_type(self, old: str, new: str) -> Taxonomy:
        """A copy with grasp type ``old`` called ``new`` (same place in the order)."""
        self._type(old)
        check_name(new, "grasp type")
        if new in self.grasp_types and new != old:
            raise TaxonomyError(f"cannot rename '{old}' to '{new}': a grasp type '{new}' exists")
        return self._edited({(new if k == old else k): v for k, v in self.grasp_types.items()})

    def without_type(self, name: str) -> Taxonomy:
        """A copy without grasp type ``name`` (a taxonomy keeps at least one type)."""
        self._type(name)
        return self._edited({k: v for k, v in self.grasp_types.items() if k != name})

    def _empty_mask(self) -> Tensor:
        return torch.zeros(len(self.gripper.handprint.points), dtype=torch.bool, device=self.gripper.device)

    # Misc -------------------------------------------------------------------------------------

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Taxonomy):
            return NotImplemented
        return (
            self.grasp_types == other.grasp_types
            and list(self.grasp_types) == list(other.grasp_types)
            and all(
                list(t.regions) == list(other.grasp_types[k].regions) for k, t in self.grasp_types.items()
            )
            and self.description == other.description
            and self.handprint_hash == other.handprint_hash
            and self.gripper_name == other.gripper_name
        )

    __hash__ = None  # type: ignore[assignment]

    def summary(self) -> str:
        """One line per grasp type: its regions with their handprint point counts."""
        lines = []
        for name, gtype in self.grasp_types.items():
            counts = ", ".join(f"{r} {int(self.region_mask(name, r).sum())}" for r in gtype.regions)
            lines.append(f"{name}: {counts}  ({int(self.type_mask(name).sum())} points)")
        return "\n".join(lines)

    def __repr__(self) -> str:
        return f"Taxonomy('{self.gripper_name}', types {self.grasp_type_names})"


# Parsing and validation ---------------------------------------------------------------------


def format_problems(where: str, problems: Sequence[str]) -> str:
    """One :class:`TaxonomyError` message for several problems: ``where: N problems:`` and one
    ``  - problem`` line each."""
    count = f"{len(problems)} problem" + ("s" if len(problems) != 1 else "")
    return f"{where}: {count}:\n  - " + "\n  - ".join(problems)


def check_name(name: object, what: str) -> None:
    """Raise a :class:`TaxonomyError` unless ``name`` is a valid name of a ``what`` (a grasp type,
    a region, a finger): letters, digits, ``_``, ``.`` and ``-``, not starting with ``.`` or ``-``."""
    if not isinstance(name, str) or not _NAME.match(name):
        raise TaxonomyError(
            f"invalid {what} name {name!r}: use letters, digits, '_', '.' or '-' (not starting with '.' or '-')"
        )


def _unknown_keys(obj: Mapping[str, Any], known: Sequence[str], where: str, problems: list[str]) -> None:
    for key in obj:
        if key not in known:
            problems.append(f"{where}: unknown key '{key}' (known: {', '.join(known)})")


def _vec3(value: object, where: str, problems: list[str]) -> tuple[float, float, float] | None:
    if (
        not isinstance(value, list)
        or len(value) != 3
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    ):
        problems.append(f"{where}: must be a list of 3 numbers [m], got {json.dumps(value)}")
        return None
    if not all(np.isfinite(v) for v in value):
        problems.append(f"{where}: must be finite, got {json.dumps(value)}")
        return None
    return (float(value[0]), float(value[1]), float(value[2]))


def _parse_region(raw: object, where: str, problems: list[str]) -> Region | None:
    if not isinstance(raw, dict):
        problems.append(f"{where}: must be an object with keys {', '.join(_REGION_KEYS)}")
        return None
    _unknown_keys(raw, _REGION_KEYS, where, problems)
    links: list[str] = []
    raw_links = raw.get("links", [])
    if not isinstance(raw_links, list):
        problems.append(f"{where}.links: must be a list of link names")
    else:
        for i, link in enumerate(raw_links):
            if not isinstance(link, str):
                problems.append(f"{where}.links[{i}]: must be a link name (a string), got {json.dumps(link)}")
            else:
                links.append(link)
    parts: list[Part] = []
    raw_parts = raw.get("parts", [])
    if not isinstance(raw_parts, list):
        problems.append(f"{where}.parts: must be a list of {{link, min, max}} boxes")
    else:
        for i, part in enumerate(raw_parts):
            pwhere = f"{where}.parts[{i}]"
            if not isinstance(part, dict):
                problems.append(f"{pwhere}: must be an object {{link, min, max}}")
                continue
            _unknown_keys(part, _PART_KEYS, pwhere, problems)
            missing = [k for k in _PART_KEYS if k not in part]
            if missing:
                problems.append(f"{pwhere}: missing {', '.join(missing)}")
                continue
            link = part["link"]
            if not isinstance(link, str):
                problems.append(f"{pwhere}.link: must be a link name (a string)")
            lo = _vec3(part["min"], f"{pwhere}.min", problems)
            hi = _vec3(part["max"], f"{pwhere}.max", problems)
            if lo is not None and hi is not None and any(a > b for a, b in zip(lo, hi, strict=True)):
                problems.append(f"{pwhere}: min {list(lo)} exceeds max {list(hi)} on some axis")
            elif isinstance(link, str) and lo is not None and hi is not None:
                parts.append(Part(link, lo, hi))
    edits: dict[str, tuple[int, ...]] = {}
    for key in ("add_points", "remove_points"):
        values = raw.get(key, [])
        if not isinstance(values, list):
            problems.append(f"{where}.{key}: must be a list of handprint point indices")
            edits[key] = ()
            continue
        good = []
        for i, v in enumerate(values):
            if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                problems.append(
                    f"{where}.{key}[{i}]: must be a handprint point index (an integer ≥ 0), got {v!r}"
                )
            else:
                good.append(v)
        edits[key] = tuple(good)
    return Region(tuple(links), tuple(parts), edits["add_points"], edits["remove_points"])


def _parse(
    raw: object, problems: list[str], broken: set[str]
) -> tuple[str, str | None, str | None, dict[str, GraspType]] | None:
    """Structure of a taxonomy document → (description, handprint_hash, gripper, types)."""
    if not isinstance(raw, dict):
        problems.append(f"the file must hold a JSON object with keys {', '.join(_TOP_KEYS)}")
        return None
    _unknown_keys(raw, _TOP_KEYS, "(top level)", problems)
    fmt = raw.get("format")
    if fmt != FORMAT:
        problems.append(f"format: must be '{FORMAT}', got {json.dumps(fmt)}")
    description = raw.get("description", "")
    if not isinstance(description, str):
        problems.append("description: must be a string")
        description = ""
    gripper_name = raw.get("gripper")
    if gripper_name is not None and not isinstance(gripper_name, str):
        problems.append("gripper: must be the gripper's name (a string)")
        gripper_name = None
    hp_hash = raw.get("handprint_hash")
    if hp_hash is not None and not isinstance(hp_hash, str):
        problems.append("handprint_hash: must be a string")
        hp_hash = None
    types: dict[str, GraspType] = {}
    raw_types = raw.get("grasp_types")
    if not isinstance(raw_types, dict) or not raw_types:
        problems.append("grasp_types: must be a non-empty object {type name: {description, regions}}")
        return description, hp_hash, gripper_name, types
    for name, raw_type in raw_types.items():
        where = f"grasp_types.{name}"
        if not _NAME.match(name):
            problems.append(f"{where}: invalid grasp type name (letters, digits, '_', '.', '-')")
        if not isinstance(raw_type, dict):
            problems.append(f"{where}: must be an object {{description, regions}}")
            continue
        _unknown_keys(raw_type, _TYPE_KEYS, where, problems)
        desc = raw_type.get("description", "")
        if not isinstance(desc, str):
            problems.append(f"{where}.description: must be a string")
            desc = ""
        raw_regions = raw_type.get("regions")
        if not isinstance(raw_regions, dict) or not raw_regions:
            problems.append(f"{where}.regions: must be a non-empty object {{region name: region}}")
            continue
        regions = {}
        for rname, raw_region in raw_regions.items():
            rwhere = f"{where}.regions.{rname}"
            if not _NAME.match(rname):
                problems.append(f"{rwhere}: invalid region name (letters, digits, '_', '.', '-')")
            before = len(problems)
            region = _parse_region(raw_region, rwhere, problems)
            if len(problems) > before:
                broken.add(rwhere)
            if region is not None:
                regions[rname] = region
        types[name] = GraspType(regions=regions, description=desc)
    return description, hp_hash, gripper_name, types


def link_problem(gripper: Gripper, link: str) -> str | None:
    """Why a taxonomy cannot name ``link`` of ``gripper`` (unknown, or without handprint points);
    None when it can."""
    if link in gripper.link_names:
        return None
    if link in {lk.name for lk in gripper.urdf.robot.links}:
        return f"link '{link}' carries no geometry (or is ignored), so it has no handprint points"
    return f"unknown link '{link}' (links: {', '.join(gripper.link_names)})"


def _semantic_problems_of(
    gripper: Gripper,
    description: str,
    hp_hash: str | None,
    gripper_name: str | None,
    grasp_types: Mapping[str, GraspType],
    broken: set[str] = frozenset(),  # type: ignore[assignment]
) -> list[str]:
    """Link names, point indices, the handprint hash and empty selections (not checked for the
    ``broken`` regions, whose parse errors are already reported)."""
    problems: list[str] = []
    n = len(gripper.handprint.points)
    if not grasp_types:
        problems.append("grasp_types: a taxonomy needs at least one grasp type")
    edited = []
    for name, gtype in grasp_types.items():
        if not gtype.regions:
            problems.append(f"grasp_types.{name}.regions: a grasp type needs at least one region")
        for rname, region in gtype.regions.items():
            where = f"grasp_types.{name}.regions.{rname}"
            bad = len(problems)
            for i, link in enumerate(region.links):
                problem = link_problem(gripper, link)
                if problem:
                    problems.append(f"{where}.links[{i}]: {problem}")
                elif link in region.links[:i]:
                    problems.append(f"{where}.links[{i}]: link '{link}' is listed twice")
            for i, part in enumerate(region.parts):
                problem = link_problem(gripper, part.link)
                if problem:
                    problems.append(f"{where}.parts[{i}].link: {problem}")
                elif not _part_mask(gripper, part).any():
                    problems.append(
                        f"{where}.parts[{i}]: the box {list(part.min)}..{list(part.max)} holds no handprint "
                        f"point of link '{part.link}'"
                    )
            for key in ("add_points", "remove_points"):
                out = [i for i in getattr(region, key) if i >= n]
                if out:
                    problems.append(
                        f"{where}.{key}: indices {out[:5]} are out of range (the handprint has {n} points)"
                    )
            if region.has_point_edits:
                edited.append(where)
            if where in broken:
                pass
            elif len(problems) == bad and not (region.links or region.parts or region.add_points):
                problems.append(f"{where}: selects nothing (give links, parts or add_points)")
            elif len(problems) == bad and not _region_mask(gripper, region).any():
                problems.append(f"{where}: selects no handprint point")
    if edited:
        current = handprint_hash(gripper)
        if hp_hash is None:
            problems.append(
                f"handprint_hash: missing, but {edited[0]} names handprint points by index; "
                f"point edits need the hash of the handprint they were made on (this gripper's: {current})"
            )
        elif hp_hash != current:
            problems.append(
                f"handprint_hash: '{hp_hash}' is not this gripper's handprint ('{current}'): the handprint "
                "was resampled (changed geometry, handprint_points or seed), so the point indices of "
                f"{', '.join(edited)} no longer name the same points; redo those point edits or "
                "delete their add_points/remove_points"
            )
    return problems


def _semantic_problems(taxonomy: Taxonomy) -> list[str]:
    return _semantic_problems_of(
        taxonomy.gripper,
        taxonomy.description,
        taxonomy.handprint_hash,
        taxonomy.gripper_name,
        taxonomy.grasp_types,
    )


def _indices(values: Iterable[int], n: int, what: str) -> list[int]:
    if isinstance(values, Tensor | np.ndarray):
        values = [int(v) for v in np.asarray(values.tolist()).reshape(-1)]
    out = []
    for v in values:
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or not 0 <= int(v) < n:
            raise TaxonomyError(f"{what}: {v!r} is not a handprint point index (0 ≤ i < {n})")
        out.append(int(v))
    return out


# Masks --------------------------------------------------------------------------------------


def _part_mask(gripper: Gripper, part: Part) -> Tensor:
    hp = gripper.handprint
    lo = torch.tensor(part.min, dtype=hp.points.dtype, device=hp.points.device)
    hi = torch.tensor(part.max, dtype=hp.points.dtype, device=hp.points.device)
    inside = ((hp.points >= lo) & (hp.points <= hi)).all(dim=1)
    return inside & (hp.link_index == gripper.link_index(part.link))


def _region_mask(gripper: Gripper, region: Region) -> Tensor:
    hp = gripper.handprint
    mask = torch.zeros(len(hp.points), dtype=torch.bool, device=hp.points.device)
    for link in region.links:
        mask |= hp.link_index == gripper.link_index(link)
    for part in region.parts:
        mask |= _part_mask(gripper, part)
    if region.add_points:
        mask[list(region.add_points)] = True
    if region.remove_points:
        mask[list(region.remove_points)] = False
    return mask


# JSON writing -------------------------------------------------------------------------------


def _dump(value: Any, indent: int) -> str:
    """JSON text: objects that hold objects spread over lines, other objects and lists inline
    when they fit in 100 columns; long lists of scalars wrapped, lists of objects one per line."""
    width = 100 - indent
    if isinstance(value, dict):
        inline = (
            "{"
            + ", ".join(f"{json.dumps(k, ensure_ascii=False)}: {_dump(v, 0)}" for k, v in value.items())
            + "}"
        )
        if not value or (not any(isinstance(v, dict) for v in value.values()) and len(inline) <= width):
            return inline
        inner = " " * (indent + 2)
        items = [
            f"{inner}{json.dumps(k, ensure_ascii=False)}: {_dump(v, indent + 2)}" for k, v in value.items()
        ]
        return "{\n" + ",\n".join(items) + "\n" + " " * indent + "}"
    if isinstance(value, list):
        tokens = [_dump(v, 0) for v in value]
        inline = "[" + ", ".join(tokens) + "]"
        if len(inline) <= width and not (len(value) > 1 and all(isinstance(v, dict) for v in value)):
            return inline
        inner = " " * (indent + 2)
        if any(isinstance(v, dict | list) for v in value):
            return "[\n" + ",\n".join(inner + t for t in tokens) + "\n" + " " * indent + "]"
        lines, line = [], []
        for token in tokens:
            if line and len(inner) + len(", ".join([*line, token])) + 1 > 100:
                lines.append(", ".join(line))
                line = []
            line.append(token)
        lines.append(", ".join(line))
        return "[\n" + ",\n".join(inner + ln for ln in lines) + "\n" + " " * indent + "]"
    return json.dumps(value, ensure_ascii=False)
