"""The compiled tick equals the numpy reference (the 1 kHz loop on a small machine).

Geometry per shape, the coupling term of every model kind, and whole
controller runs with both backends, on random states, moving obstacles and
the degenerate cases (on the centre, inside, at rest, head-on).
"""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dmp_obstacle_avoidance.compiled import geometry
from dmp_obstacle_avoidance.compiled.coupling import coupling_raw
from dmp_obstacle_avoidance.compiled.packing import PackedObstacles, obstacle_row, pack_coupling
from dmp_obstacle_avoidance.control.config import ControllerConfig
from dmp_obstacle_avoidance.control.controller import ReactiveController
from dmp_obstacle_avoidance.control.random_scenes import random_obstacle as sampled_obstacle
from dmp_obstacle_avoidance.coupling import CouplingModel, ShapeRoutedCoupling
from dmp_obstacle_avoidance.coupling.features import FeatureBasis, FeatureConfig
from dmp_obstacle_avoidance.coupling.neural import N_INPUTS, N_OUTPUTS, Network, NeuralConfig, NeuralCouplingModel
from dmp_obstacle_avoidance.geometry.shapes import Ellipsoid, Sphere

TOL = 1e-12


def random_obstacle(rng, kind, center=None, velocity=(0.0, 0.0, 0.0)):
    """The scene sampler's posed obstacle, anywhere in the workspace unless ``center`` is given."""
    center = rng.uniform([0.3, -0.3, 0.3], [0.7, 0.3, 0.7]) if center is None else center
    return sampled_obstacle(rng, kind, center, velocity)


def probe_points(rng, ob, n=300):
    """Far, near, inside, on the centre, on the local axes and planes."""
    local = np.vstack([rng.normal(size=(n, 3)) * 0.15, rng.normal(size=(n, 3)) * 0.02,
                       np.zeros((1, 3)), np.eye(3) * 0.01, -np.eye(3) * 0.2,
                       [[0.0, 0.01, 0.02], [0.03, 0.0, 0.0], [0.0, 0.0, 0.005]]])
    return ob.to_world(local)


@pytest.mark.parametrize("kind", ["sphere", "ellipsoid", "cylinder", "box"])
def test_geometry_equals_numpy_shapes(kind):
    rng = np.random.default_rng(7)
    for trial in range(8):
        ob = random_obstacle(rng, kind)
        if trial >= 5:  # swept by a ball (the arm points' barrier copies)
            ob = ob.rounded(float(rng.uniform(0.01, 0.07)), center=ob.center + rng.normal(0, 0.05, 3))
        row = obstacle_row(ob)
        code = geometry.KIND_CODES[kind]
        out = np.empty(3)
        points = probe_points(rng, ob)
        sd = ob.signed_distance(points)
        closest = ob.closest_point(points)
        ray = ob.ray_point(points)
        for p, d_ref, c_ref, r_ref in zip(points, sd, closest, ray):
            assert geometry.signed_distance(code, row, p) == pytest.approx(d_ref, abs=TOL)
            geometry.closest_point(code, row, p, out)
            np.testing.assert_allclose(out, c_ref, rtol=0, atol=TOL)
            geometry.ray_point(code, row, p, out)
            np.testing.assert_allclose(out, r_ref, rtol=0, atol=TOL)


def test_ellipsoid_closest_point_is_exact_and_cheap():
    rng = np.random.default_rng(3)
    ob = Ellipsoid([0.5, 0.0, 0.5], [0.02, 0.09, 0.05], Rotation.random(random_state=1).as_quat())
    points = probe_points(rng, ob, 2000)
    c = ob.closest_point(points)
    q, p = ob.to_local(c), ob.to_local(points)
    assert np.abs(((q / ob.semi_axes) ** 2).sum(axis=1) - 1.0).max() < 1e-12  # on the surface
    # p - c is along the surface normal q / a^2 (where p is off the surface)
    n, g = p - q, q / ob.semi_axes ** 2
    off = np.linalg.norm(n, axis=1) > 1e-9
    sine = np.linalg.norm(np.cross(n[off], g[off]), axis=1) / (
        np.linalg.norm(n[off], axis=1) * np.linalg.norm(g[off], axis=1))
    assert sine.max() < 1e-9
    # no other surface point is nearer (dense sampling of the surface)
    from dmp_obstacle_avoidance.geometry.shapes import fibonacci_directions
    surface = ob.to_world(fibonacci_directions(20000) * ob.semi_axes)
    for point, d in zip(points[:50], np.abs(ob.signed_distance(points[:50]))):
        assert np.linalg.norm(surface - point, axis=1).min() >= d - 1e-9


def _models():
    hand = CouplingModel.hand_tuned(gamma=(4000.0, 4000.0, 40.0))
    options = CouplingModel.hand_tuned(gamma=(900.0, 700.0, 30.0), k=3.0, surface_point="closest",
                                       phi3_direction="radial", distance="exp_squared", pi_minus_theta=True,
                                       tau_scaled_velocity=True)
    rng = np.random.default_rng(11)
    basis = FeatureBasis.default()
    learnt = CouplingModel(basis, rng.normal(size=(3, basis.n_regressors)) * 50.0,
                           feature_scale=rng.uniform(0.5, 2.0, basis.n_regressors))
    no_centre = FeatureBasis(FeatureConfig(include_center=False, n_surface_points=3, k=[1.0, 4.0],
                                           beta=[2.0], phi3_k=[2.0, 5.0]))
    odd = CouplingModel(no_centre, rng.normal(size=(3, no_centre.n_regressors)) * 80.0)
    routed = ShapeRoutedCoupling({"sphere": learnt, "box": odd}, fallback=hand)
    sizes = [N_INPUTS, 24, 16, N_OUTPUTS]
    network = Network([rng.normal(size=(a, b)) / np.sqrt(a) for a, b in zip(sizes[:-1], sizes[1:])],
                      [rng.normal(size=b) for b in sizes[1:]], rng.normal(size=N_INPUTS) * 0.1,
                      rng.uniform(0.05, 0.5, N_INPUTS))
    neural = NeuralCouplingModel(NeuralConfig(hidden=[24, 16], curvature_max=2.0), network)
    mixed = ShapeRoutedCoupling({"cylinder": neural, "box": learnt}, fallback=hand)
    return {"hand_tuned": hand, "options": options, "learnt": learnt, "no_centre": odd, "routed": routed,
            "neural": neural, "routed_neural": mixed}


@pytest.mark.parametrize("name", ["hand_tuned", "options", "learnt", "no_centre", "routed", "neural",
                                  "routed_neural"])
def test_coupling_term_equals_numpy_models(name):
    model = _models()[name]
    packed = pack_coupling(model)
    rng = np.random.default_rng(5)
    phi, scratch, out = np.zeros(packed.model_weights.shape[2]), np.zeros(16), np.zeros(3)
    kinds = ["sphere", "ellipsoid", "cylinder", "box"]
    for trial in range(120):
        n = int(rng.integers(1, 5))
        moving = trial % 3 == 0
        obstacles = [random_obstacle(rng, kinds[int(rng.integers(4))],
                                     velocity=rng.normal(size=3) * 0.1 if moving else (0.0, 0.0, 0.0))
                     for _ in range(n)]
        y = rng.uniform([0.3, -0.3, 0.3], [0.7, 0.3, 0.7])
        yd = rng.normal(size=3) * 0.4
        case = trial % 6
        if case == 1:
            yd = np.zeros(3)                                  # at rest
        elif case == 2:
            y = obstacles[0].center.copy()                    # on the centre
        elif case == 3:
            yd = (obstacles[0].center - y) * 2.0 + obstacles[0].velocity  # head-on (relative velocity)
        elif case == 4:
            y = obstacles[0].center + 0.2 * (y - obstacles[0].center) / np.linalg.norm(y - obstacles[0].center) \
                * 0.01                                        # inside
        goal = rng.uniform([0.3, -0.3, 0.3], [0.7, 0.3, 0.7])
        weights = rng.uniform(0.2, 1.0, n)
        tau = float(rng.uniform(0.5, 3.0))
        ref = model.raw(y, yd, obstacles, goal=goal, tau=tau, weights=weights)
        pob = PackedObstacles(obstacles, packed)
        # weights enter the kernel as the influence taper: give radius/band that reproduce them
        for i, w in enumerate(weights):
            pob.obstacle_rows[i, geometry.OB_BOUND] = _bound_for_weight(pob.obstacle_rows[i], y, w)
        coupling_raw(packed.model_options, packed.model_scalars, packed.distance_decays, packed.angle_decays,
                     packed.phi3_decays, packed.model_weights, packed.network, packed.activations,
                     pob.obstacle_codes, pob.obstacle_rows,
                     pob.surface_points, pob.n, y, yd, goal, True, tau, 10.0, 1.0, phi, scratch, out)
        scale = max(1.0, float(np.abs(ref).max()))
        np.testing.assert_allclose(out, ref, rtol=0, atol=TOL * scale * 100, err_msg=f"trial {trial}")


def _bound_for_weight(row, y, weight, radius=10.0, band=1.0):
    """A bounding radius whose smoothstep weight at ``y`` is ``weight`` (radius 10, band 1)."""
    from scipy.optimize import brentq
    dist = np.linalg.norm(y - row[:3])
    f = lambda s: s * s * (3 - 2 * s) - weight
    s = brentq(f, 0.0, 1.0, xtol=1e-15)
    return dist - (radius - s * band)


def _run_pair(coupling, obstacles_at, seconds=3.0, dt=0.001, measured=False, on_tick=None, **config):
    """Tick both backends side by side on the same inputs; obstacles_at(i) -> {key: obstacle} updates.
    The collision barrier is off unless asked for: while it binds, the command slides along the
    barrier condition, whose switching amplifies the last bits of C_t (see the barrier's own test)."""
    config.setdefault("barrier", False)
    runs = []
    for backend in ("numpy", "compiled"):
        c = ReactiveController(coupling=coupling, config=ControllerConfig(backend=backend, **config))
        assert c.backend == backend
        c.update_measurement([0.5, -0.3, 0.5], None, 0.0)
        c.set_goal([0.5, 0.3, 0.5])
        out = []
        for i in range(int(seconds / dt)):
            now = (i + 1) * dt
            for key, ob in obstacles_at(i).items():
                c.upsert_obstacle(key, ob, now)
            if on_tick is not None:
                on_tick(i, c)
            sp = c.tick(now, dt)
            # a lagging arm when measured: features and phase stopping see a different state
            lag = 0.97 if measured else 1.0
            c.update_measurement(sp.position * lag + (1 - lag) * np.array([0.5, 0.0, 0.5]), sp.velocity, now)
            out.append((sp.position, sp.velocity, sp.acceleration, sp.coupling, sp.limit_flags, c.mode, sp.phase))
        runs.append(out)
    return runs


def _assert_runs_equal(runs):
    (a, b) = runs
    assert len(a) == len(b)
    # positions and velocities to 1e-12; the acceleration is a velocity difference over dt = 1 ms
    # (1e-12 / dt); C_t is a 615-term dot product with weights up to ~1e4, whose summation order
    # (BLAS in numpy, a loop in the kernel) alone moves it by ~1e-10
    tolerances = (TOL, TOL, TOL / 1e-3, 1e-8)
    for i, (x, y) in enumerate(zip(a, b)):
        for k, tol in enumerate(tolerances):
            np.testing.assert_allclose(x[k], y[k], rtol=0, atol=tol, err_msg=f"tick {i} field {k}")
        assert x[4:] == pytest.approx(y[4:], abs=TOL), f"tick {i}"


@pytest.mark.system
@pytest.mark.parametrize("kind", ["sphere", "ellipsoid", "cylinder", "box"])
def test_controller_backends_agree_on_every_shape(kind):
    rng = np.random.default_rng({"sphere": 1, "ellipsoid": 2, "cylinder": 3, "box": 4}[kind])
    ob = random_obstacle(rng, kind, center=np.array([0.5, 0.0, 0.52]))
    _assert_runs_equal(_run_pair(_models()["routed"], lambda i: {("s", 0): ob} if i == 300 else {}))


@pytest.mark.system
def test_controller_backends_agree_with_moving_obstacles_and_the_default_model():
    from dmp_obstacle_avoidance.coupling.model_files import load_model
    dmp, coupling, _ = load_model("", True, None, CouplingModel.hand_tuned(gamma=(4000.0, 4000.0, 40.0)))
    rng = np.random.default_rng(9)
    moving = random_obstacle(rng, "ellipsoid", center=np.array([0.45, 0.0, 0.5]))
    others = [random_obstacle(rng, k) for k in ("cylinder", "box", "sphere")]

    def updates(i):
        if i % 20 == 0:  # re-sent at 50 Hz, moving at 0.1 m/s: velocity estimated by the registry
            out = {("m", 0): moving.moved(center=moving.center + [0.0, 0.0, 1e-4 * i])}
            if i == 400:
                out.update({("o", j): ob for j, ob in enumerate(others)})
            return out
        return {}

    assert isinstance(coupling, ShapeRoutedCoupling)  # the shipped model, cylinders routed to eq. 5.1b
    runs = _run_pair(coupling, updates, seconds=2.5, measured=True, phase_stop_gain=100.0,
                     feature_source="measured")
    _assert_runs_equal(runs)
    assert max(np.linalg.norm(r[3]) for r in runs[1]) > 1.0  # the coupling acted: the runs compare something


@pytest.mark.system
def test_controller_backends_agree_in_the_influence_band_and_at_the_limits():
    spheres = {("far", i): Sphere([0.5 + 0.03 * i, 0.05 * i - 0.3, 0.9 + 0.01 * i], 0.03) for i in range(12)}
    def tighten(i, c):
        if i == 1200:  # the box closes in front of the goal: the workspace limit clips
            c.config.workspace_max = [0.9, 0.15, 1.2]

    runs = _run_pair(_models()["learnt"], lambda i: spheres if i == 0 else {}, seconds=2.5, on_tick=tighten,
                     max_acceleration=2.0, max_velocity=0.3, influence_radius=0.45, influence_band=0.2)
    _assert_runs_equal(runs)
    flags = {r[4] for r in runs[1]}
    assert len(flags) > 2  # acceleration, velocity and workspace limits acted on the way


#: module-level names a kernel module shares with its numpy reference (constants and limit flags)
REFERENCES = ("dmp_obstacle_avoidance.common.barrier_constants", "dmp_obstacle_avoidance.control.barrier",
              "dmp_obstacle_avoidance.coupling.features", "dmp_obstacle_avoidance.geometry.shapes",
              "dmp_obstacle_avoidance.common.limits")


def _literal_assignments(path):
    """Module-level names assigned a number (or a tuple of numbers) literally in a source file."""
    import ast

    def literal(node):
        if isinstance(node, ast.Constant):
            return isinstance(node.value, (int, float)) and not isinstance(node.value, bool)
        if isinstance(node, ast.UnaryOp):
            return literal(node.operand)
        return isinstance(node, ast.Tuple) and bool(node.elts) and all(literal(e) for e in node.elts)

    names = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Assign) and literal(node.value):
            for target in node.targets:
                elts = target.elts if isinstance(target, ast.Tuple) else [target]
                names.update(e.id for e in elts if isinstance(e, ast.Name))
    return names


def test_every_constant_a_kernel_shares_with_its_reference_comes_from_the_reference():
    """No kernel module retypes a constant of the numpy reference (a drift would change the safety
    filter in one backend only): each it uses is imported, and the flags are ``LimitFlag``'s bits."""
    import importlib
    from pathlib import Path
    from dmp_obstacle_avoidance.common.limits import LimitFlag
    import dmp_obstacle_avoidance.compiled as compiled
    shared = set()
    for name in REFERENCES:
        shared |= {n for n in vars(importlib.import_module(name)) if n.isupper()}
    shared |= {f"F_{flag.name}" for flag in LimitFlag}
    kernels = sorted(Path(compiled.__file__).parent.glob("*.py"))
    retyped = {(path.name, n) for path in kernels for n in _literal_assignments(path) & shared}
    assert not retyped, f"constants retyped in a kernel module instead of imported: {sorted(retyped)}"
    seen = 0
    for path in kernels:
        module = importlib.import_module(f"dmp_obstacle_avoidance.compiled.{path.stem}")
        for name, value in vars(module).items():
            if name.startswith("F_") and name[2:] in LimitFlag.__members__:
                assert value == int(LimitFlag[name[2:]]), name
                seen += 1
            for reference in REFERENCES:
                source = importlib.import_module(reference)
                if name.isupper() and name in vars(source):
                    assert value == vars(source)[name], f"{path.stem}.{name} != {reference}.{name}"
                    seen += 1
    assert seen >= 16  # the ten flags, the barrier's constants, the shared tolerances


def _random_obstacles(rng, most):
    """One to ``most`` random obstacles of any shape near (0.5, 0, 0.5), 30 % of them moving."""
    obstacles = [random_obstacle(rng, kind, center=rng.uniform([0.4, -0.1, 0.4], [0.6, 0.1, 0.6]))
                 for kind in rng.choice(["sphere", "ellipsoid", "cylinder", "box"], rng.integers(1, most + 1))]
    return [ob.moved(velocity=rng.normal(0, 0.1, 3)) if rng.random() < 0.3 else ob for ob in obstacles]


def _no_links(config):
    """``barrier_filter``'s link arguments for no link rows, and the emergency's settings of ``config``."""
    return (np.zeros((1, 3)), np.zeros(1), 0, np.full(1, -1, np.int64), np.zeros((1, 3)), np.zeros((1, 20)),
            np.zeros(1, np.int64), config.emergency_gain, config.emergency_acceleration, np.zeros(1, np.int64))


@pytest.mark.parametrize("over_the_top", [1.0, 0.4, 0.0])
def test_barrier_filters_agree(over_the_top):
    """control.barrier (numpy) and compiled.barrier on random states near every shape, with one to
    four obstacles, moving or not, the slide over the top, round the nearest rim or a blend, the
    stiff bound in force or not: the same filtered acceleration and flags."""
    from dmp_obstacle_avoidance.common.limits import LimitFlag
    from dmp_obstacle_avoidance.compiled.barrier import barrier_filter
    from dmp_obstacle_avoidance.control.barrier import ACTIVATION, filter_acceleration
    from dmp_obstacle_avoidance.control.moving_step import barrier_config
    rng = np.random.default_rng(21)
    config = barrier_config(ControllerConfig(barrier_margin=0.005, barrier_k0=100.0, barrier_k1=20.0,
                                             barrier_over_the_top=over_the_top))
    acted = braked = emergency = 0
    for trial in range(400):
        obstacles = [ob.rounded(0.03) if rng.random() < 0.3 else ob for ob in _random_obstacles(rng, 4)]
        target = obstacles[0]
        y = target.closest_point(target.center + rng.normal(0, 1, 3)) + rng.normal(0, 0.03, 3)
        yd = rng.normal(0, 0.5, 3) + 0.5 * (target.center - y) / np.linalg.norm(target.center - y)
        a_nominal = rng.normal(0, 4, 3)
        goal = rng.uniform([0.3, -0.3, 0.3], [0.7, 0.3, 0.7]) if trial % 4 else target.center + (target.center - y)
        ref, ref_flags, _ = filter_acceleration(a_nominal, y, yd, obstacles, config, 10.0, goal=goal)
        pob = PackedObstacles(obstacles, pack_coupling(_models()["routed"]))
        acc = a_nominal.copy()
        flags = barrier_filter(acc, y, yd, goal, pob.obstacle_codes, pob.obstacle_rows, pob.n, config.margin, config.k0,
                               config.k1,
                               config.slide, config.over_the_top, pob.n if config.curvature else 0, ACTIVATION, 10.0,
                               *_no_links(config))
        np.testing.assert_allclose(acc, ref, rtol=0, atol=1e-8, err_msg=f"trial {trial}")  # stiff bounds: larger sums
        assert flags == int(ref_flags), trial
        acted += bool(flags)
        braked += bool(flags & 256)
        emergency += bool(flags & int(LimitFlag.BARRIER_EMERGENCY))
    assert acted > 100 and braked > 5 and emergency > 5  # both branches and the stiff bound compared


def test_link_rows_agree_and_brake_for_the_link():
    """control.barrier.link_conditions + filter_acceleration (numpy) and compiled.links +
    compiled.barrier on random link rows (witness points near random obstacles, maps near and far
    from the identity, one that cannot move the link; the arm on its setpoint or lagging it) and
    joint-limit rows (rooms inside and past the margin, random rate maps): the same command, flags
    and braked row."""
    from dmp_obstacle_avoidance.common.barrier_constants import (LR_CAPSULE, LR_EE, LR_JOINT_LIMIT, LR_MAP,
                                                                  LR_OBSTACLE, LR_POINT, LR_RADIUS, LR_SETPOINT,
                                                                  LR_WIDTH)
    from dmp_obstacle_avoidance.compiled.barrier import barrier_filter
    from dmp_obstacle_avoidance.compiled.links import link_conditions as compiled_links
    from dmp_obstacle_avoidance.control.barrier import ACTIVATION, filter_acceleration, link_conditions
    from dmp_obstacle_avoidance.control.moving_step import barrier_config
    rng = np.random.default_rng(5)
    config = barrier_config(ControllerConfig(barrier_margin=0.005, barrier_k0=100.0, barrier_k1=20.0,
                                             joint_limit_margin=0.05))
    acted = braked_for_link = braked_for_joint = joint_conditions = stiff_rows = 0
    for trial in range(300):
        obstacles = _random_obstacles(rng, 2)
        y = rng.uniform([0.3, -0.3, 0.6], [0.7, 0.3, 0.8])
        yd = rng.normal(0, 0.5, 3)
        rows = np.zeros((rng.integers(1, 5), LR_WIDTH))
        for r in rows:
            if rng.random() < 0.3:  # a joint near its limit
                r[LR_OBSTACLE], r[LR_CAPSULE], r[LR_POINT] = LR_JOINT_LIMIT, 12 + rng.integers(7), rng.uniform(0.0, 0.4)
                r[LR_MAP:LR_MAP + 3] = rng.normal(0, 3, 3)
                r[LR_EE:LR_EE + 3] = y + rng.normal(0, 0.01, 3)
                continue
            i = int(rng.integers(len(obstacles)))
            ob = obstacles[i]
            r[LR_OBSTACLE], r[LR_CAPSULE], r[LR_RADIUS] = i, rng.integers(12), rng.uniform(0.03, 0.1)
            r[LR_POINT:LR_POINT + 3] = ob.closest_point(ob.center + rng.normal(0, 1, 3)) + rng.normal(0, 0.08, 3)
            M = np.eye(3) + rng.normal(0, 0.5, (3, 3)) if rng.random() < 0.8 else np.zeros((3, 3))
            r[LR_MAP:LR_MAP + 9] = M.reshape(-1)
            r[LR_EE:LR_EE + 3] = y + rng.normal(0, 0.01, 3)
            # the arm on its setpoint, or lagging it by up to a centimetre or so either way
            r[LR_SETPOINT:LR_SETPOINT + 3] = r[LR_EE:LR_EE + 3] + (rng.normal(0, 0.008, 3) if rng.random() < 0.6 else 0.0)
        a_nominal = rng.normal(0, 4, 3)
        goal = rng.uniform([0.3, -0.3, 0.3], [0.7, 0.3, 0.7])
        links = link_conditions(rows, obstacles, y, yd, config)
        ref, ref_flags, ref_braked = filter_acceleration(a_nominal, y, yd, [], config, 10.0, goal=goal, links=links)
        pob = PackedObstacles(obstacles, pack_coupling(_models()["routed"]))
        kinds = pob.obstacle_codes[:, 0].copy()
        n = len(rows)
        normals, bounds, capsules = np.zeros((n, 3)), np.zeros(n), np.zeros(n, np.int64)
        points, of_row, braked = np.zeros((n, 3)), np.zeros(n, np.int64), np.full(1, -1, np.int64)
        stiff = np.zeros(n, np.int64)
        m = compiled_links(rows, n, kinds, pob.obstacle_rows, y, yd, config.margin, config.joint_limit_margin,
                           config.k0, config.k1, config.emergency_gain, ACTIVATION, normals, bounds, capsules, points,
                           of_row, stiff, 0)
        assert m == len(links[1]), trial
        np.testing.assert_allclose(normals[:m], links[0], rtol=0, atol=1e-9)  # inside: finite differences
        np.testing.assert_allclose(bounds[:m], links[1], rtol=0, atol=1e-9)
        np.testing.assert_array_equal(stiff[:m].astype(bool), links[5])
        stiff_rows += int(np.sum(links[5]))
        acc = a_nominal.copy()
        flags = barrier_filter(acc, y, yd, goal, pob.obstacle_codes, pob.obstacle_rows, 0, config.margin, config.k0,
                               config.k1, config.slide, config.over_the_top, 0, ACTIVATION, 10.0, normals, bounds, m,
                               braked, points,
                               pob.obstacle_rows, of_row, config.emergency_gain, config.emergency_acceleration, stiff)
        np.testing.assert_allclose(acc, ref, rtol=0, atol=1e-8, err_msg=f"trial {trial}")  # stiff bounds: larger sums
        assert flags == int(ref_flags), trial
        assert (capsules[braked[0]] if braked[0] >= 0 else -1) == ref_braked, trial
        acted += bool(flags)
        braked_for_link += 0 <= ref_braked < 12
        braked_for_joint += ref_braked >= 12
        joint_conditions += int(np.sum(links[2] >= 12))
    assert acted > 50 and braked_for_link > 5 and braked_for_joint > 5 and joint_conditions > 50  # every branch
    assert stiff_rows > 20  # the emergency's stiff bound compared too


@pytest.mark.system
@pytest.mark.parametrize("slowdown", [{}, {"barrier_slowdown": 2.0},
                                      {"barrier_slowdown": 2.0, "barrier_slowdown_correction": 5.0}])
def test_controller_backends_agree_with_the_barrier(slowdown):
    """With the barrier's slow-down too: the same time scale, so the same phase, in both ticks."""
    rng = np.random.default_rng(1)
    ob = random_obstacle(rng, "sphere", center=np.array([0.5, 0.0, 0.52]))
    # 2 s: the sphere appears at 0.3 s on the path, and the barrier binds for over 50 ticks (below)
    runs = _run_pair(_models()["routed"], lambda i: {("s", 0): ob} if i == 300 else {}, seconds=2.0, barrier=True,
                     **slowdown)
    a, b = runs
    assert sum(bool(x[4] & 128) for x in a) > 50  # the barrier bound for a while
    # once the barrier binds, 1e-12 differences in C_t are amplified along its switching: 1e-8 m. A
    # slow-down graded by the barrier's correction feeds that correction back into tau every tick,
    # which amplifies them further (measured: 3e-8 m, 4e-7 m/s, phase 2e-8)
    scale = 10.0 if slowdown.get("barrier_slowdown_correction") else 1.0
    for i, (x, y) in enumerate(zip(a, b)):
        np.testing.assert_allclose(x[0], y[0], rtol=0, atol=1e-8 * scale, err_msg=f"tick {i}")
        np.testing.assert_allclose(x[1], y[1], rtol=0, atol=1e-7 * scale, err_msg=f"tick {i}")
        assert x[5] == y[5] and x[6] == pytest.approx(y[6], abs=1e-8 * scale), f"tick {i}"
