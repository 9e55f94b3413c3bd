"""MujocoArm against an independent closed form: a 2-link planar arm written as URDF and MJCF.

The arm turns about two parallel horizontal axes (y), so it is the textbook double pendulum
whose M, C q̇ and G are derived by hand below; positive angles turn the links downwards (a
right-handed turn about +y takes +x towards −z).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from anat_control.arms.base import ArmPerturbation
from anat_control.arms.disturbance import disturbance
from anat_control.arms.mujoco_arm import MujocoArm

pytestmark = pytest.mark.unit

MODELS = Path(__file__).resolve().parent.parent / 'anat_control' / 'arms' / 'models'
G = 9.81

# Link i: mass, centre of mass at lc along the link, inertia about the y axis at the centre.
# Link 1 is l1 long; the tool point sits ``tool`` along link 2.
TWO_LINK = {'m1': 2.0, 'lc1': 0.25, 'i1': 0.05, 'l1': 0.5,
            'm2': 1.0, 'lc2': 0.2, 'i2': 0.02, 'tool': 0.4}
EFFORT = (50.0, 20.0)
LOWER, UPPER = (-3.0, -2.0), (3.0, 2.0)
VELOCITY = (2.5, 3.0)
DAMPING = (0.1, 0.05)


def two_link_urdf(damping=DAMPING, friction=(0.0, 0.0), limited: bool = True,
                  extra: str = '') -> str:
    """The 2-link arm as URDF: inertials only, effort/position/velocity limits, damping,
    and a massless ``tool`` link on a fixed joint."""
    p = TWO_LINK
    kind = 'revolute' if limited else 'continuous'

    def joint(name, parent, child, x, j):
        return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
                f'<child link="{child}"/><origin xyz="{x} 0 0"/><axis xyz="0 1 0"/>'
                f'<limit lower="{LOWER[j]}" upper="{UPPER[j]}" effort="{EFFORT[j]}" '
                f'velocity="{VELOCITY[j]}"/>'
                f'<dynamics damping="{damping[j]}" friction="{friction[j]}"/></joint>')

    def link(name, m, lc, i):
        return (f'<link name="{name}"><inertial><origin xyz="{lc} 0 0"/><mass value="{m}"/>'
                f'<inertia ixx="0.001" ixy="0" ixz="0" iyy="{i}" iyz="0" izz="{i}"/>'
                f'</inertial></link>')

    return (f'<?xml version="1.0"?><robot name="two_link"><link name="base"/>'
            f'{link("link1", p["m1"], p["lc1"], p["i1"])}'
            f'{link("link2", p["m2"], p["lc2"], p["i2"])}<link name="tool"/>'
            f'{joint("shoulder", "base", "link1", 0.0, 0)}'
            f'{joint("elbow", "link1", "link2", p["l1"], 1)}'
            f'<joint name="tool_mount" type="fixed"><parent link="link2"/><child link="tool"/>'
            f'<origin xyz="{p["tool"]} 0 0"/></joint>{extra}</robot>')


def two_link_mjcf(damping=DAMPING, effort2: str = '-20 20') -> str:
    """The same arm as MJCF, velocity limits in a custom numeric, the tool point a site."""
    p = TWO_LINK
    return f"""<mujoco model="two_link_mjcf">
  <compiler angle="radian"/>
  <custom><numeric name="velocity_limits" data="{VELOCITY[0]} {VELOCITY[1]}"/></custom>
  <worldbody>
    <body name="link1">
      <joint name="shoulder" type="hinge" axis="0 1 0" range="{LOWER[0]} {UPPER[0]}"
             actuatorfrcrange="-{EFFORT[0]} {EFFORT[0]}" damping="{damping[0]}"/>
      <inertial pos="{p['lc1']} 0 0" mass="{p['m1']}"
                fullinertia="0.001 {p['i1']} {p['i1']} 0 0 0"/>
      <body name="link2" pos="{p['l1']} 0 0">
        <joint name="elbow" type="hinge" axis="0 1 0" range="{LOWER[1]} {UPPER[1]}"
               actuatorfrcrange="{effort2}" damping="{damping[1]}"/>
        <inertial pos="{p['lc2']} 0 0" mass="{p['m2']}"
                  fullinertia="0.001 {p['i2']} {p['i2']} 0 0 0"/>
        <site name="tool" pos="{p['tool']} 0 0"/>
      </body>
    </body>
  </worldbody>
</mujoco>"""


# --- the closed form ------------------------------------------------------------------------

def _links(payload: float = 0.0):
    """Per link: mass, first moment and inertia about its joint (payload lumped into link 2)."""
    p = TWO_LINK
    h1, j1 = p['m1'] * p['lc1'], p['i1'] + p['m1'] * p['lc1'] ** 2
    m2 = p['m2'] + payload
    h2 = p['m2'] * p['lc2'] + payload * p['tool']
    j2 = p['i2'] + p['m2'] * p['lc2'] ** 2 + payload * p['tool'] ** 2
    return h1, j1, m2, h2, j2


def closed_mass_matrix(q, payload: float = 0.0) -> np.ndarray:
    h1, j1, m2, h2, j2 = _links(payload)
    l1, c2 = TWO_LINK['l1'], math.cos(q[1])
    m12 = j2 + l1 * h2 * c2
    return np.array([[j1 + j2 + m2 * l1 ** 2 + 2 * l1 * h2 * c2, m12], [m12, j2]])


def closed_gravity(q, payload: float = 0.0) -> np.ndarray:
    h1, _, m2, h2, _ = _links(payload)
    l1 = TWO_LINK['l1']
    c1, c12 = math.cos(q[0]), math.cos(q[0] + q[1])
    return np.array([-G * ((h1 + m2 * l1) * c1 + h2 * c12), -G * h2 * c12])


def closed_coriolis(q, dq, payload: float = 0.0) -> np.ndarray:
    """C(q, q̇) q̇ of the double pendulum."""
    _, _, _, h2, _ = _links(payload)
    k = TWO_LINK['l1'] * h2 * math.sin(q[1])
    return np.array([-k * (2 * dq[0] * dq[1] + dq[1] ** 2), k * dq[0] ** 2])


def closed_energy(q, dq) -> float:
    h1, _, m2, h2, _ = _links()
    l1 = TWO_LINK['l1']
    potential = -G * ((h1 + m2 * l1) * math.sin(q[0]) + h2 * math.sin(q[0] + q[1]))
    return 0.5 * dq @ closed_mass_matrix(q) @ dq + potential


def closed_rk4(q, dq, forces, dt, damping=DAMPING):
    """Classic RK4 of eq. (1) in closed form, one step of ``dt`` per row of ``forces``."""
    damping = np.asarray(damping, dtype=float)

    def f(x, u):
        q, dq = x[:2], x[2:]
        rhs = u - closed_coriolis(q, dq) - closed_gravity(q) - damping * dq
        return np.concatenate([dq, np.linalg.solve(closed_mass_matrix(q), rhs)])

    x = np.concatenate([q, dq]).astype(float)
    for u in forces:
        k1 = f(x, u)
        k2 = f(x + 0.5 * dt * k1, u)
        k3 = f(x + 0.5 * dt * k2, u)
        k4 = f(x + dt * k3, u)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x[:2], x[2:]


# --- fixtures -------------------------------------------------------------------------------

@pytest.fixture
def urdf(tmp_path) -> Path:
    path = tmp_path / 'two_link.urdf'
    path.write_text(two_link_urdf())
    return path


def _write(tmp_path, name, text) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _run(arm, q0, taus, period=0.01, scale=0.0):
    arm.reset(q0, np.zeros(arm.n_joints))
    states = []
    for k, tau in enumerate(taus):
        arm.advance(tau, k * period, period, scale)
        states.append(np.concatenate([arm.q, arm.dq]))
    return np.array(states)


# --- loading --------------------------------------------------------------------------------

def test_urdf_loads_names_and_limits(urdf):
    arm = MujocoArm(urdf)
    assert arm.name == 'two_link'
    assert arm.joint_names == ('shoulder', 'elbow')
    assert arm.n_joints == 2
    np.testing.assert_array_equal(arm.position_limits, np.column_stack([LOWER, UPPER]))
    np.testing.assert_array_equal(arm.effort_limits, EFFORT)
    np.testing.assert_array_equal(arm.velocity_limits, VELOCITY)
    info = arm.describe()
    assert info['format'] == 'urdf' and info['source'] == str(urdf)
    assert info['damping'] == list(DAMPING)
    assert info['armature'] == [0.0, 0.0]
    assert info['total_mass_kg'] == pytest.approx(TWO_LINK['m1'] + TWO_LINK['m2'])
    assert info['body_masses_kg']['link1'] == TWO_LINK['m1']
    assert info['integrator'] == 'implicitfast' and info['max_step_s'] == 1e-3
    assert info['gravity_m_s2'] == [0.0, 0.0, -G]
    assert "'tool'" in info['payload_at'] and "'link2'" in info['payload_at']


def test_unlimited_joints_and_missing_velocity_are_inf(tmp_path):
    text = two_link_urdf(limited=False).replace('velocity="3.0"', '')
    arm = MujocoArm(_write(tmp_path, 'c.urdf', text))
    np.testing.assert_array_equal(arm.position_limits, [[-np.inf, np.inf]] * 2)
    np.testing.assert_array_equal(arm.velocity_limits, [VELOCITY[0], np.inf])
    np.testing.assert_array_equal(arm.effort_limits, EFFORT)


def test_mjcf_variant_matches_urdf(tmp_path, urdf):
    a, b = MujocoArm(urdf), MujocoArm(_write(tmp_path, 'two_link.xml', two_link_mjcf()))
    assert b.format == 'mjcf' and b.joint_names == a.joint_names
    for name in ('position_limits', 'velocity_limits', 'effort_limits'):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name), err_msg=name)
    for q in ([0.3, 0.5], [-1.0, 1.7]):
        np.testing.assert_allclose(b.mass_matrix(q), a.mass_matrix(q), rtol=1e-12)
        np.testing.assert_allclose(b.gravity(q), a.gravity(q), rtol=1e-12)
    taus = [[5.0, -2.0]] * 50
    np.testing.assert_allclose(_run(b, [0.3, 0.5], taus), _run(a, [0.3, 0.5], taus),
                               rtol=0, atol=1e-12)
    payload = ArmPerturbation(payload_mass=0.7)
    np.testing.assert_allclose(MujocoArm.from_string(two_link_mjcf(), payload).mass_matrix([0, 1]),
                               MujocoArm(urdf, payload).mass_matrix([0, 1]), rtol=1e-12)


def test_from_string_is_the_file(urdf):
    a, b = MujocoArm(urdf), MujocoArm.from_string(urdf.read_text(), name='two_link')
    taus = [[3.0, 1.0]] * 20
    np.testing.assert_array_equal(_run(a, [0.2, 0.1], taus), _run(b, [0.2, 0.1], taus))
    assert b.source == '<string two_link>'


def test_asymmetric_effort_range_takes_the_smaller_magnitude(tmp_path):
    arm = MujocoArm(_write(tmp_path, 'a.xml', two_link_mjcf(effort2='-8 20')))
    assert arm.effort_limits.tolist() == [EFFORT[0], 8.0]
    assert any('asymmetric' in note and 'elbow' in note for note in arm.describe()['notes'])


# --- dynamics against the closed form -------------------------------------------------------

@pytest.mark.parametrize('q', [(0.0, 0.0), (0.3, 0.5), (-1.2, 1.9), (2.5, -1.4)])
def test_mass_matrix_and_gravity_match_closed_form(urdf, q):
    arm = MujocoArm(urdf)
    np.testing.assert_allclose(arm.mass_matrix(q), closed_mass_matrix(q), rtol=1e-12,
                               atol=1e-14)
    np.testing.assert_allclose(arm.gravity(q), closed_gravity(q), rtol=1e-12, atol=1e-12)
    dq = np.array([0.7, -1.3])
    np.testing.assert_allclose(arm.bias(q, dq), closed_coriolis(q, dq) + closed_gravity(q),
                               rtol=1e-12, atol=1e-12)


def test_mass_matrix_leaves_the_state_alone(urdf):
    a, b = MujocoArm(urdf), MujocoArm(urdf)
    for arm in (a, b):
        arm.reset([0.3, 0.5], [0.1, 0.0])
    for k in range(20):
        a.mass_matrix([1.0, -1.0])
        a.gravity([2.0, 0.5])
        for arm in (a, b):
            arm.advance([1.0, 0.5], 0.01 * k, 0.01)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.dq, b.dq)


@pytest.mark.parametrize('integrator, energy_tol, state_tol', [
    ('rk4', 1e-6, 1e-7),            # 4th order: as the closed-form RK4 at the same step
    ('implicitfast', 2e-2, 1e-2),   # the default, 1st order: ~1 % energy error in 1 s
])
@pytest.mark.slow
def test_free_fall_conserves_energy_and_matches_closed_form_ode(tmp_path, integrator,
                                                                energy_tol, state_tol):
    arm = MujocoArm(_write(tmp_path, 'free.urdf', two_link_urdf(damping=(0, 0), limited=False)),
                    integrator=integrator)
    q0 = np.array([0.3, 0.5])
    arm.reset(q0, [0.0, 0.0])
    energy0 = closed_energy(q0, np.zeros(2))
    drift = 0.0
    for k in range(100):  # 1 s at 100 Hz, zero torque
        arm.advance([0.0, 0.0], 0.01 * k, 0.01)
        drift = max(drift, abs(closed_energy(arm.q, arm.dq) - energy0))
    assert np.max(np.abs(arm.q - q0)) > 1.0  # it did fall
    assert drift < energy_tol * abs(energy0)
    q, dq = closed_rk4(q0, np.zeros(2), np.zeros((1000, 2)), 1e-3, damping=(0, 0))
    np.testing.assert_allclose(arm.q, q, atol=state_tol)
    np.testing.assert_allclose(arm.dq, dq, atol=10 * state_tol)


@pytest.mark.slow
def test_damping_from_the_file_and_the_disturbance_per_step(urdf):
    """With the file's damping and eq. (31) held over each 1 ms step from its start."""
    arm = MujocoArm(urdf, integrator='rk4')
    q0, tau, scale = np.array([0.3, 0.5]), np.array([4.0, -1.0]), 3.0
    arm.reset(q0, [0.0, 0.0])
    for k in range(30):
        arm.advance(tau, 0.01 * k, 0.01, scale)
    forces = [tau + disturbance(i * 1e-3, scale, 2) for i in range(300)]
    q, dq = closed_rk4(q0, np.zeros(2), forces, 1e-3, damping=DAMPING)
    np.testing.assert_allclose(arm.q, q, atol=1e-9)
    np.testing.assert_allclose(arm.dq, dq, atol=1e-8)
    # and the disturbance did matter
    plain = MujocoArm(urdf, integrator='rk4')
    plain.reset(q0, [0.0, 0.0])
    for k in range(30):
        plain.advance(tau, 0.01 * k, 0.01)
    assert np.max(np.abs(plain.q - arm.q)) > 1e-3


def test_period_is_split_into_equal_steps_up_to_max_step(urdf):
    """A 10 ms period at max_step 3 ms is four steps of 2.5 ms."""
    arm = MujocoArm(urdf, max_step=3e-3)
    arm.reset([0.3, 0.5], [0, 0])
    arm.advance([1.0, 0.0], 0.0, 0.01)
    assert arm.model.opt.timestep == 0.0025
    assert arm.describe()['max_step_s'] == 3e-3


def test_torque_beyond_the_limits_is_clamped(urdf):
    a, b = MujocoArm(urdf), MujocoArm(urdf)
    np.testing.assert_array_equal(a.clamp([1000.0, -1000.0]), [EFFORT[0], -EFFORT[1]])
    sa = _run(a, [0.3, 0.5], [[1000.0, -1000.0]] * 10)
    sb = _run(b, [0.3, 0.5], [[EFFORT[0], -EFFORT[1]]] * 10)
    np.testing.assert_array_equal(sa, sb)
    sc = _run(b, [0.3, 0.5], [[EFFORT[0] - 1.0, -EFFORT[1]]] * 10)
    assert not np.array_equal(sa, sc)


def test_payload_increases_mass_matrix_and_gravity_as_closed_form(urdf):
    payload = 0.8
    arm = MujocoArm(urdf, ArmPerturbation(payload_mass=payload))
    for q in ((0.3, 0.5), (-1.0, 2.0)):
        np.testing.assert_allclose(arm.mass_matrix(q), closed_mass_matrix(q, payload),
                                   rtol=1e-12)
        np.testing.assert_allclose(arm.gravity(q), closed_gravity(q, payload), rtol=1e-12)
        assert np.all(np.linalg.eigvalsh(arm.mass_matrix(q) - closed_mass_matrix(q)) > 0)
    info = arm.describe()
    assert info['total_mass_kg'] == pytest.approx(TWO_LINK['m1'] + TWO_LINK['m2'] + payload)
    assert info['body_masses_kg']['link2'] == pytest.approx(TWO_LINK['m2'] + payload)


def test_payload_without_a_tool_point_goes_to_the_last_body_origin(tmp_path):
    text = two_link_urdf().replace('<link name="tool"/>', '').split('<joint name="tool_mount"')[0]
    arm = MujocoArm(_write(tmp_path, 'notool.urdf', text + '</robot>'),
                    ArmPerturbation(payload_mass=1.5))
    # a point mass at the elbow axis: M22 and G2 unchanged, link 1 carries it at l1
    q = (0.4, 0.9)
    nominal = closed_mass_matrix(q)
    mass = arm.mass_matrix(q)
    assert mass[1, 1] == pytest.approx(nominal[1, 1], rel=1e-12)
    assert mass[0, 0] == pytest.approx(nominal[0, 0] + 1.5 * TWO_LINK['l1'] ** 2, rel=1e-12)
    assert 'origin of the last body' in arm.describe()['payload_at']


def test_friction_options_act(urdf):
    viscous = ArmPerturbation(viscous_friction=[0.4, 0.3])
    arm = MujocoArm(urdf, viscous, integrator='rk4')
    np.testing.assert_allclose(arm.describe()['damping'], np.add(DAMPING, [0.4, 0.3]))
    assert arm.describe()['damping_nominal'] == list(DAMPING)
    q0, tau = np.array([0.3, 0.5]), np.array([2.0, 1.0])
    arm.reset(q0, [0, 0])
    for k in range(20):
        arm.advance(tau, 0.01 * k, 0.01)
    q, _ = closed_rk4(q0, np.zeros(2), [tau] * 200, 1e-3, damping=np.add(DAMPING, [0.4, 0.3]))
    np.testing.assert_allclose(arm.q, q, atol=1e-9)

    # Coulomb friction (MuJoCo's friction loss): at the hanging pose, gravity has no moment;
    # a torque below the friction level barely moves the arm, without friction it swings.
    hanging, push = [math.pi / 2, 0.0], [1.0, 0.5]
    stuck = MujocoArm(urdf, ArmPerturbation(coulomb_friction=5.0))
    assert stuck.describe()['frictionloss'] == [5.0, 5.0]
    free = MujocoArm(urdf)
    moved = {}
    for label, a in (('stuck', stuck), ('free', free)):
        a.reset(hanging, [0, 0])
        for k in range(50):
            a.advance(push, 0.01 * k, 0.01)
        moved[label] = float(np.max(np.abs(a.q - hanging)))
    assert moved['free'] > 0.05
    # MuJoCo's friction loss is a soft constraint: it lets a held torque creep a little
    assert moved['stuck'] < 0.1 * moved['free']


def test_file_friction_is_frictionloss(tmp_path):
    arm = MujocoArm(_write(tmp_path, 'f.urdf', two_link_urdf(friction=(0.2, 0.0))),
                    ArmPerturbation(coulomb_friction=[0.1, 0.3]))
    np.testing.assert_allclose(arm.describe()['frictionloss'], [0.3, 0.3])


def test_determinism_bit_identical(urdf):
    perturbation = ArmPerturbation(payload_mass=0.3, viscous_friction=0.1,
                                   coulomb_friction=0.05)
    rng = np.random.default_rng(5)
    taus = rng.uniform(-30, 30, size=(60, 2))
    a, b = MujocoArm(urdf, perturbation), MujocoArm(urdf, perturbation)
    for scale in (0.0, 1.0):
        first = _run(a, [0.3, 0.5], taus, scale=scale)
        np.testing.assert_array_equal(first, _run(b, [0.3, 0.5], taus, scale=scale))
        np.testing.assert_array_equal(first, _run(a, [0.3, 0.5], taus, scale=scale))  # reset


@pytest.mark.parametrize('integrator', ['rk4', 'implicitfast', 'implicit', 'euler'])
@pytest.mark.slow
def test_integrators_agree_roughly(urdf, integrator):
    taus = [[6.0, -1.0]] * 30
    reference = _run(MujocoArm(urdf, max_step=1e-4, integrator='rk4'), [0.3, 0.5], taus)
    states = _run(MujocoArm(urdf, integrator=integrator), [0.3, 0.5], taus)
    assert MujocoArm(urdf, integrator=integrator).describe()['integrator'] == integrator
    np.testing.assert_allclose(states[:, :2], reference[:, :2], atol=2e-2)


def test_actuators_of_the_file_are_disabled(tmp_path):
    text = two_link_mjcf().replace(
        '</worldbody>', '</worldbody><actuator><position joint="shoulder" kp="500"/>'
                        '<position joint="elbow" kp="500"/></actuator>')
    a = MujocoArm(_write(tmp_path, 'act.xml', text))
    b = MujocoArm(_write(tmp_path, 'noact.xml', two_link_mjcf()))
    taus = [[1.0, 0.5]] * 20
    np.testing.assert_array_equal(_run(a, [0.3, 0.5], taus), _run(b, [0.3, 0.5], taus))
    assert any('actuator' in note for note in a.describe()['notes'])


# --- bad input ------------------------------------------------------------------------------

def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match='nothere.urdf'):
        MujocoArm(tmp_path / 'nothere.urdf')


def test_not_xml(tmp_path):
    with pytest.raises(ValueError, match=r'junk\.urdf is not an XML file'):
        MujocoArm(_write(tmp_path, 'junk.urdf', 'joint: [1, 2'))


def test_other_xml(tmp_path):
    with pytest.raises(ValueError, match=r'<sdf> is neither URDF'):
        MujocoArm(_write(tmp_path, 'x.sdf', '<sdf version="1.6"/>'))


def test_free_joint_is_refused(tmp_path):
    floating = ('<body name="box" pos="1 0 0"><freejoint name="float"/>'
                '<inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/></body>')
    text = two_link_mjcf().replace('</worldbody>', floating + '</worldbody>')
    with pytest.raises(ValueError, match=r'free\.xml has free or ball joints: float \(free\)'):
        MujocoArm(_write(tmp_path, 'free.xml', text))
    urdf = two_link_urdf().replace('name="shoulder" type="revolute"',
                                   'name="shoulder" type="floating"')
    # (the URDF's base link stays a body, so MuJoCo itself refuses the free joint below it)
    with pytest.raises(ValueError, match=r'floating\.urdf.*free joint'):
        MujocoArm(_write(tmp_path, 'floating.urdf', urdf))


def test_ball_joint_is_refused(tmp_path):
    text = two_link_mjcf().replace('name="elbow" type="hinge"', 'name="elbow" type="ball"')
    text = text.replace(f'range="{LOWER[1]} {UPPER[1]}"', '')
    with pytest.raises(ValueError, match=r'elbow \(ball\)'):
        MujocoArm(_write(tmp_path, 'ball.xml', text))


def test_no_joints_is_refused(tmp_path):
    text = ('<mujoco><worldbody><body name="b"><inertial pos="0 0 0" mass="1" '
            'diaginertia="1 1 1"/></body></worldbody></mujoco>')
    with pytest.raises(ValueError, match=r'rigid\.xml has no joints'):
        MujocoArm(_write(tmp_path, 'rigid.xml', text))


def test_unnamed_joint_is_refused(tmp_path):
    text = two_link_mjcf().replace('name="elbow" ', '')
    with pytest.raises(ValueError, match=r'#1 have no name'):
        MujocoArm(_write(tmp_path, 'unnamed.xml', text))


def test_mujoco_error_names_file_and_cause(tmp_path):
    text = two_link_urdf(extra='').replace(
        '<link name="tool"/>', '<link name="tool"><collision><geometry>'
        '<mesh filename="package://arm/meshes/tool.stl"/></geometry></collision></link>')
    with pytest.raises(ValueError, match=r'MuJoCo could not load arm model .*mesh\.urdf: '
                                         r'.*tool\.stl.*package://'):
        MujocoArm(_write(tmp_path, 'mesh.urdf', text))


def test_bad_velocity_limits_numeric(tmp_path):
    text = two_link_mjcf().replace(f'data="{VELOCITY[0]} {VELOCITY[1]}"', 'data="1 2 3"')
    with pytest.raises(ValueError, match="'velocity_limits' must hold one value > 0 or 2"):
        MujocoArm(_write(tmp_path, 'v.xml', text))


def test_bad_arguments(urdf):
    with pytest.raises(ValueError, match="unknown integrator 'rk5'"):
        MujocoArm(urdf, integrator='rk5')
    with pytest.raises(ValueError, match='max_step'):
        MujocoArm(urdf, max_step=0.0)
    arm = MujocoArm(urdf)
    with pytest.raises(ValueError, match=r'tau must be 2 finite numbers \(joints shoulder, elbow'):
        arm.advance([1.0, 2.0, 3.0], 0.0, 0.01)
    with pytest.raises(ValueError, match='tau must be'):
        arm.advance([1.0, math.nan], 0.0, 0.01)
    with pytest.raises(ValueError, match='duration'):
        arm.advance([1.0, 2.0], 0.0, -0.01)
    with pytest.raises(ValueError, match='q must be'):
        arm.reset([0.0], [0.0, 0.0])
    with pytest.raises(ValueError, match='viscous_friction'):
        MujocoArm(urdf, ArmPerturbation(viscous_friction=[1, 2, 3]))


# --- the shipped arms -----------------------------------------------------------------------

@pytest.mark.parametrize('model, joints', [('ur5e.xml', 6), ('panda.xml', 7)])
@pytest.mark.slow
def test_shipped_arm_holds_still_with_gravity_compensation(model, joints):
    path = MODELS / model
    if not path.is_file():
        pytest.skip(f'{model} is not shipped yet')
    arm = MujocoArm(path)
    assert arm.n_joints == joints
    assert len(set(arm.joint_names)) == joints
    assert np.all(np.isfinite(arm.effort_limits)) and np.all(arm.effort_limits > 0)
    lower, upper = arm.position_limits.T
    q0 = np.where(np.isfinite(lower) & np.isfinite(upper), 0.5 * (lower + upper), 0.0) + 0.2
    mass = arm.mass_matrix(q0)
    np.testing.assert_allclose(mass, mass.T, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(mass) > 0)
    arm.reset(q0, np.zeros(joints))
    for k in range(100):  # 1 s at 100 Hz, the torque that holds the arm at its sampled pose
        arm.advance(arm.clamp(arm.gravity(arm.q)), 0.01 * k, 0.01)
        assert np.all(np.isfinite(arm.q)) and np.all(np.isfinite(arm.dq))
    assert np.max(np.abs(arm.q - q0)) < 0.05
    falling = MujocoArm(path)
    falling.reset(q0, np.zeros(joints))
    for k in range(100):
        falling.advance(np.zeros(joints), 0.01 * k, 0.01)
    assert np.all(np.isfinite(falling.q))
    assert np.max(np.abs(falling.q - q0)) > np.max(np.abs(arm.q - q0))


SKEW_ARM = """<mujoco model="skew">
  <compiler angle="radian"/>
  <worldbody>
    <body name="a">
      <joint name="j1" axis="0 0 1"/>
      <inertial pos="0.02 0.01 0.1" mass="2" fullinertia="0.03 0.025 0.02 0.002 -0.001 0.003"/>
      <body name="b" pos="0 0.1 0.2" quat="0.9 0.3 0.2 0.1">
        <joint name="j2" axis="0 1 0"/>
        <inertial pos="0.1 -0.02 0.03" mass="1.2"
                  fullinertia="0.02 0.02 0.015 0.001 0.002 -0.0015"/>
        <body name="c" pos="0.3 0 0" quat="0.8 -0.1 0.5 0.3">
          <joint name="j3" axis="1 0 0"/>
          <inertial pos="0.05 0.01 -0.02" mass="0.7" quat="0.7 0.1 0.7 0.1"
                    diaginertia="0.004 0.003 0.002"/>
          <site name="tool" pos="0.12 -0.05 0.08"/>
          BODY
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>"""


def test_payload_in_3d_matches_mujoco_composing_a_welded_point_mass():
    """The parallel-axis update against MuJoCo's own composition of a welded body at the
    tool site (rotated frames, full inertia tensors)."""
    payload = 0.9
    arm = MujocoArm.from_string(SKEW_ARM.replace('BODY', ''), ArmPerturbation(payload_mass=payload))
    welded = MujocoArm.from_string(SKEW_ARM.replace(
        'BODY', f'<body pos="0.12 -0.05 0.08"><inertial pos="0 0 0" mass="{payload}" '
                f'diaginertia="1e-12 1e-12 1e-12"/></body>'))
    rng = np.random.default_rng(1)
    for q in rng.uniform(-2, 2, size=(5, 3)):
        np.testing.assert_allclose(arm.mass_matrix(q), welded.mass_matrix(q), rtol=1e-9,
                                   atol=1e-11)
        np.testing.assert_allclose(arm.gravity(q), welded.gravity(q), rtol=1e-9, atol=1e-11)
