"""The docs stay true to the code: the generated parameter page, the module paths they name."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

from rths_msgs_py.params import ParameterSpec
from rths_substructure.experiment.config import node_parameters
from rths_substructure.experiment.parameters_doc import parameters_markdown

from helpers import ROOT, run_rths

PAGE = ROOT / 'docs' / 'parameters.md'
MODULE_PATH = re.compile(r'\brths_(?:msgs_py|compensator|actuator_sim|substructure)(?:\.\w+)+')


def test_parameters_page_is_up_to_date():
    assert PAGE.read_text(encoding='utf-8') == parameters_markdown(), (
        'docs/parameters.md is out of date: run `rths docs parameters --out docs/parameters.md`'
    )


def test_every_declared_parameter_is_on_the_page():
    text = parameters_markdown()
    for node, specs in node_parameters().items():
        assert f'## `{node}`' in text
        for spec in specs:
            assert f'| `{spec.name}` |' in text, (node, spec.name)


def test_the_page_reads_the_specs_it_is_given():
    spec = ParameterSpec(name='x.y', default=0.5, description='a |b|', min_value=0.0)
    text = parameters_markdown({'compensator': (spec,), 'recorder': ()})
    assert '| `x.y` | double | `0.5` | >= 0 | no | a \\|b\\| |' in text


def test_rths_docs_parameters_prints_the_page(tmp_path):
    out = tmp_path / 'parameters.md'
    proc = run_rths('docs', 'parameters', '--out', out)
    assert proc.returncode == 0, proc.stderr
    assert out.read_text(encoding='utf-8') == parameters_markdown()


def _defined(module: str, names: list[str]) -> bool:
    """Whether ``names[0]`` is defined at the top of ``module``'s source (nothing imported)."""
    spec = importlib.util.find_spec(module)
    if spec is None or spec.origin is None:
        return False
    if not names:
        return True
    source = Path(spec.origin).read_text(encoding='utf-8')
    return re.search(rf'^(?:class |def )?{names[0]}\b', source, re.MULTILINE) is not None


def test_module_paths_in_the_docs_exist():
    files = [ROOT / 'README.md', *sorted((ROOT / 'docs').glob('*.md'))]
    missing = []
    for path in files:
        for dotted in sorted(set(MODULE_PATH.findall(path.read_text(encoding='utf-8')))):
            parts = dotted.split('.')
            for i in range(len(parts), 0, -1):
                module = '.'.join(parts[:i])
                try:
                    found = importlib.util.find_spec(module) is not None
                except ModuleNotFoundError:
                    found = False
                if found:
                    if not _defined(module, parts[i:]):
                        missing.append(f'{path.name}: {dotted}')
                    break
            else:
                missing.append(f'{path.name}: {dotted}')
    assert not missing, missing


def test_the_module_map_lists_every_module():
    """docs/architecture.md names every module under src/ (a new module gets its line)."""
    text = (ROOT / 'docs' / 'architecture.md').read_text(encoding='utf-8')
    missing = []
    for path in sorted((ROOT / 'src').glob('*/*/**/*.py')):
        parts = path.relative_to(ROOT / 'src').with_suffix('').parts[1:]
        if parts[-1] == '__init__' or 'egg-info' in str(path):
            continue
        if f'`{".".join(parts)}`' not in text:
            missing.append('.'.join(parts))
    assert not missing, f'add to docs/architecture.md: {missing}'
