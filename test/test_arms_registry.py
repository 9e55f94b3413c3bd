"""Every shipped arm (arms.registry) has its model, its parameter file and its docs section,
and nothing else is shipped: a model file or an arm file that the registry does not list is a
forgotten line."""
from importlib import import_module
from pathlib import Path
import re

import pytest

from anat_control.arms import MODELS_DIR, SHIPPED_ARMS, ArmModel, load_arm, model_path
from anat_control.configuration import arm_file, load_parameter_file

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[1]
ARMS_DOC = (ROOT / 'docs' / 'arms.md').read_text()


@pytest.mark.parametrize('arm', SHIPPED_ARMS, ids=lambda a: a.name)
@pytest.mark.slow
def test_each_shipped_arm_has_its_model(arm):
    if arm.model_file is not None:
        assert (MODELS_DIR / arm.model_file).is_file()
        assert model_path(arm.name) == MODELS_DIR / arm.model_file
    else:
        module, name = arm.closed_form.rsplit('.', 1)
        assert issubclass(getattr(import_module(f'anat_control.arms.{module}'), name), ArmModel)
        assert model_path(arm.name) is None
    assert load_arm(arm.name).n_joints > 0


@pytest.mark.parametrize('arm', SHIPPED_ARMS, ids=lambda a: a.name)
def test_each_shipped_arm_has_its_parameter_file(arm):
    path = ROOT / 'config' / 'arms' / f'{arm.name}.yaml'
    assert path.is_file() and arm_file(arm.name).resolve() == path.resolve()
    nodes = load_parameter_file(path)
    assert nodes['plant']['arm'] == arm.name
    assert len(nodes['anat_controller']['joints']) == load_arm(arm.name).n_joints


@pytest.mark.parametrize('arm', SHIPPED_ARMS, ids=lambda a: a.name)
def test_each_shipped_arm_has_its_docs_section(arm):
    assert re.search(rf'^#+ {re.escape(arm.title)}$', ARMS_DOC, re.MULTILINE), \
        f'docs/arms.md has no section "{arm.title}"'
    assert f'`{arm.name}`' in ARMS_DOC


def test_nothing_is_shipped_outside_the_registry():
    files = {arm.model_file for arm in SHIPPED_ARMS if arm.model_file}
    assert {p.name for p in MODELS_DIR.iterdir() if p.suffix in ('.xml', '.urdf')} == files
    names = {arm.name for arm in SHIPPED_ARMS}
    assert {p.stem for p in (ROOT / 'config' / 'arms').glob('*.yaml')} == names
