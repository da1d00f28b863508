"""Contact sources: the planner's first stage, which gives the contact field ĉ on the basis points.

A source is a class registered by name in :data:`CONTACT_SOURCES` (with
:func:`register_contact_source`); ``PlannerConfig.contact_source`` names the one a planner uses, and
the benchmark compares the method's source (:data:`DEFAULT_CONTACT_SOURCE`) with every other
registered one (:data:`goag.eval.results.VARIANTS`). A new source is one class::

    @register_contact_source
    class Everywhere(ContactSource):
        name = "everywhere"
        label = "contacts everywhere"
        description = "ĉ = 1 on every basis point near the object"

        def predict(self, planner, enc, z, grasp_type, generator):
            return torch.ones_like(enc.field)

The planner draws the latent samples z ~ N(0, I) (B, ψ) before it asks a source (so every source
sees the same random stream and its proposals pair grasp by grasp with the others'), and with them,
when no type is asked of a typed CVAE, the type each grasp's field is decoded for (the mixture);
it keeps ĉ
only on the basis points nearest the object, within the source's :meth:`ContactSource.surface_gate`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, ClassVar

import torch
from torch import Tensor

from ..errors import GoagError
from ..registry import registrar

if TYPE_CHECKING:
    from .planner import GraspPlanner, ObjectEncoding, PlannerConfig

__all__ = [
    "CONTACT_SOURCES",
    "DEFAULT_CONTACT_SOURCE",
    "CVAEContacts",
    "ContactSource",
    "RandomContacts",
    "registered_contact_source",
    "register_contact_source",
]


class ContactSource(ABC):
    """Where the contact field ĉ (B, M) of stage 1 comes from."""

    name: ClassVar[str]
    """Its name in :data:`CONTACT_SOURCES`, ``PlannerConfig.contact_source`` and the benchmark's
    variants."""
    label: ClassVar[str]
    """Its row label in the benchmark's tables."""
    description: ClassVar[str]
    """One line for the benchmark's reports."""

    def surface_gate(self, cfg: PlannerConfig) -> float | None:
        """The lowest quantile of each grasp's F_O that ĉ is kept on (None: everywhere); the
        planner's ``surface_gate`` unless the source fixes its own."""
        return cfg.surface_gate

    @abstractmethod
    def predict(
        self,
        planner: GraspPlanner,
        enc: ObjectEncoding,
        z: Tensor,
        grasp_type: Tensor | None,
        generator: torch.Generator | None,
    ) -> Tensor:
        """(B, M) ĉ in [0, 1] on ``planner.basis`` for the object seen from each palm pose of
        ``enc``, given the latent samples z (B, ψ) and the type (B,) each field is for (the asked
        type, ``enc.grasp_type``, or in the mixture the one drawn for each grasp; None: no type,
        the planner's CVAE is untyped); random draws come from ``generator``."""


CONTACT_SOURCES: dict[str, type[ContactSource]] = {}
"""Every contact source, by name."""

DEFAULT_CONTACT_SOURCE = "cvae"
"""The method's source: the benchmark's ``goag`` and ``no-fc`` variants use it."""


register_contact_source = registrar(CONTACT_SOURCES, "contact source")
"""Register a contact source under its ``name`` (a class decorator); a name taken already raises."""


def registered_contact_source(name: str) -> ContactSource:
    """The registered source ``name``; an unknown name raises, listing the registered ones."""
    if name not in CONTACT_SOURCES:
        raise GoagError(
            f"PlannerConfig.contact_source must be one of {', '.join(map(repr, CONTACT_SOURCES))}; got {name!r}"
        )
    return CONTACT_SOURCES[name]()


@register_contact_source
class CVAEContacts(ContactSource):
    """The learned prior: the CVAE decoder's ĉ for each latent sample."""

    name = "cvae"
    label = "CVAE contacts"
    description = "the CVAE decoder's contact field"

    def predict(
        self,
        planner: GraspPlanner,
        enc: ObjectEncoding,
        z: Tensor,
        grasp_type: Tensor | None,
        generator: torch.Generator | None,
    ) -> Tensor:
        return planner.cvae.decode(enc.field, z, grasp_type)


@register_contact_source
class RandomContacts(ContactSource):
    """The baseline that measures what the learned prior adds: uniform noise instead of ĉ, on the
    basis points nearest the object only; for a grasp asked for a type, only on those the type's
    links can reach (`GraspPlanner.type_reach`), so that it competes with the CVAE on the same links."""

    name = "random"
    label = "random contacts"
    description = (
        "baseline: ĉ replaced by random values near the object, force closure and optimiser unchanged"
    )
    gate: ClassVar[float] = 0.05
    """The lowest quantile of F_O the noise is kept on, whatever ``PlannerConfig.surface_gate``
    says: where the object is, as any contact must be."""

    def surface_gate(self, cfg: PlannerConfig) -> float | None:
        return self.gate

    def predict(
        self,
        planner: GraspPlanner,
        enc: ObjectEncoding,
        z: Tensor,
        grasp_type: Tensor | None,
        generator: torch.Generator | None,
    ) -> Tensor:
        # The asked type only: the mixture's drawn type says nothing about where noise may go.
        noise = torch.rand(enc.field.shape[0], planner.basis.shape[0], generator=generator).to(planner.device)
        if enc.grasp_type is not None:
            noise = noise * planner.type_reach(enc.grasp_type)
        return noise
