"""anat_control.json_values: infinity and NaN through JSON, both ways, and numpy to plain."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from anat_control.json_values import finite_or_none, inf_from_none, to_json

pytestmark = pytest.mark.unit


def test_non_finite_floats_are_written_as_null_and_read_back_as_inf():
    written = to_json({'limits': [math.inf, 2.0, -math.inf], 'rms': np.float64(math.nan),
                       'rows': np.array([[1.0, np.inf], [np.nan, 3.0]])})
    text = json.dumps(written, allow_nan=False)  # valid JSON: no Infinity, no NaN
    read = json.loads(text)
    assert read == {'limits': [None, 2.0, None], 'rms': None, 'rows': [[1.0, None], [None, 3.0]]}
    assert inf_from_none(read['limits']) == [math.inf, 2.0, math.inf]
    assert inf_from_none(read['rows']) == [[1.0, math.inf], [math.inf, 3.0]]
    assert inf_from_none(None) == math.inf and inf_from_none(0.5) == 0.5


def test_numpy_values_tuples_keys_and_paths_become_plain_json_types():
    written = to_json({1: (np.int64(3), np.bool_(True), np.float32(0.5)), 'p': Path('a/b')})
    assert written == {'1': [3, True, 0.5], 'p': 'a/b'}
    assert [type(v) for v in written['1']] == [int, bool, float]
    assert finite_or_none(np.float32(2.0)) == 2.0 and finite_or_none(-math.inf) is None
