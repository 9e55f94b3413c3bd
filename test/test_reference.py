"""References: each derivative agrees with finite differences of the one below it."""
import numpy as np
import pytest

from anat_control.reference import QuinticMove, Sinusoid, make_reference

pytestmark = pytest.mark.unit

REFERENCES = [Sinusoid(), Sinusoid(amplitude=(0.2, -0.1), omega=3.0, offset=(0.1, 0.0)),
              QuinticMove(start=(0.0, 0.5, -0.2), goal=(1.0, -0.5, 0.3), duration=2.0,
                          t_start=0.5)]


@pytest.mark.parametrize('reference', REFERENCES)
def test_derivatives_match_finite_differences(reference):
    h = 1e-6
    for t in np.linspace(0.05, 3.0, 37):
        below, above = reference.evaluate(t - h), reference.evaluate(t + h)
        value = reference.evaluate(t)
        for order in range(3):
            fd = (above[order] - below[order]) / (2 * h)
            np.testing.assert_allclose(value[order + 1], fd, atol=2e-6 * (1 + abs(fd).max()))


def test_quintic_is_rest_to_rest():
    move = QuinticMove(start=(0.0, 0.0, 0.0), goal=(1.0, 2.0, -1.0), duration=2.0, t_start=1.0)
    for t in (0.0, 1.0, 3.0, 10.0):
        q, dq, ddq, _ = move.evaluate(t)
        np.testing.assert_allclose(dq, 0.0, atol=1e-12)
        np.testing.assert_allclose(ddq, 0.0, atol=1e-12)
    np.testing.assert_allclose(move.evaluate(3.0)[0], [1.0, 2.0, -1.0])
    np.testing.assert_allclose(move.evaluate(2.0)[0], [0.5, 1.0, -0.5])


def test_default_is_the_notes_sinusoid():
    q, dq, _, _ = Sinusoid().evaluate(0.7)
    np.testing.assert_allclose(q, np.array([0.5, 0.4, 0.3]) * np.sin(0.7))
    np.testing.assert_allclose(dq, np.array([0.5, 0.4, 0.3]) * np.cos(0.7))


@pytest.mark.parametrize('kind,settings,name', [
    ('sinusoid', {'omega': -1.0}, 'omega'), ('quintic', {'duration': 0.0}, 'duration'),
    ('quintic', {'start': [0, 0], 'goal': [1, 1, 1]}, 'goal'), ('spline', {}, 'reference')])
def test_bad_reference_settings_are_refused_by_name(kind, settings, name):
    with pytest.raises(ValueError, match=name):
        make_reference(kind, **settings)
