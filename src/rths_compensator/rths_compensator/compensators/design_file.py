"""``file``: a design file written by ``rths design`` (or by hand), checked when it is read."""

from __future__ import annotations

from rths_compensator.design.compensator_design import CompensatorDesign, read_design
from rths_compensator.registry import CompensatorSpec, CompensatorType, DesignContext, type_names
from rths_msgs_py.files import resolve_path
from rths_msgs_py.params import ParameterSpec

DESIGN_FILE = ParameterSpec(
    name='design_file',
    default='',
    description='Design file written by rths design (type file).',
    path=True,
)


def build(spec: CompensatorSpec, context: DesignContext) -> CompensatorDesign:
    """The design in the file, refused unless it is for the loop rate and stable."""
    path = resolve_path(str(spec['design_file']), context.base_dir)
    return read_design(path, rate_hz=context.rate_hz, known_types=type_names())


TYPE = CompensatorType(
    name='file',
    summary='A design file written by rths design.',
    build=build,
    parameters=(DESIGN_FILE,),
    required=('design_file',),
    designable=False,
)
