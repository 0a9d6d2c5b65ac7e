"""Frame files: a planar frame in YAML (sections, members, masses, the slab) read and checked."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from rths_msgs_py.files import flag_field, mapping_field, number_field, read_mapping
from rths_msgs_py.models.plants import PlantError
from rths_msgs_py.models.specimen import Specimen
from rths_substructure.dynamics.frame import UNITS, FrameError, FrameModel, Member, Section


def _number(tree: Mapping[str, Any], key: str, where: str, *, positive: bool = True) -> float:
    return number_field(
        tree, key, where=where, error=FrameError, minimum=0.0 if positive else None, above=True
    )


def _flag(tree: Mapping[str, Any], key: str, where: str) -> bool:
    return flag_field(tree, key, where=where, error=FrameError, default=False)


def _mapping(tree: Mapping[str, Any], key: str, where: str) -> Mapping[str, Any]:
    return mapping_field(tree, key, where=where, error=FrameError)


def _nodes(doc: Mapping[str, Any], length: float) -> dict[str, tuple[float, float]]:
    nodes: dict[str, tuple[float, float]] = {}
    for name, xy in _mapping(doc, 'nodes', 'frame').items():
        if not isinstance(xy, Sequence) or len(xy) != 2:
            msg = f'frame.nodes.{name}: expected [x, y]'
            raise FrameError(msg)
        x = _number(dict(x=xy[0]), 'x', f'frame.nodes.{name}', positive=False)
        y = _number(dict(y=xy[1]), 'y', f'frame.nodes.{name}', positive=False)
        nodes[str(name)] = (x * length, y * length)
    return nodes


def _sections(doc: Mapping[str, Any], u: Mapping[str, float]) -> dict[str, Section]:
    sections = {}
    for name, props in _mapping(doc, 'sections', 'frame').items():
        w = f'frame.sections.{name}'
        if not isinstance(props, Mapping):
            msg = f'{w}: expected a mapping'
            raise FrameError(msg)
        sections[str(name)] = Section(
            name=str(name),
            area=_number(props, 'area', w) * u['area'],
            inertia=_number(props, 'inertia', w) * u['inertia'],
            mass_per_length=_number(props, 'mass_per_length', w) * u['mass_per_length'],
        )
    return sections


def _member(name: str, props: Any, nodes: Mapping[str, Any], sections: Mapping[str, Any]) -> Member:
    w = f'frame.members.{name}'
    if not isinstance(props, Mapping):
        msg = f'{w}: expected a mapping'
        raise FrameError(msg)
    for key in ('start', 'end'):
        if props.get(key) not in nodes:
            msg = f'{w}.{key}: unknown node {props.get(key)!r}'
            raise FrameError(msg)
    if props.get('section') not in sections:
        msg = f'{w}.section: unknown section {props.get("section")!r}'
        raise FrameError(msg)
    releases = props.get('releases', [])
    if not isinstance(releases, list) or set(releases) - {'start', 'end'}:
        msg = f'{w}.releases: expected a list of start and/or end'
        raise FrameError(msg)
    elements = props.get('elements', 1)
    if not isinstance(elements, int) or isinstance(elements, bool) or elements < 1:
        msg = f'{w}.elements: expected a positive integer, got {elements!r}'
        raise FrameError(msg)
    return Member(
        name=name,
        start=str(props['start']),
        end=str(props['end']),
        section=str(props['section']),
        elements=elements,
        release_start='start' in releases,
        release_end='end' in releases,
    )


def _supports(doc: Mapping[str, Any], nodes: Mapping[str, Any]) -> dict[str, tuple[str, ...]]:
    kinds = {'fixed': ('ux', 'uy', 'rz'), 'pinned': ('ux', 'uy')}
    supports: dict[str, tuple[str, ...]] = {}
    for node, kind in _mapping(doc, 'supports', 'frame').items():
        if node not in nodes or kind not in kinds:
            msg = f'frame.supports.{node}: expected a known node and fixed or pinned'
            raise FrameError(msg)
        supports[str(node)] = kinds[kind]
    return supports


def _test_bed(rths: Mapping[str, Any]) -> Specimen:
    bed = _mapping(rths, 'test_bed', 'frame.rths')
    w = 'frame.rths.test_bed'
    damping = {'damping_n_s_per_m': bed.get('damping_n_s_per_m', 0.0)}
    try:
        return Specimen(
            mass_kg=_number(bed, 'mass_kg', w, positive=False),
            stiffness_n_per_m=_number(bed, 'stiffness_n_per_m', w),
            damping_n_s_per_m=_number(damping, 'damping_n_s_per_m', w, positive=False),
        )
    except PlantError as err:
        msg = f'frame.rths.test_bed: {err}'
        raise FrameError(msg) from None


def frame_from_mapping(doc: Mapping[str, Any], *, path: Path | None = None) -> FrameModel:
    """Build a :class:`FrameModel` from a frame file's ``frame:`` mapping.

    Raises:
        FrameError: A missing or invalid field, named ``frame.<field>``.

    """
    units_name = doc.get('units', 'si')
    if units_name not in UNITS:
        msg = f'frame.units: must be one of {", ".join(UNITS)}, got {units_name!r}'
        raise FrameError(msg)
    u = UNITS[units_name]
    modulus = _number(doc, 'elastic_modulus', 'frame') * u['modulus']
    nodes = _nodes(doc, u['length'])
    sections = _sections(doc, u)
    members = [
        _member(str(name), props, nodes, sections)
        for name, props in _mapping(doc, 'members', 'frame').items()
    ]
    supports = _supports(doc, nodes)
    member_names = {m.name for m in members}
    slab = _mapping(doc, 'slab', 'frame')
    if slab.get('member') not in member_names:
        msg = f'frame.slab.member: unknown member {slab.get("member")!r}'
        raise FrameError(msg)
    directions = slab.get('directions', 'horizontal')
    if directions not in ('horizontal', 'both'):
        msg = f'frame.slab.directions: must be horizontal or both, got {directions!r}'
        raise FrameError(msg)
    damping = _mapping(doc, 'damping', 'frame')
    modes = damping.get('modes', [1, 2])
    if not (isinstance(modes, list) and len(modes) == 2 and all(isinstance(m, int) for m in modes)):
        msg = 'frame.damping.modes: expected two mode numbers, e.g. [1, 2]'
        raise FrameError(msg)
    rths = _mapping(doc, 'rths', 'frame')
    if rths.get('experimental_member') not in member_names:
        msg = f'frame.rths.experimental_member: unknown member {rths.get("experimental_member")!r}'
        raise FrameError(msg)
    if rths.get('interface_node') not in nodes:
        msg = f'frame.rths.interface_node: unknown node {rths.get("interface_node")!r}'
        raise FrameError(msg)
    test_bed = _test_bed(rths)
    return FrameModel(
        path=path,
        modulus=modulus,
        nodes=nodes,
        sections=sections,
        members=tuple(members),
        supports=supports,
        slab_member=str(slab['member']),
        slab_directions=str(directions),
        rigid_floor=_flag(slab, 'rigid', 'frame.slab'),
        first_frequency_hz=_number(slab, 'first_frequency_hz', 'frame.slab'),
        damping_ratio=_number(damping, 'ratio', 'frame.damping'),
        damping_modes=(int(modes[0]), int(modes[1])),
        experimental_member=str(rths['experimental_member']),
        interface_node=str(rths['interface_node']),
        test_bed=test_bed,
    )


def load_frame(path: Path) -> FrameModel:
    """Read a frame file (YAML with a top-level ``frame:``).

    Raises:
        FrameError: Missing file, bad YAML, or a bad field (``FILE: frame.field: reason``).

    """
    doc = read_mapping(path, error=FrameError, missing='{path}: no such frame file', shape='frame:')
    body = doc.get('frame')
    if not isinstance(body, Mapping):
        msg = f'{path}: expected a top-level "frame:" mapping'
        raise FrameError(msg)
    try:
        return frame_from_mapping(body, path=path)
    except FrameError as err:
        msg = f'{path}: {err}'
        raise FrameError(msg) from None
