"""The compensator registry: every compensator type is one module and one entry here.

A :class:`CompensatorType` says what a type is called, which parameters it takes (with their
defaults and ranges, as :class:`~rths_msgs_py.params.ParameterSpec`), whether it is designed
from an identified ARX model, how it is built, and which variants the studies run. Everything
else derives from the registry: the compensator node's parameter descriptors
(:mod:`rths_compensator.parameters`), ``rths design``'s options (:mod:`rths_compensator.cli`),
the compensator sweep and the RTHS campaign (:func:`study_variants`).

The built-in types are the modules of :mod:`rths_compensator.compensators`. A lab adds its own
either by calling :func:`register` before the registry is used, or from a package of its own
through the entry-point group ``rths.compensators`` (each entry point names a
:class:`CompensatorType`), which every ``rths`` process and node loads on first use.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from rths_compensator.design.compensator_design import CompensatorDesign, CompensatorError
from rths_compensator.design.fir_problem import DEFAULT_EPSILON
from rths_compensator.identification.arx_fit import IdentificationError
from rths_compensator.identification.model_files import read_model
from rths_msgs_py.files import resolve_path
from rths_msgs_py.models.arx import ArxModel
from rths_msgs_py.params import ParameterError, ParameterSpec, ParameterValue
from rths_msgs_py.registry import Registry

ENTRY_POINT_GROUP = 'rths.compensators'
"""Entry-point group through which a package of a lab's own adds compensator types."""

MODEL_FILE = ParameterSpec(
    name='model_file',
    default='',
    description='Identified ARX model file (rths identify) for the model-based types.',
    flag='model',
    path=True,
)
"""The parameter of every type designed from an identified model (``needs_model``)."""

EPSILON = ParameterSpec(
    name='epsilon',
    default=DEFAULT_EPSILON,
    description='Tolerance of Eqs. 12-14 and of the DC-gain check of the compensated plant.',
    min_value=0.0,
    max_value=1.0,
)
"""The tolerance shared by the FIR design and every design's DC-gain check."""


class RegistryError(CompensatorError):
    """A compensator type that cannot be registered (a clash), or one that is not registered."""


@dataclass(frozen=True, kw_only=True)
class StudyVariants:
    """The designs of one type a study runs: every combination of ``axes``, with ``fixed``.

    Attributes:
        axes: Parameter name to the values the study varies it over (in label order).
        fixed: Parameter values held for every variant.

    """

    axes: Mapping[str, tuple[ParameterValue, ...]] = field(default_factory=dict)
    fixed: Mapping[str, ParameterValue] = field(default_factory=dict)


@dataclass(frozen=True, kw_only=True)
class DesignContext:
    """What a type's build needs besides its parameters: the loop rate, where files are."""

    rate_hz: float
    base_dir: Path | None = None
    given_model: ArxModel | None = None

    def model(self, spec: CompensatorSpec) -> ArxModel:
        """The identified model ``spec`` names, refused unless it is at the loop rate.

        ``given_model`` (an adaptive FIR's re-identified model) stands in for the file.

        Raises:
            CompensatorError: No such file, a bad field in it, or another rate.

        """
        model = self.given_model if self.given_model is not None else self._read_model(spec)
        if abs(model.rate_hz - self.rate_hz) > 1e-9 * self.rate_hz:
            msg = (
                f'model_file: the model is at {model.rate_hz:g} Hz, the loop at {self.rate_hz:g} Hz'
            )
            raise CompensatorError(msg)
        return model

    def _read_model(self, spec: CompensatorSpec) -> ArxModel:
        try:
            model = read_model(resolve_path(str(spec.values['model_file']), self.base_dir))
        except IdentificationError as err:
            msg = f'model_file: {err}'
            raise CompensatorError(msg) from None
        return model


@dataclass(frozen=True, kw_only=True)
class CompensatorType:
    """One compensator type: its parameters, how it is built, what the studies run of it.

    Attributes:
        name: The type's name (the node's ``type`` parameter, ``rths design --type``).
        summary: One line: what the compensator is (help texts, docs).
        build: Makes the checked design from a specification for a loop rate; raises
            :class:`CompensatorError` with the reason when it cannot.
        parameters: The type's own parameters. A name two types share (``epsilon``) must be
            declared identically by both: it is one node parameter.
        needs_model: Designed from an identified ARX model (adds ``model_file``, required).
        required: Parameters that must be given (not empty) for this type.
        validate: Cross-parameter checks that need the loop rate (``fc_hz`` below Nyquist),
            run when a specification is made for a rate; raise :class:`ParameterError`.
        studies: Study name (``sweep``, ``rths``) to the variants that study runs.
        labels: Parameter name to its prefix in a study label (``n_taps`` -> ``n``: ``n200``).
        cost: A relative design cost, so that a pool of designs starts the slow ones first.
        designable: Offered by ``rths design`` (``file`` is not: it reads a design).

    """

    name: str
    summary: str
    build: Callable[[CompensatorSpec, DesignContext], CompensatorDesign]
    parameters: tuple[ParameterSpec, ...] = ()
    needs_model: bool = False
    required: tuple[str, ...] = ()
    validate: Callable[[Mapping[str, ParameterValue], float], None] | None = None
    studies: Mapping[str, StudyVariants] = field(default_factory=dict)
    labels: Mapping[str, str] = field(default_factory=dict)
    cost: Callable[[Mapping[str, ParameterValue]], float] = lambda _values: 0.0
    designable: bool = True

    @property
    def all_parameters(self) -> tuple[ParameterSpec, ...]:
        """The type's parameters, ``model_file`` first for a model-based type."""
        return (MODEL_FILE, *self.parameters) if self.needs_model else self.parameters

    def label(self, values: Mapping[str, ParameterValue], axes: Sequence[str]) -> str:
        """A study label: the name, then each varied value with its prefix (``fir-ls-n200``)."""
        parts = [self.name]
        for name in axes:
            value = values[name]
            text = f'{value:g}' if isinstance(value, float) else str(value)
            parts.append(f'{self.labels.get(name, "")}{text}')
        return '-'.join(parts)


_REGISTRY: Registry[CompensatorType] = Registry(
    what='compensator type',
    field='type',
    name_of=lambda kind: kind.name,
    error=RegistryError,
    reserved=lambda name: _reserved(name),  # noqa: PLW0108 - defined below
)
_loaded = False


def _builtins_and_plugins() -> None:
    """Load the built-in types and the entry-point plugins once (on first use)."""
    global _loaded  # noqa: PLW0603 - the registry is process-wide by design
    if _loaded:
        return
    _loaded = True
    import rths_compensator.compensators  # noqa: F401 - registers the built-in types

    for point in entry_points(group=ENTRY_POINT_GROUP):
        try:
            kind = point.load()
        except Exception as err:  # a plugin's own import error, named
            msg = f'entry point {point.name} ({point.value}): cannot load: {err}'
            raise RegistryError(msg) from err
        if not isinstance(kind, CompensatorType):
            msg = f'entry point {point.name} ({point.value}): not a CompensatorType'
            raise RegistryError(msg)
        if kind.name in _REGISTRY:
            msg = f'entry point {point.name} ({point.value}): the type {kind.name} is taken'
            raise RegistryError(msg)
        register(kind)


def register(kind: CompensatorType) -> CompensatorType:
    """Add a compensator type to the registry and return it.

    Raises:
        RegistryError: The name is taken, or a parameter clashes with another type's.

    """
    if kind.name in _REGISTRY or _reserved(kind.name):
        return _REGISTRY.register(kind)  # refused, with the reason
    shared = {spec.name: spec for spec in parameter_specs(loaded=False)}
    for spec in kind.all_parameters:
        if _reserved(spec.name):
            msg = f"{kind.name}: parameter {spec.name} is the node's own"
            raise RegistryError(msg)
        if spec.name in shared and shared[spec.name] != spec:
            msg = (
                f'{kind.name}: parameter {spec.name} is declared differently by another type '
                '(a shared parameter is one node parameter: declare it identically)'
            )
            raise RegistryError(msg)
    return _REGISTRY.register(kind)


def unregister(name: str) -> CompensatorType:
    """Remove a type (tests and interactive sessions; the built-ins stay in other processes).

    Raises:
        RegistryError: No such type.

    """
    return _REGISTRY.unregister(name)


def compensator_type(name: str) -> CompensatorType:
    """The registered type ``name``.

    Raises:
        CompensatorError: No such type (the message lists the registered ones).

    """
    _builtins_and_plugins()
    return _REGISTRY.get(name)


def type_names() -> tuple[str, ...]:
    """The registered type names, in registration order."""
    _builtins_and_plugins()
    return _REGISTRY.names()


def compensator_types() -> Iterator[CompensatorType]:
    """The registered types, in registration order."""
    _builtins_and_plugins()
    yield from _REGISTRY


_NODE_PARAMETER_NAMES = frozenset({'type', 'loop_rate_hz', 'expected_recorders', 'gain_limit'})
_NODE_PARAMETER_GROUPS = ('switch.', 'adaptive.', 'realtime.')
"""The compensator node's own parameters (and groups of them): no type may take these names."""


def _reserved(name: str) -> bool:
    return name in _NODE_PARAMETER_NAMES or name.startswith(_NODE_PARAMETER_GROUPS)


def parameter_specs(*, loaded: bool = True) -> tuple[ParameterSpec, ...]:
    """Every type's parameters, each shared name once, in registration order."""
    if loaded:
        _builtins_and_plugins()
    seen: dict[str, ParameterSpec] = {}
    for kind in _REGISTRY:
        for spec in kind.all_parameters:
            seen.setdefault(spec.name, spec)
    return tuple(seen.values())


@dataclass(frozen=True)
class CompensatorSpec:
    """A checked request for one compensator: its type and the values of its parameters.

    Make one with :meth:`of`; ``values`` holds exactly the type's parameters (defaults filled
    in), which is what design files and reports record.
    """

    type: str = 'none'
    values: Mapping[str, ParameterValue] = field(default_factory=dict)

    @classmethod
    def of(cls, type: str = 'none', /, **given: Any) -> CompensatorSpec:
        """Check ``given`` against the type's parameters; another type's parameter is dropped.

        A parameter that belongs to a different registered type is ignored (the node holds
        every type's parameters; only the active type's matter).

        Raises:
            CompensatorError: Unknown type or parameter, a refused value (named), a missing
                model file.

        """
        kind = compensator_type(type)
        own = {spec.name: spec for spec in kind.all_parameters}
        known = {spec.name for spec in parameter_specs()}
        unknown = sorted(set(given) - known)
        if unknown:
            msg = f'{unknown[0]}: not a parameter of any compensator type'
            raise CompensatorError(msg)
        values: dict[str, ParameterValue] = {}
        for name, spec in own.items():
            try:
                values[name] = spec.check(given.get(name, spec.default))
            except ParameterError as err:
                raise CompensatorError(str(err)) from None
        if kind.needs_model and not values['model_file']:
            msg = f'model_file: {kind.name} is designed from an identified model; give its file'
            raise CompensatorError(msg)
        for name in kind.required:
            if values[name] in ('', None):
                msg = f'{name}: required when type is {kind.name}'
                raise CompensatorError(msg)
        return cls(type, values)

    @property
    def kind(self) -> CompensatorType:
        """The registered type."""
        return compensator_type(self.type)

    def __getitem__(self, name: str) -> ParameterValue:
        """The value of one of the type's parameters."""
        return self.values[name]

    def check_for_rate(self, rate_hz: float) -> None:
        """The type's cross-parameter checks at a loop rate.

        Raises:
            CompensatorError: A refused combination (named).

        """
        if self.kind.validate is not None:
            try:
                self.kind.validate(self.values, rate_hz)
            except ParameterError as err:
                raise CompensatorError(str(err)) from None


def validate_parameters(values: Mapping[str, ParameterValue], *, rate_hz: float) -> None:
    """Every type's cross-parameter checks on a node's values, whichever type is active.

    A node holds every type's parameters; a value that its type would refuse (``fc_hz`` above
    Nyquist while ``zpetc`` runs) is refused when it is set, not when that type is chosen.

    Raises:
        CompensatorError: The first refused value (named).

    """
    for kind in compensator_types():
        if kind.validate is None:
            continue
        own = {s.name: values[s.name] for s in kind.all_parameters if s.name in values}
        try:
            kind.validate(own, rate_hz)
        except ParameterError as err:
            raise CompensatorError(str(err)) from None


def build_design(
    spec: CompensatorSpec,
    *,
    rate_hz: float,
    base_dir: Path | None = None,
    model: ArxModel | None = None,
) -> CompensatorDesign:
    """Build and check the compensator ``spec`` describes, for the loop rate.

    ``model`` replaces the model file of a model-based type (the adaptive FIR's redesigns).

    Raises:
        CompensatorError: The design cannot be made (the message says why).

    """
    spec.check_for_rate(rate_hz)
    context = DesignContext(rate_hz=rate_hz, base_dir=base_dir, given_model=model)
    return spec.kind.build(spec, context)


def study_variants(
    study: str,
    *,
    common: Mapping[str, ParameterValue],
    axes: Mapping[str, Mapping[str, tuple[ParameterValue, ...]]] | None = None,
) -> list[tuple[str, CompensatorSpec]]:
    """Every labelled specification a study runs, from the types that take part in it.

    Args:
        study: The study's name (``sweep``, ``rths``).
        common: Values given to every type that has the parameter (``model_file``,
            ``epsilon``).
        axes: Per type, axes that replace the type's own (a reduced grid).

    """
    out: list[tuple[str, CompensatorSpec]] = []
    for kind in compensator_types():
        variants = kind.studies.get(study)
        if variants is None:
            continue
        grid = dict(variants.axes) | dict((axes or {}).get(kind.name, {}))
        own = {spec.name for spec in kind.all_parameters}
        shared = {k: v for k, v in common.items() if k in own}
        for combo in itertools.product(*grid.values()):
            values = shared | dict(variants.fixed) | dict(zip(grid, combo, strict=True))
            out.append((kind.label(values, list(grid)), CompensatorSpec.of(kind.name, **values)))
    return out


def design_cost(spec: CompensatorSpec) -> float:
    """The type's relative design cost of ``spec`` (0 for the fast types)."""
    cost = spec.kind.cost(spec.values)
    return cost if math.isfinite(cost) else 0.0
