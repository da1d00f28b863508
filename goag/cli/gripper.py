"""``goag gripper list|check|add``: the commands, and the functions behind them that return text.

- :func:`list_grippers`: the registered grippers, one line each.
- :func:`check_gripper`: load a registered gripper or a bare URDF and describe it (joints with
  limits and coupled/locked marks, links with their handprint points, workspace, taxonomy), or
  list every problem found; returns the text and an exit code (0 = usable, 1 = problems).
- :func:`add_gripper`: make ``grippers/<name>/`` from a URDF: the URDF and its meshes, a
  commented ``gripper.toml`` with a guessed palm link, palm normal, palm point and closing
  directions (:mod:`goag.hand.derive`), a default taxonomy, and the workspace.

The URDF checks are the loader's (:func:`goag.hand.gripper.urdf_problems`). Errors of
:func:`add_gripper` are raised as :class:`goag.GripperError` (the CLI prints the message and exits
with 2).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import MISSING, fields, replace
from pathlib import Path

import numpy as np
import torch
import tyro

from ..errors import GoagError, GripperError, TaxonomyError
from ..hand.derive import (
    CLOSING_FRACTION,
    PALM_CLEARANCE_RADIUS,
    PalmGuess,
    derived_closing_directions,
    derived_palm_center,
    guess_palm_normal,
    palm_clearance,
)
from ..hand.gripper import (
    CONFIG_FILE,
    GRIPPERS_ROOT,
    Gripper,
    GripperConfig,
    MeshResolver,
    available_grippers,
    urdf_problems,
)
from ..hand.taxonomy import TAXONOMY_FILE, Taxonomy
from ..hand.topology import default_taxonomy
from ..hand.workspace import Workspace
from ..models.checkpoint import WEIGHTS_DIR, default_weights, missing_weights

DEFAULT_THRESHOLD = 0.2
"""``handprint_threshold`` written into a new ``gripper.toml`` (and used to check a bare URDF)."""

PROBE_THRESHOLD = -2.0
"""``handprint_threshold`` of a gripper loaded before its palm normal is known: every surface
sample is kept, whichever way the palm faces."""

_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_\-]*$")


# Checks -------------------------------------------------------------------------------------


def _split(message: str) -> list[str]:
    """A loader message 'where: a; b; c' → ['where: a', 'where: b', 'where: c']."""
    head, sep, rest = message.partition(": ")
    if not sep:
        return [message]
    return [f"{head}: {part}" for part in rest.split("; ")]


def _workspace_status(gripper: Gripper) -> str:
    path = Workspace.cache_path(gripper)
    if not path.is_file():
        return f"not built ({path.name})"
    try:
        with np.load(path, allow_pickle=False) as data:
            m = int(data["points"].shape[0])
            current = str(data["gripper_hash"]) == gripper.geometry_hash
    except Exception as exc:  # a damaged cache file is reported, not fatal
        return f"{path.name} unreadable ({exc})"
    return f"{m} points ({path.name}, {'current' if current else 'stale: rebuilt on next use'})"


def _fmt(values: Sequence[float] | np.ndarray) -> str:
    return "[" + ", ".join(f"{float(v):.3g}" for v in values) + "]"


def _describe(gripper: Gripper, bare: bool) -> tuple[list[str], list[str], list[str]]:
    """Lines describing a loaded gripper, its problems and its warnings."""
    lines, problems, warnings = [], [], []
    cfg = gripper.config
    joints = {j.name: j for j in gripper.urdf.robot.joints}
    lines.append(f"URDF {gripper.urdf_path}")
    if gripper.unknown_urdf_tags:
        lines.append(unknown_tags_text(gripper.unknown_urdf_tags))
    try:
        guess = guess_palm_normal(gripper)
        guess_text = (
            f"; guessed from the finger motion: {_fmt(guess.normal)} (measured {_fmt(guess.measured)})"
        )
        if not bare and not np.allclose(guess.normal, gripper.palm_normal, atol=0.3):
            warnings.append(
                f"palm_normal {_fmt(gripper.palm_normal)} differs from the guess {_fmt(guess.normal)}; check it"
            )
    except GoagError as exc:
        guess_text = f"; no guess ({exc})"
    lines.append(f"palm link '{gripper.palm_link}', palm normal {_fmt(gripper.palm_normal)}{guess_text}")
    lines.append(f"joints: {gripper.num_joints} optimised of {len(gripper.movable_joint_names)} movable")
    index = {n: i for i, n in enumerate(gripper.movable_joint_names)}
    width = max(len(n) for n in gripper.movable_joint_names)
    for name in gripper.movable_joint_names:
        joint = joints[name]
        unit = "m" if joint.type == "prismatic" else "rad"
        i = index[name]
        lo, hi = float(gripper.full_lower[i]), float(gripper.full_upper[i])
        mark = ""
        if name in gripper.couplings:
            leader, mult, off = gripper.couplings[name]
            mark = f"  coupled: {mult:g} × {leader}" + (f" + {off:g}" if off else "")
        elif name in gripper.locked_joints:
            mark = f"  locked at {gripper.locked_joints[name]:g}"
        lines.append(f"  {name:<{width}}  {joint.type:<10} [{lo:.4g}, {hi:.4g}] {unit}{mark}")
        if hi - lo <= 0 and name in gripper.joint_names:
            warnings.append(f"joint '{name}' has an empty range [{lo}, {hi}]")
    hp = gripper.handprint
    counts = torch.bincount(hp.link_index, minlength=len(gripper.link_names)).tolist()
    lines.append(
        f"links with geometry: {len(gripper.link_names)}; handprint N={len(hp.points)} "
        f"(threshold {cfg.handprint_threshold:g}), surface {len(gripper.surface.points)} points"
    )
    width = max(len(n) for n in gripper.link_names)
    for name, count in zip(gripper.link_names, counts, strict=True):
        lines.append(f"  {name:<{width}}  {count:5d} handprint points")
    others = [lk.name for lk in gripper.urdf.robot.links if lk.name not in gripper.link_names]
    if others:
        lines.append(f"links without geometry or ignored: {', '.join(others)}")
    with torch.no_grad():
        if bool(gripper.self_collision(gripper.open_q[None])[0]):
            warnings.append("the open pose self-collides")
    clearance, link = palm_clearance(gripper)
    lines.append(f"palm clearance: {clearance_text(clearance, link)}")
    scope = f"(the palm, or within {1000 * PALM_CLEARANCE_RADIUS:.0f} mm of the palm axis)"
    if clearance > 0.002:
        warnings.append(
            f"at the open pose {link} reaches {1000 * clearance:.1f} mm in front of palm_center {scope}: "
            f"sampled palm poses will start grasps inside the object; move palm_center "
            f"{1000 * clearance:.1f} mm along palm_normal"
        )
    elif link and clearance < -0.001:
        warnings.append(
            f"at the open pose the hand ({link}) stays {-1000 * clearance:.1f} mm behind palm_center "
            f"{scope}: sampled palm poses will leave that gap between the palm and the object, and "
            f"grasps hold less often; move palm_center {-1000 * clearance:.1f} mm against palm_normal"
        )
    lines.append(f"closing directions (the planner's closing stage): {_closing_text(gripper)}")
    derived = derived_closing_directions(gripper)
    overridden = [
        f"{n} {v:+d} (derived {derived[n]:+d})"
        for n, v in gripper.closing_directions.items()
        if v != derived[n]
    ]
    if overridden:
        lines.append(f"  set in {CONFIG_FILE} against the derived rule: {', '.join(overridden)}")
    lines.append(f"workspace: {_workspace_status(gripper)}")
    tax_path = gripper.folder / TAXONOMY_FILE
    if bare:
        lines.append("taxonomy: none for a bare URDF (`goag gripper add` writes a default one)")
    elif not tax_path.is_file():
        warnings.append(
            f"no {TAXONOMY_FILE} (training needs one; `goag gripper add` or default_taxonomy writes it)"
        )
    else:
        try:
            taxonomy = Taxonomy.load(tax_path, gripper)
        except TaxonomyError as exc:
            head, *items = str(exc).split("\n  - ")
            problems.extend(f"{TAXONOMY_FILE}: {item}" for item in items or [head])
        else:
            lines.append(f"taxonomy: {len(taxonomy.grasp_types)} grasp types")
            lines.extend("  " + line for line in taxonomy.summary().splitlines())
    return lines, problems, warnings


def clearance_text(clearance: float, link: str) -> str:
    """How far the open hand reaches past ``palm_center`` (:func:`goag.hand.derive.palm_clearance`), in
    words: a positive clearance [m] reaches in front of it, a negative one stays behind it."""
    if not link:
        return (
            "nothing of the open hand lies on the palm or within "
            f"{1000 * PALM_CLEARANCE_RADIUS:.0f} mm of the palm axis"
        )
    mm = 1000 * abs(clearance)
    if f"{mm:.1f}" == "0.0":
        return f"the open hand ({link}) reaches palm_center"
    where = "reaches {} mm in front of" if clearance > 0 else "stays {} mm behind"
    return f"the open hand ({link}) {where.format(f'{mm:.1f}')} palm_center"


def check_gripper(name_or_urdf: str | Path, root: Path = GRIPPERS_ROOT) -> tuple[str, int]:
    """Describe a registered gripper (name or folder) or a bare URDF file, or list every problem
    that stops it from loading. Returns the text and the exit code: 0 usable (warnings allowed),
    1 problems found. A name that is neither a registered gripper, a gripper folder nor a file
    raises :class:`GripperError` (listing the registered ones)."""
    target = Path(name_or_urdf)
    bare = target.suffix.lower() == ".urdf" or target.is_file()
    problems: list[str] = []
    gripper: Gripper | None = None
    if bare:
        head = f"URDF {target}"
        problems = urdf_problems(target)
        if not problems:
            try:
                probe = Gripper.from_urdf(target, handprint_threshold=PROBE_THRESHOLD)
                guess = guess_palm_normal(probe)
                gripper = probe.with_config(
                    replace(
                        probe.config,
                        palm_normal=_as_normal(guess.normal),
                        handprint_threshold=DEFAULT_THRESHOLD,
                    )
                )
            except GoagError as exc:
                problems.extend(_split(str(exc)))
    else:
        folder = target if (target / CONFIG_FILE).is_file() else root / str(name_or_urdf)
        if not (folder / CONFIG_FILE).is_file():
            known = ", ".join(available_grippers(root)) or "none"
            raise GripperError(f"unknown gripper '{name_or_urdf}' (available: {known}; or give a .urdf file)")
        head = f"gripper '{folder.name}' ({folder.resolve()})"
        try:
            config = GripperConfig.from_toml(folder / CONFIG_FILE)
        except GripperError as exc:
            problems.extend(_split(str(exc)))
        else:
            urdf = folder / config.urdf
            problems = urdf_problems(urdf, config.palm_link)
            if not problems:
                try:
                    gripper = Gripper.load(folder)
                except GoagError as exc:
                    problems.extend(_split(str(exc)))
    lines = [head]
    warnings: list[str] = []
    if gripper is not None:
        body, more, warnings = _describe(gripper, bare)
        lines += body
        problems += more
    if warnings:
        lines.append(f"warnings ({len(warnings)}):")
        lines += [f"  - {w}" for w in warnings]
    if problems:
        lines.append(f"problems ({len(problems)}):")
        lines += [f"  - {p}" for p in problems]
        lines.append("NOT USABLE: fix the problems above")
        return "\n".join(lines), 1
    lines.append("OK")
    return "\n".join(lines), 0


def list_grippers(root: Path = GRIPPERS_ROOT) -> str:
    """The registered grippers under ``root``, one line each: joints, links, handprint size,
    taxonomy, workspace and trained weights."""
    names = available_grippers(root)
    if not names:
        return f"no grippers under {root} (add one with `goag gripper add <urdf> --name <name>`)"
    rows = [("name", "joints", "links", "handprint", "taxonomy", "workspace", "weights")]
    for name in names:
        folder = root / name
        stems = default_weights(str(folder), root)
        missing = missing_weights(stems)
        weights = ", ".join(k for k in stems if k not in missing) or "none"
        if "cvae" not in missing and _typed_card(stems["cvae"]):
            weights = weights.replace("cvae", "cvae (typed)", 1)
        try:
            gripper = Gripper.load(folder)
        except GoagError as exc:
            rows.append((name, "error", "", "", "", "", f"{str(exc).splitlines()[0][:80]}"))
            continue
        try:
            tax = f"{len(Taxonomy.for_gripper(gripper).grasp_types)} types"
        except TaxonomyError as exc:
            tax = "missing" if "no taxonomy file" in str(exc) else "errors (goag gripper check)"
        rows.append(
            (
                name,
                f"{gripper.num_joints}/{len(gripper.movable_joint_names)}",
                str(len(gripper.link_names)),
                str(len(gripper.handprint.points)),
                tax,
                _workspace_status(gripper),
                weights,
            )
        )
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    text = ["  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip() for row in rows]
    text.append(
        f"joints: optimised/movable; handprint: points N; weights: the trained networks in <gripper>/{WEIGHTS_DIR}/ "
        "(none: `goag train --gripper <name>`; typed: the CVAE plans a requested --grasp-type)"
    )
    return "\n".join(text)


def _typed_card(stem: Path) -> bool:
    """Whether the CVAE checkpoint at ``stem`` was trained on grasp types (its card lists them)."""
    try:
        card = json.loads(stem.with_suffix(".json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(card, dict) and bool(card.get("grasp_types"))


# Add ----------------------------------------------------------------------------------------


def _mesh_filenames(urdf: Path) -> list[str]:
    root = ET.parse(urdf).getroot()
    names = [m.get("filename") for m in root.iter("mesh")]
    return list(dict.fromkeys(n for n in names if n))


def _copy_urdf_with_meshes(urdf: Path, dest: Path) -> tuple[list[str], dict[str, str]]:
    """Copy a URDF into ``dest`` with its mesh files, keeping the references working.

    ``package://pkg/inner`` and plain relative references (no ``..``) keep their text: the file
    is copied to ``dest/inner`` or ``dest/<relative path>``, where the loader looks first.
    Absolute, ``file://`` and ``..`` references are copied to ``dest/meshes/`` and rewritten. The
    folder holding each mesh is copied whole (textures and materials come along), except the
    URDF's own folder, from which only the referenced files are copied. Returns the copied
    paths (relative to ``dest``) and the rewritten references.
    """
    resolver = MeshResolver(urdf)
    text = urdf.read_text(encoding="utf-8")
    home = urdf.parent.resolve()
    copied: list[str] = []
    rewritten: dict[str, str] = {}
    taken: dict[Path, Path] = {}
    folders: set[Path] = set()
    for filename in _mesh_filenames(urdf):
        source = resolver.resolve(filename)
        if source is None:
            raise GripperError(f"{urdf}: mesh file '{filename}' not found")
        source = source.resolve()
        if filename.startswith("package://"):
            relative = Path(filename[len("package://") :].partition("/")[2])
        elif "://" not in filename and not Path(filename).is_absolute() and ".." not in Path(filename).parts:
            relative = Path(filename)
        else:
            relative = Path("meshes") / source.name
            n = 1
            while relative in taken and taken[relative] != source:
                relative = Path("meshes") / f"{source.stem}_{n}{source.suffix}"
                n += 1
            rewritten[filename] = relative.as_posix()
        taken[relative] = source
        target = dest / relative
        target.parent.mkdir(parents=True, exist_ok=True)
        folder = source.parent
        whole = (
            filename not in rewritten
            and folder != home
            and home not in folder.parents
            and folder not in home.parents
        )
        if whole:
            if folder not in folders:
                shutil.copytree(folder, target.parent, dirs_exist_ok=True)
                folders.add(folder)
                copied.append(relative.parent.as_posix() + "/")
        else:
            shutil.copy2(source, target)
            copied.append(relative.as_posix())
    for old, new in rewritten.items():
        text = re.sub(r"""filename\s*=\s*(["'])""" + re.escape(old) + r"\1", f'filename="{new}"', text)
    (dest / urdf.name).write_text(text, encoding="utf-8")
    return list(dict.fromkeys(copied)), rewritten


def unknown_tags_text(counts: dict[str, int]) -> str:
    """One line for the URDF tags the parser ignored (``Gripper.unknown_urdf_tags``); empty when none."""
    if not counts:
        return ""
    total = sum(counts.values())
    return f"ignored {total} unknown URDF tag{'s' if total != 1 else ''}: {', '.join(sorted(counts))}"


def _config_skeleton(name: str, urdf: Path, palm_link: str, palm_note: str, guess: PalmGuess) -> str:
    """The first part of a new ``gripper.toml``: the URDF, palm link, palm normal and handprint
    threshold, and the optional settings with their defaults, commented out."""
    defaults = []
    skip = {"name", "urdf", "palm_link", "palm_normal", "handprint_threshold", "palm_center", "closing"}
    for f in fields(GripperConfig):
        if f.name in skip or f.default is MISSING:
            continue
        value = f.default
        if isinstance(value, tuple):
            value = list(value)
        text = f'"{value}"' if isinstance(value, str) else (str(value).replace("'", '"'))
        defaults.append(f"# {f.name} = {text}")
    measured = _fmt(guess.measured) if np.any(guess.measured) else "nothing moved"
    normal = ", ".join(f"{v:.1f}" for v in guess.normal)
    return f"""# Gripper '{name}', added by `goag gripper add` from {urdf}.
# Check the values marked CHECK, then run `goag gripper check {name}`.
urdf = "{urdf.name}"

# CHECK: the link whose frame is the palm frame, the networks' canonical frame
# ({palm_note}).
palm_link = "{palm_link}"

# CHECK: the unit direction the palm faces (towards a grasped object), in the palm frame.
# Guessed: every joint from 0 (clipped to its limits) to {CLOSING_FRACTION:.0%} of its range; per finger, the
# fingertip displacement minus its component along the finger; mean over the fingers (thumb left
# out): {measured}; snapped to the nearest axis. Fingers used: {", ".join(guess.fingers)}.
palm_normal = [{normal}]

# CHECK: handprint points are the surface samples whose normal has a dot product with palm_normal
# above this at reference_pose (pads and inner sides of the fingers); lower it to keep more.
handprint_threshold = {DEFAULT_THRESHOLD}

# Optional settings, with their defaults (see goag.hand.gripper.GripperConfig):
{chr(10).join(defaults)}
#
# [locked_joints]       # movable joints held at a constant (e.g. a wrist) [rad or m]
# wrist_joint = 0.0
#
# [couplings]           # follower = {{ leader, multiplier, offset }}, on top of URDF mimic tags
# joint_2 = {{ leader = "joint_1", multiplier = 1.0, offset = 0.0 }}
#
# [open_pose]           # the straight/open hand the optimiser starts from (missing: 0 clipped)
# [reference_pose]      # where the handprint facing test is made (default: open_pose)
"""


def _as_normal(normal: np.ndarray) -> tuple[float, float, float]:
    x, y, z = (float(v) for v in normal)
    return (x, y, z)


def _read_config(path: Path, name: str) -> GripperConfig:
    """The config as a later load reads it from ``path`` (a temporary folder: the name given)."""
    return replace(GripperConfig.from_toml(path), name=name)


def add_gripper(
    urdf: Path | str,
    name: str,
    root: Path = GRIPPERS_ROOT,
    palm_link: str | None = None,
    build_workspace: bool = True,
) -> str:
    """Create ``root/<name>/`` from a URDF and return a report of what was made and what to check.

    The folder gets the URDF with its meshes (see :func:`_copy_urdf_with_meshes`), a commented
    ``gripper.toml`` with the palm link (default: :func:`goag.hand.gripper.default_palm_link`),
    the palm normal guessed by :func:`goag.hand.derive.guess_palm_normal`, the palm point of
    :func:`goag.hand.derive.derived_palm_center` and the ``[closing]`` table of
    :func:`goag.hand.derive.derived_closing_directions` (judged about that palm point),
    ``taxonomy.json`` from :func:`goag.hand.topology.default_taxonomy`, and, with
    ``build_workspace``, the workspace. The URDF is checked first (:func:`urdf_problems`), then
    loaded once, from the copy; every value measured on it reconfigures that gripper
    (:meth:`Gripper.with_config`) to the config as it is written. The folder is built in a hidden
    temporary folder and renamed into place, so a failure leaves nothing behind. An existing
    folder is never overwritten.
    """
    urdf = Path(urdf).resolve()
    if not _NAME.match(name):
        raise GripperError(f"invalid gripper name '{name}': use letters, digits, '_' and '-'")
    dest = Path(root) / name
    if dest.exists():
        raise GripperError(
            f"{dest} exists already; goag never overwrites a gripper folder: choose another name or remove it"
        )
    problems = urdf_problems(urdf, palm_link)
    if problems:
        raise GripperError(f"{urdf}: cannot add this URDF:\n  - " + "\n  - ".join(problems))
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=dest.parent, prefix=f".{name}.tmp-"))
    config_path = tmp / CONFIG_FILE
    try:
        copied, rewritten = _copy_urdf_with_meshes(urdf, tmp)
        probe = Gripper.from_urdf(
            tmp / urdf.name, palm_link=palm_link, name=name, handprint_threshold=PROBE_THRESHOLD
        )
        guess = guess_palm_normal(probe)
        palm = probe.palm_link
        if palm_link is not None:
            palm_note = "given to `goag gripper add`"
        elif palm == probe.root_link:
            palm_note = "the URDF's root link"
        else:
            palm_note = f"the link with geometry nearest the root link '{probe.root_link}', which has none"
        config_path.write_text(_config_skeleton(name, urdf, palm, palm_note, guess), encoding="utf-8")
        gripper = probe.with_config(_read_config(config_path, name))
        with open(config_path, "a", encoding="utf-8") as f:
            f.write(_palm_center_entry(derived_palm_center(gripper)))
        gripper = gripper.with_config(_read_config(config_path, name))
        with open(config_path, "a", encoding="utf-8") as f:
            f.write(_closing_table(derived_closing_directions(gripper)))
        gripper = gripper.with_config(_read_config(config_path, name))
        taxonomy = default_taxonomy(gripper)
        taxonomy.save(tmp / TAXONOMY_FILE)
        workspace = _build_workspace(gripper, dest, build_workspace)
        os.rename(tmp, dest)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    lines = [f"added gripper '{name}' in {dest}"]
    lines.append(f"  {urdf.name} (from {urdf})")
    if probe.unknown_urdf_tags:
        lines.append(f"  {unknown_tags_text(probe.unknown_urdf_tags)}")
    for path in copied:
        lines.append(f"  {path}")
    for old, new in rewritten.items():
        lines.append(f"  mesh reference '{old}' rewritten to '{new}'")
    lines.append(
        f"  {CONFIG_FILE}: palm_link '{palm}' ({palm_note}), palm_normal {_fmt(guess.normal)} "
        f"(measured closing direction {_fmt(guess.measured)})"
    )
    fingers = {n: list(r.links) for n, r in taxonomy.grasp_types["f23"].regions.items()}
    lines.append(f"  {TAXONOMY_FILE}: {', '.join(taxonomy.grasp_type_names)}; fingers:")
    lines += [f"    {n}: {', '.join(links)}" for n, links in fingers.items()]
    lines.append(f"  handprint: {len(gripper.handprint.points)} points on {len(gripper.link_names)} links")
    lines.append(
        f"  palm_center {_fmt(gripper.config.palm_center)}: derived from the palm's surface and the open hand"
    )
    lines.append(f"  closing directions (the planner's closing stage): {_closing_text(gripper)}")
    lines.append("workspace: " + workspace)
    lines += [
        "check and edit:",
        f"  1. palm_normal in {CONFIG_FILE}: the palm must face it (the guess assumes fingers that curl",
        f"     towards the palm side); and palm_link ('{palm}') if that is not the palm",
        "  2. handprint_threshold: the handprint should cover the pads and inner sides of the fingers",
        "     (look at it in the workbench); ignored_links for a forearm or a mounting flange;",
        "     locked_joints for a wrist; couplings for joints one actuator drives",
        f"  3. the finger names in {TAXONOMY_FILE} (the thumb and the finger order are guessed), and",
        "     regenerate it if you change the config (the upper_palm box is measured on the handprint)",
        f"  4. [closing] in {CONFIG_FILE}: +1 / -1 the way each joint curls a finger onto an object,",
        "     0 for spread and wrist joints (derived from the kinematics; thumbs that oppose across the",
        "     palm are often wrongly 0)",
        f"  5. `goag gripper check {name}`, then `goag train --gripper {name}`",
    ]
    return "\n".join(lines)


def _palm_center_entry(center: np.ndarray) -> str:
    """The ``palm_center`` line of a new ``gripper.toml``, with its comment."""
    return (
        "\n# CHECK: the palm point that sampled palm poses put on the object's hull [m]: derived as the\n"
        "# front of the palm link's palm-facing surface, moved forward past the open hand near the palm\n"
        "# axis (goag.hand.derive.derived_palm_center).\n"
        f"palm_center = [{', '.join(f'{v:.4f}' for v in center)}]\n"
    )


def _closing_table(directions: dict[str, int]) -> str:
    """The ``[closing]`` table of a new ``gripper.toml``."""
    rows = "\n".join(f'"{name}" = {value}' for name, value in directions.items())
    return (
        "\n# CHECK: which way each joint closes the hand (+1 / -1; 0: a spread or wrist joint, held still)\n"
        "# in the planner's closing stage (goag/plan/closing.py). Derived from the kinematics\n"
        "# (goag.hand.derive.derived_closing_directions); the physics protocols derive their own per grasp.\n"
        f"[closing]\n{rows}\n"
    )


def _closing_text(gripper: Gripper) -> str:
    directions = gripper.closing_directions
    groups = {1: "+1", -1: "-1", 0: "held (0)"}
    parts = []
    for value, label in groups.items():
        names = [n for n, v in directions.items() if v == value]
        if names:
            parts.append(f"{label}: {', '.join(names)}")
    return "; ".join(parts)


def _build_workspace(gripper: Gripper, dest: Path, build: bool) -> str:
    """Build and cache the workspace of a new gripper (in its folder); a failure is reported, not
    raised, since the gripper folder is usable without it (`goag train` builds it)."""
    if not build:
        return "not built (skipped); `goag train` builds it"
    try:
        ws = Workspace.for_gripper(gripper, progress=False)
    except Exception as exc:  # the gripper folder stays usable; report and go on
        return f"not built: {type(exc).__name__}: {exc}"
    return f"{ws.num_points} basis points built and cached in {dest}"


# Commands -----------------------------------------------------------------------------------


def gripper_list() -> None:
    """List the registered grippers."""
    print(list_grippers())


def gripper_check(gripper: tyro.conf.Positional[str]) -> None:
    """Load a gripper (registered name, gripper folder or URDF path) and print what it holds,
    or every problem found (non-zero exit status on errors)."""
    text, code = check_gripper(gripper)
    print(text)
    raise SystemExit(code)


def gripper_add(
    urdf: tyro.conf.Positional[Path],
    name: str,
    palm_link: str | None = None,
    no_workspace: bool = False,
) -> None:
    """Register a URDF as ``grippers/<name>/`` with a config skeleton, a guessed palm direction,
    a taxonomy template and its workspace; prints what to check and edit next."""
    print(add_gripper(urdf, name, palm_link=palm_link, build_workspace=not no_workspace))


def run(args: list[str]) -> None:
    """``goag gripper list|check|add`` with the arguments after ``gripper``."""
    tyro.extras.subcommand_cli_from_dict(
        {"list": gripper_list, "check": gripper_check, "add": gripper_add},
        args=args,
        prog="goag gripper",
    )
