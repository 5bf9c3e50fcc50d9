"""Run a pipeline's grammar nodes (stages mass, component, facade, insert) into a ProceduralModel."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import ParameterError, Problem, ProblemList, ProcAgeError
from ..mesh import Mesh
from ..schema import Pipeline, get_node_type
from .assets import load_asset
from .common import NodeInputError, ensure_attrs
from .model import ProceduralModel

GRAMMAR_STAGES = ("mass", "component", "facade", "insert")


@dataclass
class GrammarContext:
    """What a grammar node may use besides the model and its parameters.

    seed : int, the build seed
    node_index : index of the running node in the pipeline (``nodes[i]`` of the preset)
    rng : numpy Generator of the running node, from ``SeedSequence([seed, node_index])`` — a node's
        draws do not depend on what other nodes drew
    assets : cache name → Mesh of loaded detail models
    solids : the model mesh after the last mass-modeling node (the closed solids occlusion tests
        use); None before any
    occluders : closed meshes of other buildings (CGA's inter occlusion), in the build's coordinates
    """

    seed: int = 0
    node_index: int = 0
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(np.random.SeedSequence([0, 0])))
    assets: dict[str, Mesh] = field(default_factory=dict)
    solids: Mesh | None = None
    occluders: tuple[Mesh, ...] = ()

    def begin(self, index: int) -> None:
        """Prepare for node ``index``: its own seeded generator."""
        self.node_index = index
        self.rng = np.random.default_rng(np.random.SeedSequence([self.seed, index]))

    def asset(self, name_or_path: str) -> Mesh:
        """The detail model ``name_or_path`` (loaded once per build)."""
        if name_or_path not in self.assets:
            self.assets[name_or_path] = load_asset(name_or_path)
        return self.assets[name_or_path]

    def volume(self, model: ProceduralModel) -> Mesh:
        """The closed solids for occlusion tests: faces belonging to a part (``part`` ≥ 0) of the
        mesh after mass modeling (facade splits do not change the solids, so the coarse mesh is exact)."""
        mesh = self.solids if self.solids is not None else model.mesh
        part = mesh.attrs.get("part")
        return mesh if part is None else mesh.subset(part >= 0)


def empty_model() -> ProceduralModel:
    """A model with no faces (the start of every build)."""
    return ProceduralModel(ensure_attrs(Mesh.empty()))


def build(pipeline: Pipeline, seed: int | None = None,
          occluders: Mesh | Sequence[Mesh] | None = None) -> ProceduralModel:
    """Run the enabled grammar nodes of ``pipeline`` in order and return the procedural model.

    Nodes of the other stages (grid, simulation …) are skipped. Deterministic in (pipeline, seed);
    ``seed`` None uses the pipeline's. ``occluders``: a closed mesh or several (other buildings, in the
    pipeline's coordinates) that insert and choose occlusion tests check besides the building's own parts
    (their ``inter`` target); the model does not include them. A node that cannot run raises ProblemList
    naming the pipeline, the node (``nodes[i].key``), the value and what was expected.
    """
    seed = pipeline.seed if seed is None else seed
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ParameterError(f"seed = {seed!r}: expected a whole number >= 0")
    where = pipeline.name
    if isinstance(occluders, Mesh):
        occluders = (occluders,)
    ctx = GrammarContext(int(seed), occluders=tuple(m for m in occluders or () if m is not None))
    model = empty_model()
    for i, node in enumerate(pipeline.nodes):
        if not node.enabled:
            continue
        nt = get_node_type(node.type)
        stage = nt.schema.stage
        if stage not in GRAMMAR_STAGES:
            continue
        ctx.begin(i)
        try:
            model = nt.run(model, node.params, ctx)
        except NodeInputError as exc:
            raise ProblemList([Problem(where, f"nodes[{i}].{exc.key}", exc.value, f"{exc.expected} "
                                        f"(node {node.type!r})")]) from None
        except ProblemList:
            raise
        except ProcAgeError as exc:
            raise ProblemList([Problem(where, f"nodes[{i}]", node.type, f"a node that can run: {exc}")]) from None
        if stage == "mass":
            ctx.solids = model.mesh
    return model
