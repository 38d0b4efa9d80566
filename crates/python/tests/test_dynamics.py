"""Every per-state algorithm of armctl.Model against Pinocchio (`pin`) on the bundled URDF files at seeded
states, the batch calls against the per-state calls, and the identities between algorithms."""

import numpy as np
import pytest

import armctl
from conftest import URDF

pin = pytest.importorskip("pinocchio")

# Relative agreement with Pinocchio (both engines are exact up to rounding; measured worst is about 1e-14).
TOL_PIN = 1e-9
# Identities between armctl's own algorithms (rnea after aba, Mdot = C + C^T, batch = per state).
TOL_ID = 1e-10
SEED = 20261216
STATES = 8

# Files Pinocchio reads the same way (no mimic joints, or mimic joints read independently on both sides).
FILES = ["panda.urdf", "ur5.urdf", "double_pendulum.urdf", "planar2.urdf", "dual_panda.urdf"]


def rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


def pin_q(model, angles):
    """Pinocchio's configuration from one angle per velocity coordinate (continuous joints as cos, sin)."""
    q = np.zeros(model.nq)
    for j in model.joints[1:]:
        if j.nq == 2 and j.nv == 1:
            t = angles[j.idx_v]
            q[j.idx_q : j.idx_q + 2] = [np.cos(t), np.sin(t)]
        elif j.nq == j.nv:
            q[j.idx_q : j.idx_q + j.nq] = angles[j.idx_v : j.idx_v + j.nv]
    return q


def states(n, rng):
    return rng.uniform(-1.5, 1.5, n), rng.uniform(-2, 2, n), rng.uniform(-3, 3, n), rng.uniform(-20, 20, n)


@pytest.mark.parametrize("name", FILES)
def test_against_pinocchio(name):
    path = str(URDF / name)
    ours = armctl.Model.from_urdf(path, mimic="independent")
    ref = pin.buildModelFromUrdf(path)
    d = ref.createData()
    names = [ref.names[i] for i in range(1, ref.njoints) if ref.joints[i].nv > 0]
    assert ours.joint_names == names
    assert ours.nv == ref.nv
    fid = ref.getFrameId(ours.tip, pin.FrameType.BODY)
    if fid >= ref.nframes:
        fid = ref.getFrameId(ours.tip)
    rng = np.random.default_rng(SEED)
    for _ in range(STATES):
        q, v, a, tau = states(ours.nv, rng)
        pq = pin_q(ref, q)
        M = pin.crba(ref, d, pq).copy()
        M = np.triu(M) + np.triu(M, 1).T
        assert rel(ours.crba(q), M) < TOL_PIN
        assert rel(ours.rnea(q, v, a), pin.rnea(ref, d, pq, v, a)) < TOL_PIN
        assert rel(ours.aba(q, v, tau), pin.aba(ref, d, pq, v, tau)) < TOL_PIN
        assert rel(ours.gravity(q), pin.computeGeneralizedGravity(ref, d, pq)) < TOL_PIN
        assert rel(ours.nle(q, v), pin.nonLinearEffects(ref, d, pq, v)) < TOL_PIN
        C = pin.computeCoriolisMatrix(ref, d, pq, v).copy()
        assert rel(ours.coriolis(q, v), C) < TOL_PIN
        assert rel(ours.mass_dot(q, v), C + C.T) < TOL_PIN
        J = pin.computeFrameJacobian(ref, d, pq, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        assert rel(ours.jacobian(q), J) < TOL_PIN
        pin.forwardKinematics(ref, d, pq)
        pin.updateFramePlacements(ref, d)
        pos, rot = ours.fk(q)
        assert rel(pos, d.oMf[fid].translation) < TOL_PIN
        assert rel(rot, d.oMf[fid].rotation) < TOL_PIN


def test_mimic_coupled_against_pinocchio():
    """The gripper's mimic joints follow their source (armctl's default) as in Pinocchio's mimic=True model."""
    path = str(URDF / "ur5_gripper.urdf")
    ours = armctl.Model.from_urdf(path)
    ref = pin.buildModelFromUrdf(path, mimic=True)
    d = ref.createData()
    assert ours.nv == ref.nv
    rng = np.random.default_rng(SEED)
    for _ in range(STATES):
        q, v, a, _ = states(ours.nv, rng)
        pq = pin_q(ref, q)
        M = pin.crba(ref, d, pq).copy()
        assert rel(ours.crba(q), np.triu(M) + np.triu(M, 1).T) < TOL_PIN
        assert rel(ours.rnea(q, v, a), pin.rnea(ref, d, pq, v, a)) < TOL_PIN
        assert rel(ours.gravity(q), pin.computeGeneralizedGravity(ref, d, pq)) < TOL_PIN


@pytest.mark.parametrize("name", ["panda.urdf", "ur5_gripper.urdf"])
def test_batch_equals_per_state(name):
    m = armctl.Model.from_urdf(str(URDF / name))
    rng = np.random.default_rng(SEED)
    n = 257  # more rows than threads, not a multiple of anything
    Q, V, A = (rng.uniform(-1, 1, (n, m.nv)) for _ in range(3))
    for f, args in [
        ("rnea", (Q, V, A)),
        ("aba", (Q, V, A)),
        ("crba", (Q,)),
        ("gravity", (Q,)),
        ("nle", (Q, V)),
        ("coriolis", (Q, V)),
        ("mass_dot", (Q, V)),
        ("jacobian", (Q,)),
    ]:
        batch = getattr(m, f)(*args)
        assert batch.shape[0] == n
        for i in (0, 1, 100, n - 1):
            one = getattr(m, f)(*(x[i] for x in args))
            assert np.array_equal(batch[i], one), f
    P, R = m.fk(Q)
    p, r = m.fk(Q[7])
    assert P.shape == (n, 3) and R.shape == (n, 3, 3)
    assert np.array_equal(P[7], p) and np.array_equal(R[7], r)


def test_identities_and_inputs():
    m = armctl.Model.from_urdf(str(URDF / "panda.urdf"))
    rng = np.random.default_rng(SEED)
    q, v, a, tau = states(m.nv, rng)
    assert rel(m.rnea(q, v, m.aba(q, v, tau)), tau) < TOL_ID
    C, Md = m.coriolis(q, v), m.mass_dot(q, v)
    assert rel(Md, C + C.T) < TOL_ID
    assert rel(m.nle(q, v), C @ v + m.gravity(q)) < TOL_ID
    # lists, tuples, integers and strided views give the same numbers as contiguous float64 arrays
    assert np.array_equal(m.rnea(list(q), tuple(v), a), m.rnea(q, v, a))
    wide = np.zeros((m.nv, 2))
    wide[:, 0] = q
    assert np.array_equal(m.crba(wide[:, 0]), m.crba(q))
    assert np.array_equal(m.gravity(np.zeros(m.nv, dtype=int)), m.gravity(np.zeros(m.nv)))


def test_planar2_closed_form_equals_its_urdf():
    """The closed-form thesis arm and planar2.urdf (the same arm as a URDF file) agree on every algorithm."""
    closed = armctl.Model.planar2()
    tree = armctl.Model.from_urdf(str(URDF / "planar2.urdf"), gravity=(0, 0, -9.8), tip="tip")
    rng = np.random.default_rng(SEED)
    for _ in range(STATES):
        q, v, a, tau = states(2, rng)
        for f, args in [
            ("crba", (q,)),
            ("rnea", (q, v, a)),
            ("aba", (q, v, tau)),
            ("gravity", (q,)),
            ("nle", (q, v)),
            ("coriolis", (q, v)),
            ("mass_dot", (q, v)),
        ]:
            assert rel(getattr(closed, f)(*args), getattr(tree, f)(*args)) < TOL_ID, f
        # The closed-form arm moves in the world y-z plane turning about +x; planar2.urdf moves in the x-z plane
        # turning about -y. Map the URDF's (x, z) to the arm's (y, z) and its -y axis to the arm's x axis.
        J1, J2 = closed.jacobian(q), tree.jacobian(q)
        assert rel(J1[[1, 2, 3]], np.stack([J2[0], J2[2], -J2[4]])) < TOL_ID
        assert rel(J1[[0, 4, 5]], 0 * J1[[0, 4, 5]]) < TOL_ID
        p1, r1 = closed.fk(q)
        p2, r2 = tree.fk(q)
        assert rel(p1[1:], p2[[0, 2]]) < TOL_ID and abs(p1[0]) < TOL_ID
        angle = q[0] + q[1]
        assert rel(r1, [[1, 0, 0], [0, np.cos(angle), -np.sin(angle)], [0, np.sin(angle), np.cos(angle)]]) < TOL_ID


def test_ik():
    p = armctl.Model.planar2()
    q = np.array([0.3, 0.9])
    assert rel(p.ik(p.fk(q)[0]), q) < TOL_ID
    up = p.ik(p.fk(q)[0], elbow="up")
    assert up[1] < 0 and rel(p.fk(up)[0], p.fk(q)[0]) < TOL_ID
    with pytest.raises(armctl.UnreachableError, match="out of reach"):
        p.ik([0, 2.0, 0])
    m = armctl.Model.from_urdf(str(URDF / "panda.urdf"))
    q0 = np.array([0.1, -0.3, 0.2, -1.8, 0.1, 1.6, 0.5])
    target = m.fk(q0)[0] + [0.01, -0.02, 0.015]
    q = m.ik(target, q0=q0)
    assert np.linalg.norm(m.fk(q)[0] - target) < 1e-10
    with pytest.raises(armctl.IkError, match="no convergence"):
        m.ik([5.0, 0, 0], q0=q0)


def test_bad_inputs_raise_clear_errors():
    m = armctl.Model.from_urdf(str(URDF / "panda.urdf"))
    z = np.zeros(m.nv)
    with pytest.raises(armctl.ShapeError, match=r"`q` has shape \[3\]; the model has nv = 7"):
        m.crba(np.zeros(3))
    with pytest.raises(ValueError, match="`v` has shape"):
        m.rnea(np.zeros((4, 7)), np.zeros((5, 7)), np.zeros((4, 7)))
    bad = z.copy()
    bad[2] = np.nan
    with pytest.raises(armctl.ShapeError, match="`a` is not finite at entry 2"):
        m.rnea(z, z, bad)
    with pytest.raises(armctl.ShapeError, match="row 1, entry 2"):
        m.gravity(np.stack([z, bad]))
    with pytest.raises(armctl.ShapeError, match="must be an array of numbers"):
        m.gravity("abc")
    with pytest.raises(armctl.ModelError, match="no frame `nope`"):
        m.jacobian(z, frame="nope")
    with pytest.raises(armctl.ModelError, match="cannot read"):
        armctl.Model.from_urdf("/nonexistent.urdf")
    with pytest.raises(armctl.ShapeError, match="gravity"):
        armctl.Model.from_urdf(str(URDF / "panda.urdf"), gravity=(0, float("nan"), -9.81))
    with pytest.raises(armctl.ModelError, match="unknown planar2 parameter `l3`"):
        armctl.Model.planar2(l3=1.0)
    with pytest.raises(armctl.ModelError, match="l1"):
        armctl.Model.planar2(l1=-1.0)


def test_urdf_errors_name_the_element(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text('<robot name="r"><link name="a"/><link name="a"/></robot>')
    with pytest.raises(armctl.UrdfError, match="two links are named `a`"):
        armctl.Model.from_urdf(str(bad))


MASSLESS = """<robot name="r">
  <link name="base"/>
  <link name="l1"><inertial><mass value="1"/><origin xyz="0.1 0 0"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="1"/></joint>
  <joint name="j2" type="prismatic"><parent link="l1"/><child link="l2"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="1"/></joint>
</robot>"""


def test_massless_chain_aba_names_the_joint(tmp_path):
    path = tmp_path / "massless.urdf"
    path.write_text(MASSLESS)
    m = armctl.Model.from_urdf(str(path))
    assert any("j2" in w for w in m.warnings)
    z = np.zeros(m.nv)
    with pytest.raises(armctl.ModelError, match="j2"):
        m.aba(z, z, z)
    assert np.all(np.isfinite(m.rnea(z, z, z)))


def test_panic_becomes_internal_error():
    with pytest.raises(armctl.InternalError, match="deliberate panic"):
        armctl._armctl._panic_for_test()
    # the interpreter is intact afterwards
    assert armctl.Model.planar2().nv == 2
