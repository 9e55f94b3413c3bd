"""conftest.py's test kinds: a test of no kind, or of two, fails the collection, naming it."""
from pathlib import Path
import shutil
import subprocess
import sys

import pytest

pytestmark = [pytest.mark.unit, pytest.mark.slow]

HERE = Path(__file__).resolve().parent


def collect(tmp_path, body: str) -> subprocess.CompletedProcess:
    shutil.copy(HERE / 'conftest.py', tmp_path / 'conftest.py')
    (tmp_path / 'test_sample.py').write_text('import pytest\n\n' + body)
    return subprocess.run([sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider',
                           '--collect-only', str(tmp_path)], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)


def test_a_test_of_one_kind_is_collected(tmp_path):
    run = collect(tmp_path, '@pytest.mark.unit\ndef test_marked():\n    pass\n')
    assert run.returncode == 0, run.stdout + run.stderr


@pytest.mark.parametrize('marks, found', [('', 'no kind'), ('@pytest.mark.unit\n@pytest.mark.dds\n',
                                                             "['dds', 'unit']")])
def test_a_test_of_no_kind_or_two_fails_the_collection_naming_it(tmp_path, marks, found):
    run = collect(tmp_path, f'{marks}def test_wrong():\n    pass\n')
    assert run.returncode == pytest.ExitCode.USAGE_ERROR, run.stdout + run.stderr
    assert f'test_sample.py::test_wrong: {found}' in run.stdout + run.stderr, run.stderr
