"""Trained weights on disk: ``<name>.safetensors`` (no pickle) + ``<name>.json`` (the model card).

The card says what the weights are for and how they were made: gripper, joint and link names,
number of basis points and workspace hash (the weights are only meaningful on that exact
basis), model config, data recipe and size, epochs, wall time, hardware, metrics, command line
and git revision. :func:`load_checkpoint` refuses weights made for another gripper or workspace.

Weights are stored as float16 by default (the default CVAE is 8.9 M parameters: 17.9 MB instead
of 35.8 MB) and loaded back as float32; buffers (BatchNorm statistics) keep their dtype.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import subprocess
import sys
import time
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, TypeVar

import torch
from safetensors.torch import load_file, save
from torch import nn

from ..errors import GoagError
from ..files import atomic_write
from ..hand.gripper import GRIPPERS_ROOT
from .cvae import CVAE, CVAEConfig
from .links_mapper import LinksMapper, LinksMapperConfig

CARD_FORMAT = 1
EXPECTED_KEYS = ("gripper", "joint_names", "link_names", "num_basis", "workspace_hash")

C = TypeVar("C")

if TYPE_CHECKING:
    from ..hand.gripper import Gripper
    from ..hand.workspace import Workspace

WEIGHTS_DIR = "weights"
"""Sub-folder of a gripper folder holding its shipped checkpoints."""


class CheckpointMismatchError(GoagError):
    """The checkpoint was made for another gripper, joint/link set or workspace."""

    def __init__(self, path: Path, mismatches: list[str]) -> None:
        self.path = path
        self.mismatches = mismatches
        lines = "\n".join(f"  - {m}" for m in mismatches)
        super().__init__(f"checkpoint {path} does not match the gripper it is loaded for:\n{lines}")


def basis_meta(gripper: Gripper, workspace: Workspace) -> dict:
    """What a checkpoint must match to be used with this gripper (see :func:`check_card`)."""
    return {
        "gripper": gripper.name,
        "joint_names": list(gripper.joint_names),
        "link_names": list(gripper.link_names),
        "num_basis": workspace.num_points,
        "workspace_hash": workspace.hash,
    }


def default_weights(gripper_name: str, root: Path = GRIPPERS_ROOT) -> dict[str, Path]:
    """Stems of the shipped checkpoints of a gripper."""
    folder = Path(gripper_name) if (Path(gripper_name) / "gripper.toml").is_file() else root / gripper_name
    return {kind: folder / WEIGHTS_DIR / kind for kind in ("cvae", "links_mapper")}


def missing_weights(stems: Mapping[str, Path]) -> list[str]:
    """The kinds of ``stems`` (kind → checkpoint stem, as `default_weights` gives them) whose
    ``.safetensors`` file is not there."""
    return [kind for kind, stem in stems.items() if not stem.with_suffix(".safetensors").is_file()]


def check_weights(gripper_name: str, stems: Mapping[str, Path]) -> None:
    """Raise a :class:`GoagError` that says how to train them when weights of ``stems`` are missing
    (`missing_weights`)."""
    missing = missing_weights(stems)
    if missing:
        folder = next(iter(stems.values())).parent
        raise GoagError(
            f"no trained {' and '.join(missing)} weights for gripper '{gripper_name}' in {folder}: "
            f"run `goag train --gripper {gripper_name}`"
        )


def _stem(path: str | os.PathLike[str]) -> Path:
    path = Path(path)
    return path.with_suffix("") if path.suffix in (".safetensors", ".json") else path


def git_revision() -> str:
    """``git rev-parse HEAD`` of the goag source tree (+ "-dirty" with local changes), or "unknown"."""
    cwd = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True, timeout=5, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=cwd,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return rev + ("-dirty" if dirty else "") if rev else "unknown"


def hardware_string(device: torch.device | str | None = None) -> str:
    """E.g. "NVIDIA H100 80GB HBM3 (CUDA 12.4), torch 2.5.1" or "Intel Xeon (16 cores), torch 2.5.1"."""
    device = torch.device(device) if device is not None else torch.device("cpu")
    if device.type == "cuda" and torch.cuda.is_available():
        count = torch.cuda.device_count()
        name = f"{torch.cuda.get_device_name(device)} x{count} (CUDA {torch.version.cuda})"
    else:
        name = platform.processor() or platform.machine()
        try:
            for line in Path("/proc/cpuinfo").read_text().splitlines():
                if line.startswith("model name"):
                    name = line.split(":", 1)[1].strip()
                    break
        except OSError:
            pass
        name = f"{name} ({os.cpu_count()} cores, {torch.get_num_threads()} torch threads)"
    return f"{name}, torch {torch.__version__}"


def config_to_dict(config: Any) -> dict[str, Any]:
    """A frozen config dataclass as JSON-ready values (paths as strings, tuples as lists)."""

    def convert(value: Any) -> Any:
        if isinstance(value, os.PathLike):
            return os.fspath(value)
        if isinstance(value, (tuple, list)):
            return [convert(v) for v in value]
        if isinstance(value, dict):
            return {k: convert(v) for k, v in value.items()}
        return value

    return {f.name: convert(getattr(config, f.name)) for f in dataclasses.fields(config)}


def config_from_dict(cls: type[C], values: Mapping[str, Any]) -> C:
    """Rebuild a config dataclass from :func:`config_to_dict` output; unknown keys are an error."""
    assert dataclasses.is_dataclass(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise ValueError(f"{cls.__name__} has no fields {unknown}; the checkpoint is from another version")
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for name, value in values.items():
        if isinstance(value, list) and typing.get_origin(hints[name]) is tuple:
            value = tuple(value)
        elif isinstance(value, str) and hints[name] is Path:
            value = Path(value)
        kwargs[name] = value
    return cls(**kwargs)


def save_checkpoint(
    path: str | os.PathLike[str],
    model: nn.Module,
    model_card: Mapping[str, Any],
    weights_dtype: Literal["float16", "float32"] = "float16",
) -> Path:
    """Write ``<path>.safetensors`` and ``<path>.json`` atomically; return the stem.

    The card is written as given, completed with what the process knows: ``command``
    (sys.argv), ``git_revision``, ``hardware``, ``torch_version``, ``created``, ``weights_dtype``,
    ``num_parameters`` and ``format`` (keys already present are kept). Floating-point parameters
    are cast to ``weights_dtype``; buffers keep their dtype.
    """
    stem = _stem(path)
    parameter_names = {name for name, _ in model.named_parameters()}
    dtype = getattr(torch, weights_dtype)
    tensors = {}
    for name, value in model.state_dict().items():
        value = value.detach().cpu()
        if name in parameter_names and value.is_floating_point():
            value = value.to(dtype)
        tensors[name] = value.contiguous().clone()
    card = dict(model_card)
    card.setdefault("format", CARD_FORMAT)
    card.setdefault("command", list(sys.argv))
    card.setdefault("git_revision", git_revision())
    card.setdefault("hardware", hardware_string())
    card.setdefault("torch_version", torch.__version__)
    card.setdefault("created", time.strftime("%Y-%m-%dT%H:%M:%S%z"))
    card["weights_dtype"] = weights_dtype
    card["num_parameters"] = sum(p.numel() for p in model.parameters())
    text = json.dumps(card, indent=2, sort_keys=False, default=str) + "\n"
    metadata = {"format": "goag", "kind": str(card.get("kind", "")), "weights_dtype": weights_dtype}
    weights_path = stem.with_name(stem.name + ".safetensors")
    weights = save(tensors, metadata=metadata)
    atomic_write(weights_path, lambda f: f.write(weights))
    atomic_write(stem.with_name(stem.name + ".json"), lambda f: f.write(text), binary=False)
    return stem


def _short(value: Any) -> str:
    text = str(value)
    return text if len(text) <= 12 else text[:12] + "…"


def _names_mismatch(what: str, ours: list[str], theirs: list[str]) -> str:
    missing = [n for n in theirs if n not in ours]
    extra = [n for n in ours if n not in theirs]
    parts = []
    if missing:
        parts.append(f"the gripper has {missing} that the checkpoint lacks")
    if extra:
        parts.append(f"the checkpoint has {extra} that the gripper lacks")
    if not parts:
        parts.append(f"same names, different order: checkpoint {ours}, gripper {theirs}")
    return f"{what} differ: " + "; ".join(parts)


def check_card(card: Mapping[str, Any], expected: Mapping[str, Any]) -> list[str]:
    """Every way ``card`` disagrees with ``expected`` (keys of EXPECTED_KEYS; absent keys skipped)."""
    unknown = sorted(set(expected) - set(EXPECTED_KEYS))
    if unknown:
        raise ValueError(f"unknown expected keys {unknown}; known: {list(EXPECTED_KEYS)}")
    gripper = expected.get("gripper", card.get("gripper", "<gripper>"))
    retrain = f"retrain with `goag train --gripper {gripper}`"
    out = []
    if "gripper" in expected and card.get("gripper") != expected["gripper"]:
        out.append(f"gripper differs: checkpoint {card.get('gripper')!r}, expected {expected['gripper']!r}")
    if "joint_names" in expected and list(card.get("joint_names", [])) != list(expected["joint_names"]):
        out.append(
            _names_mismatch("joint names", list(card.get("joint_names", [])), list(expected["joint_names"]))
        )
    if "link_names" in expected and list(card.get("link_names", [])) != list(expected["link_names"]):
        msg = _names_mismatch("link names", list(card.get("link_names", [])), list(expected["link_names"]))
        out.append(f"{msg} (the links mapper's labels index the link list; {retrain})")
    if "num_basis" in expected and card.get("num_basis") != expected["num_basis"]:
        out.append(
            f"number of basis points differs: checkpoint {card.get('num_basis')}, "
            f"workspace {expected['num_basis']} — {retrain}"
        )
    if "workspace_hash" in expected and card.get("workspace_hash") != expected["workspace_hash"]:
        out.append(
            f"workspace hash differs: checkpoint {_short(card.get('workspace_hash'))}, "
            f"gripper {_short(expected['workspace_hash'])} — the workspace was rebuilt; {retrain}"
        )
    return out


def load_checkpoint(
    path: str | os.PathLike[str], expected: Mapping[str, Any] | None = None
) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Read a checkpoint (stem, ``.safetensors`` or ``.json`` path) -> (float32 state dict, card).

    ``expected`` holds any of gripper, joint_names, link_names, num_basis, workspace_hash;
    :class:`CheckpointMismatchError` lists every disagreement.
    """
    stem = _stem(path)
    weights_path = stem.with_name(stem.name + ".safetensors")
    card_path = stem.with_name(stem.name + ".json")
    for p in (weights_path, card_path):
        if not p.exists():
            raise FileNotFoundError(
                f"checkpoint file {p} not found (a checkpoint is a .safetensors + .json pair)"
            )
    card = json.loads(card_path.read_text())
    if expected is not None:
        mismatches = check_card(card, expected)
        if mismatches:
            raise CheckpointMismatchError(stem, mismatches)
    state = {k: v.float() if v.is_floating_point() else v for k, v in load_file(str(weights_path)).items()}
    return state, card


def _check_kind(card: Mapping[str, Any], kind: str, stem: Path) -> None:
    if card.get("kind") != kind:
        raise ValueError(f"checkpoint {stem} holds a {card.get('kind')!r} model, not a {kind!r}")


def load_cvae(path: str | os.PathLike[str], expected: Mapping[str, Any] | None = None) -> tuple[CVAE, dict]:
    """The CVAE of a checkpoint, rebuilt from the card's ``model_config``, in eval mode on CPU."""
    state, card = load_checkpoint(path, expected)
    _check_kind(card, "cvae", _stem(path))
    model = CVAE(config_from_dict(CVAEConfig, card["model_config"]))
    model.load_state_dict(state)
    return model.eval(), card


def load_links_mapper(
    path: str | os.PathLike[str], expected: Mapping[str, Any] | None = None
) -> tuple[LinksMapper, dict]:
    """The links mapper of a checkpoint, rebuilt from the card's ``model_config``, in eval mode on CPU."""
    state, card = load_checkpoint(path, expected)
    _check_kind(card, "links_mapper", _stem(path))
    model = LinksMapper(config_from_dict(LinksMapperConfig, card["model_config"]))
    model.load_state_dict(state)
    return model.eval(), card
