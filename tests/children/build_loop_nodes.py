"""Build what the loop's node processes build for a run, then print which of the modules named
in argv[2] (JSON) were imported; modules named after it are imported first."""

import importlib
import json
import sys
from pathlib import Path

import rths_substructure.nodes.container
import rths_substructure.nodes.recorder  # noqa: F401
from rths_substructure.experiment.config import load_experiment

for name in sys.argv[3:]:  # something else imported them: the check must see it
    importlib.import_module(name)
experiment = load_experiment(Path(sys.argv[1]))
plan = experiment.plan
getattr(plan, 'reference', None)  # what the substructure node computes before it is ready
print(json.dumps(sorted(m for m in json.loads(sys.argv[2]) if m in sys.modules)))
