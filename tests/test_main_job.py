"""The main job's progress bar counts the characterisation tests its campaign file plans."""

from __future__ import annotations

import yaml

from rths_substructure.studies.main_job import IDENTIFY_CONFIG, progress_total

from helpers import CONFIG


def test_the_main_jobs_progress_counts_the_campaigns_tests(tmp_path):
    # config/identify_model2.yaml: 2 bandwidths x 5 peaks to estimate from, 72 to validate on
    assert progress_total(CONFIG) == 2 * 5 + 72
    doc = yaml.safe_load((CONFIG / IDENTIFY_CONFIG).read_text())
    doc['rths']['ros__parameters']['identification']['validation_sets'] = 8
    doc['rths']['ros__parameters']['identification']['peaks_m'] = [0.001, 0.002, 0.003]
    (tmp_path / IDENTIFY_CONFIG).write_text(yaml.safe_dump(doc))
    assert progress_total(tmp_path) == 2 * 3 + 8
