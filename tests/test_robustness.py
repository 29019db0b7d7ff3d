"""Bad input never crashes the interpreter and always raises a clear error.

1. Model errors reach Python: every malformed or physically invalid URDF and
   DH case is tested against the core in Rust
   (crates/core/tests/model_errors.rs); here a few representatives check that
   they raise exorehab.ModelError (a ValueError) whose message still names the
   source, element and value. Also the URDF descriptions that must be accepted
   (massless links, point masses, long chains) and the bindings' own checks of
   the URDF arguments.
2. DH tables: the bindings' parsing of the rows (keys, types, shapes) and of
   the world/tool frames.
3. Argument checks of every numeric method on the three built-in robots.
4. Hypothesis fuzzing (derandomized): random text into the URDF parser,
   random URDF trees with random invalid values and mutations, random arrays
   into every method.
"""

import math
import warnings
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from conftest import MODELS
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import exorehab as ex

ROBOTS = {"ets_marse": ex.robots.ets_marse, "nuaa7": ex.robots.nuaa7, "pam4": ex.robots.pam4}

FUZZ = settings(
    max_examples=200,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

# --------------------------------------------------------------------------
# URDF and DH builders
# --------------------------------------------------------------------------

LIMIT = '<limit lower="-1" upper="1" effort="10" velocity="2"/>'


def inertial(mass=1.0, ixx=0.1, iyy=0.1, izz=0.1, ixy=0.0, ixz=0.0, iyz=0.0, origin=""):
    return (
        f'<inertial>{origin}<mass value="{mass}"/>'
        f'<inertia ixx="{ixx}" ixy="{ixy}" ixz="{ixz}" iyy="{iyy}" iyz="{iyz}" izz="{izz}"/></inertial>'
    )


def one_joint(joint_type="revolute", joint_body=LIMIT, link_body=None, extra="", name="arm"):
    """A robot `name`: link 'base' -- joint 'elbow' (joint_type) --> link 'forearm', then `extra`."""
    if link_body is None:
        link_body = inertial()
    return (
        f'<robot name="{name}"><link name="base"/>'
        f'<joint name="elbow" type="{joint_type}"><parent link="base"/><child link="forearm"/>'
        f'<axis xyz="0 0 1"/>{joint_body}</joint>'
        f'<link name="forearm">{link_body}</link>{extra}</robot>'
    )


def load(text, source="case.urdf"):
    return ex.Robot.from_urdf_string(text, source=source)


def model_error(text, *needles, source="case.urdf"):
    """Parse `text`; it must raise ModelError naming `source` and every needle."""
    with pytest.raises(ex.ModelError) as info:
        load(text, source)
    msg = str(info.value)
    assert source in msg, f"message does not name the source: {msg!r}"
    for n in needles:
        assert n in msg, f"message does not contain {n!r}: {msg!r}"
    return msg


def dh_row(**overrides):
    row = dict(
        joint="shoulder",
        link="upper_arm",
        alpha=0.0,
        a=0.1,
        d=0.0,
        theta_offset=0.0,
        mass=1.0,
        com=[0.05, 0.0, 0.0],
        inertia=[[0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.01]],
        lower=-1.0,
        upper=1.0,
        velocity=2.0,
        effort=10.0,
    )
    row.update(overrides)
    return row


def dh_error(rows, *needles, exc=ex.ModelError, **kwargs):
    with pytest.raises(exc) as info:
        ex.Robot.from_dh(rows, name="test_table", **kwargs)
    msg = str(info.value)
    for n in needles:
        assert n in msg, f"message does not contain {n!r}: {msg!r}"
    return msg


def check_finite_symmetric(m, n):
    assert m.shape == (n, n)
    assert np.all(np.isfinite(m))
    assert np.allclose(m, m.T, rtol=1e-12, atol=1e-12 * max(1.0, float(np.max(np.abs(m)))))


# --------------------------------------------------------------------------
# 1. Model errors reach Python as ModelError
#
# The cases themselves (bad XML, tree structure, numbers, inertias, limits,
# the <exorehab> block, DH tables) are tested against the core in
# crates/core/tests/model_errors.rs; these check the mapping of its errors.
# --------------------------------------------------------------------------


def test_model_error_is_a_value_error():
    assert issubclass(ex.ModelError, ValueError)


def test_missing_file(tmp_path):
    path = tmp_path / "does_not_exist.urdf"
    with pytest.raises(FileNotFoundError) as info:
        ex.Robot.from_urdf(path)
    assert "does_not_exist.urdf" in str(info.value)
    with pytest.raises(FileNotFoundError):
        ex.Robot.from_urdf(str(path))


def test_malformed_file_names_the_file(tmp_path):
    path = tmp_path / "broken_robot.urdf"
    path.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(ex.ModelError) as info:
        ex.Robot.from_urdf(path)
    assert "broken_robot.urdf" in str(info.value)
    assert "XML" in str(info.value)


def test_malformed_urdf_string_is_a_model_error():
    model_error("<robot", "XML", source="garbage.urdf")


def test_non_physical_inertia_is_a_model_error():
    model_error(one_joint(link_body=inertial(ixx=1.0, iyy=1.0, izz=5.0)), "'forearm'", "triangle inequality")


def test_unsupported_joint_type_is_a_model_error():
    model_error(one_joint(joint_type="prismatic"), "unsupported joint type", "'elbow'", "prismatic")


def test_bad_dh_table_from_the_core_is_a_model_error():
    inertia = [[1, 0, 0], [0, 1, 0], [0, 0, 5]]
    msg = dh_error([dh_row(inertia=inertia)], "'upper_arm'", "triangle inequality")
    assert msg.startswith("DH table 'test_table': "), msg


def test_bad_dh_dict_from_the_bindings_is_a_model_error():
    msg = dh_error([dh_row(), dh_row(joint="j2", link="l2", mass="heavy")], "row 2", "'mass'", "must be a number")
    assert msg.startswith("DH table 'test_table' row 2: "), msg
    dh_error([dh_row(bogus_key=1.0)], "DH table 'test_table'", "row 1", "unknown key", "bogus_key")


# --------------------------------------------------------------------------
# 1b. URDF: descriptions that are accepted, and the bindings' own checks
# --------------------------------------------------------------------------


def test_valid_baseline_loads():
    r = load(one_joint())
    assert r.dof == 1 and r.joint_names == ["elbow"]


def test_valid_file_loads(tmp_path):
    path = tmp_path / "ok.urdf"
    path.write_text(one_joint())
    assert ex.Robot.from_urdf(path).dof == 1


def test_continuous_without_limit_is_accepted():
    r = load(one_joint(joint_type="continuous", joint_body=""))
    assert r.dof == 1 and math.isinf(r.upper[0])


def test_massless_link_is_accepted():
    r = load(one_joint(link_body=inertial(mass=0.0, ixx=0.0, iyy=0.0, izz=0.0)))
    check_finite_symmetric(r.mass_matrix([0.3]), 1)


def test_point_mass_is_accepted():
    r = load(one_joint(link_body=inertial(mass=2.0, ixx=0.0, iyy=0.0, izz=0.0, origin='<origin xyz="0.5 0 0"/>')))
    m = r.mass_matrix([0.3])
    check_finite_symmetric(m, 1)
    assert m[0, 0] == pytest.approx(2.0 * 0.5**2)  # m r^2 about the z axis


def test_link_without_inertial_is_accepted():
    r = load(one_joint(link_body=""))
    check_finite_symmetric(r.mass_matrix([0.0]), 1)


def test_known_end_effector():
    r = load(one_joint(extra='<exorehab end_effector="base"/>'))
    assert r.end_effector == "base"


def test_from_urdf_string_names_the_default_source():
    with pytest.raises(ex.ModelError) as info:
        ex.Robot.from_urdf_string("<nope/>")
    assert "<string>" in str(info.value)


def test_from_urdf_string_lone_surrogate():
    """A Python str with a lone surrogate cannot be UTF-8: that is still malformed model text."""
    with pytest.raises(ex.ModelError) as info:
        ex.Robot.from_urdf_string('<robot name="\ud800"/>', source="surrogate.urdf")
    assert "surrogate.urdf" in str(info.value)


def test_from_urdf_string_rejects_bytes_naming_the_source():
    with pytest.raises(ex.ModelError) as info:
        ex.Robot.from_urdf_string(one_joint().encode(), source="b.urdf")
    assert "b.urdf" in str(info.value) and "must be a str" in str(info.value)


def test_long_chain_loads():
    n = 300
    parts = ['<robot name="snake"><link name="l0"/>']
    body = inertial(mass=0.1, ixx=1e-4, iyy=1e-4, izz=1e-4)
    for i in range(1, n + 1):
        parts.append(
            f'<joint name="j{i}" type="continuous"><parent link="l{i - 1}"/><child link="l{i}"/>'
            f'<origin xyz="0 0 0.01"/></joint><link name="l{i}">{body}</link>'
        )
    parts.append("</robot>")
    r = load("".join(parts))
    assert r.dof == n
    check_finite_symmetric(r.mass_matrix(np.zeros(n)), n)


# --------------------------------------------------------------------------
# 2. DH tables: the bindings' parsing of the rows and of world/tool
# --------------------------------------------------------------------------


def test_dh_valid_baseline():
    r = ex.Robot.from_dh([dh_row(), dh_row(joint="elbow", link="forearm")], name="test_table")
    assert r.dof == 2
    check_finite_symmetric(r.mass_matrix([0.1, 0.2]), 2)


def test_dh_ets_marse_table_builds():
    assert ex.robots.ets_marse_dh().dof == 7


def test_dh_unknown_key():
    dh_error([dh_row(), dh_row(joint="j2", link="l2", bogus_key=1.0)], "row 2", "unknown key", "bogus_key")


def test_dh_key_not_a_string():
    dh_error([{**dh_row(), 7: 1.0}], "row 1", "keys must be strings")


@pytest.mark.parametrize("field", ["alpha", "a", "d", "theta_offset", "mass", "lower", "gear_ratio", "coulomb"])
@pytest.mark.parametrize("value", ["x", None, [1.0], {}])
def test_dh_non_number_value(field, value):
    dh_error([dh_row(**{field: value})], "row 1", f"'{field}'", "must be a number")


def test_dh_ints_and_numpy_scalars_are_numbers():
    r = ex.Robot.from_dh([dh_row(alpha=0, a=np.float32(0.1), d=np.int64(0), inertia=np.eye(3) * 0.01)])
    assert r.dof == 1


@pytest.mark.parametrize("bad_row", [[1, 2], "row", None, 3.0, (("alpha", 0.0),)])
def test_dh_non_dict_row(bad_row):
    dh_error([dh_row(), bad_row], "row 2", "must be a dict")


def test_dh_table_not_a_list():
    dh_error("abc", "rows must be a list")
    dh_error(None, "rows must be a list")
    dh_error({"alpha": 0.0}, "rows must be a list")


def test_dh_table_may_be_any_sequence():
    assert ex.Robot.from_dh((dh_row(),), name="t").dof == 1


@pytest.mark.parametrize("inertia", [[[1, 0], [0, 1]], "eye", [[1, 0, 0], [0, 1, 0]], [[1, 0, 0], [0, 1], [0, 0, 1]]])
def test_dh_inertia_not_3x3(inertia):
    dh_error([dh_row(inertia=inertia)], "row 1", "'inertia'", "3x3")


def test_dh_com_wrong_length():
    dh_error([dh_row(com=[0.0, 0.0])], "row 1", "'com'", "3")
    dh_error([dh_row(com="xyz")], "row 1", "'com'")


def test_dh_massless_and_point_mass_are_accepted():
    zero = [[0.0] * 3] * 3
    r = ex.Robot.from_dh([dh_row(mass=0.0, inertia=zero), dh_row(joint="j2", link="l2", mass=1.0, inertia=zero)])
    check_finite_symmetric(r.mass_matrix([0.0, 0.0]), 2)


def test_dh_joint_and_link_names_must_be_strings():
    dh_error([dh_row(joint=3)], "row 1", "'joint'", "string")
    dh_error([dh_row(link=None)], "row 1", "'link'", "string")


@pytest.mark.parametrize(
    "which, value, needle",
    [
        ("world", np.zeros((4, 4)), "rotation"),
        ("world", np.eye(3), "(4, 4)"),
        ("tool", np.full((4, 4), np.nan), "finite"),
        ("tool", "eye", "4x4"),
        ("world", np.diag([1.0, 1.0, -1.0, 1.0]), "rotation"),  # a reflection
    ],
)
def test_dh_bad_world_or_tool(which, value, needle):
    dh_error([dh_row()], f"argument '{which}'", needle, exc=ValueError, **{which: ("frame_name", value)})


def test_dh_world_not_a_pair():
    dh_error([dh_row()], "tool", exc=TypeError, tool=np.eye(4))


# --------------------------------------------------------------------------
# 3. Argument checks on the built-in robots
# --------------------------------------------------------------------------

# method -> (array arguments, output shape for dof n, keyword extras: "frame" or "wrench")
METHODS = {
    "fk": (("q",), lambda n: (4, 4), "frame"),
    "jacobian": (("q",), lambda n: (6, n), "frame"),
    "jacobian_dot": (("q", "qd"), lambda n: (6, n), "frame"),
    "jdot_qdot": (("q", "qd"), lambda n: (6,), "frame"),
    "mass_matrix": (("q",), lambda n: (n, n), None),
    "coriolis_matrix": (("q", "qd"), lambda n: (n, n), None),
    "gravity": (("q",), lambda n: (n,), None),
    "nonlinear_effects": (("q", "qd"), lambda n: (n,), None),
    "inverse_dynamics": (("q", "qd", "qdd"), lambda n: (n,), "wrench"),
    "forward_dynamics": (("q", "qd", "tau"), lambda n: (n,), "wrench"),
    "regressor": (("q", "qd", "qdd"), lambda n: (n, 10 * n), None),
    "friction_torque": (("qd",), lambda n: (n,), None),
}


class _Unconvertible:
    def __array__(self, *args, **kwargs):
        raise RuntimeError("cannot convert")


# name -> (value for dof n, is it a shape/type error that must name the expected shape)
BAD_ARGS = {
    "too_short": (lambda n: np.zeros(n - 1), True),
    "too_long": (lambda n: np.zeros(n + 1), True),
    "empty": (lambda n: [], True),
    "nan": (lambda n: np.r_[np.zeros(n - 1), np.nan], False),
    "inf": (lambda n: np.r_[np.inf, np.zeros(n - 1)], False),
    "minus_inf_in_list": (lambda n: [0.0] * (n - 1) + [-math.inf], False),
    "none_in_list": (lambda n: [None] * n, True),  # an object array, not real numbers
    "string": (lambda n: "abc", True),
    "list_of_words": (lambda n: ["abc"] * n, True),
    "none": (lambda n: None, True),
    "scalar": (lambda n: 0.5, True),
    "nested_list": (lambda n: [[0.0] * n], True),
    "ragged_list": (lambda n: [[0.0], [0.0, 1.0]] + [0.0] * (n - 2), True),
    "2d_column": (lambda n: np.zeros((n, 1)), True),
    "2d_row": (lambda n: np.zeros((1, n)), True),
    "2d_square": (lambda n: np.zeros((n, n)), True),
    "dict": (lambda n: {i: 0.0 for i in range(n)}, True),
    "object_array": (lambda n: np.array([object()] * n), True),
    "huge_int": (lambda n: [10**400] * n, True),
    "unconvertible": (lambda n: _Unconvertible(), True),
}


def valid_args(r, names, seed=0):
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(r.lower), r.lower, -np.pi)
    hi = np.where(np.isfinite(r.upper), r.upper, np.pi)
    out = {}
    for a in names:
        out[a] = rng.uniform(lo, hi) if a == "q" else rng.uniform(-1.0, 1.0, r.dof)
    return out


@pytest.fixture(scope="module", params=list(ROBOTS))
def robot(request):
    return ROBOTS[request.param]()


def call(r, method, args, **kw):
    names = METHODS[method][0]
    return getattr(r, method)(*[args[a] for a in names], **kw)


@pytest.mark.parametrize("bad", list(BAD_ARGS))
@pytest.mark.parametrize("method", list(METHODS))
def test_bad_array_argument(robot, method, bad):
    names, _, _ = METHODS[method]
    make, is_shape_error = BAD_ARGS[bad]
    n = robot.dof
    for arg in names:
        args = valid_args(robot, names)
        args[arg] = make(n)
        with pytest.raises(ValueError) as info:
            call(robot, method, args)
        assert not isinstance(info.value, ex.ModelError)
        msg = str(info.value)
        assert f"argument '{arg}'" in msg, f"{method}({arg}={bad}): argument not named: {msg!r}"
        if is_shape_error:
            assert f"({n},)" in msg, f"{method}({arg}={bad}): expected shape not named: {msg!r}"
        else:
            assert "finite" in msg and ("nan" in msg.lower() or "inf" in msg), msg
            assert f"entry {n - 1}" in msg or "entry 0" in msg, msg


NOT_REAL = {
    "complex": lambda n: np.full(n, 0.1 + 2.0j),  # the imaginary part would be dropped
    "numeric_strings": lambda n: ["0.1"] * n,  # str is not a number
}


@pytest.mark.parametrize("kind", list(NOT_REAL))
def test_numeric_but_not_real_is_rejected(robot, kind):
    """Complex numbers and numeric strings are not float64; converting them silently hides bugs."""
    n = robot.dof
    accepted = []
    for method, (names, _, _) in METHODS.items():
        for arg in names:
            args = valid_args(robot, names)
            args[arg] = NOT_REAL[kind](n)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    call(robot, method, args)
                except ValueError as e:
                    assert f"argument '{arg}'" in str(e)
                else:
                    accepted.append(f"{method}({arg})")
    assert not accepted, f"{kind} input accepted instead of raising ValueError by: {', '.join(accepted)}"


@pytest.mark.parametrize("method", list(METHODS))
def test_equivalent_inputs_give_identical_results(robot, method):
    """Lists, integer arrays, non-contiguous slices, reversed views, float32 and big-endian
    arrays are converted; results equal those of a contiguous float64 copy."""
    names, shape, _ = METHODS[method]
    n = robot.dof
    args = valid_args(robot, names, seed=1)
    # integer-valued reference inputs (so int arrays are exact)
    int_args = {a: np.round(v * 2).astype(np.int64) for a, v in args.items()}
    ref = call(robot, method, {a: v.astype(np.float64) for a, v in int_args.items()})
    assert ref.shape == shape(n) and ref.dtype == np.float64
    for conv in (np.asarray, lambda v: [int(x) for x in v], lambda v: v.astype(np.int32)):
        np.testing.assert_array_equal(call(robot, method, {a: conv(v) for a, v in int_args.items()}), ref)

    ref = call(robot, method, args)
    as_list = {a: v.tolist() for a, v in args.items()}
    np.testing.assert_array_equal(call(robot, method, as_list), ref)
    tuples = {a: tuple(v.tolist()) for a, v in args.items()}
    np.testing.assert_array_equal(call(robot, method, tuples), ref)

    strided = {}
    for a, v in args.items():
        big = np.zeros((len(v), 3))
        big[:, 1] = v
        strided[a] = big[:, 1]
        assert not strided[a].flags.c_contiguous
    np.testing.assert_array_equal(call(robot, method, strided), ref)
    every_other = {a: np.repeat(v, 2)[::2] for a, v in args.items()}
    np.testing.assert_array_equal(call(robot, method, every_other), ref)
    reversed_view = {a: v[::-1].copy()[::-1] for a, v in args.items()}
    np.testing.assert_array_equal(call(robot, method, reversed_view), ref)
    big_endian = {a: v.astype(">f8") for a, v in args.items()}
    np.testing.assert_array_equal(call(robot, method, big_endian), ref)
    readonly = {}
    for a, v in args.items():
        w = v.copy()
        w.setflags(write=False)
        readonly[a] = w
    np.testing.assert_array_equal(call(robot, method, readonly), ref)
    f32 = {a: v.astype(np.float32) for a, v in args.items()}
    np.testing.assert_allclose(
        call(robot, method, f32),
        call(robot, method, {a: v.astype(np.float32).astype(np.float64) for a, v in args.items()}),
    )
    # inputs are not modified
    before = {a: v.copy() for a, v in args.items()}
    call(robot, method, args)
    for a in args:
        np.testing.assert_array_equal(args[a], before[a])


@pytest.mark.parametrize("method", list(METHODS))
def test_error_leaves_robot_usable(robot, method):
    """A failed call must not leave stale state in the per-robot buffers."""
    names, _, _ = METHODS[method]
    args = valid_args(robot, names, seed=2)
    ref = call(robot, method, args)
    for arg in names:
        for bad in (np.zeros(robot.dof + 3), np.full(robot.dof, np.nan), "x"):
            broken = dict(args)
            broken[arg] = bad
            with pytest.raises(ValueError):
                call(robot, method, broken)
            np.testing.assert_array_equal(call(robot, method, args), ref)


FRAME_METHODS = [m for m, spec in METHODS.items() if spec[2] == "frame"]
WRENCH_METHODS = [m for m, spec in METHODS.items() if spec[2] == "wrench"]


@pytest.mark.parametrize("method", FRAME_METHODS)
def test_frame_argument(robot, method):
    names, shape, _ = METHODS[method]
    args = valid_args(robot, names)
    for frame in robot.frame_names:
        out = call(robot, method, args, frame=frame)
        assert out.shape == shape(robot.dof) and np.all(np.isfinite(out))
    np.testing.assert_array_equal(call(robot, method, args), call(robot, method, args, frame=robot.end_effector))
    with pytest.raises(ValueError) as info:
        call(robot, method, args, frame="no_such_frame")
    assert "'no_such_frame'" in str(info.value)
    assert robot.frame_names[0] in str(info.value)  # lists the available frames
    for frame in ("", " " + robot.end_effector, robot.end_effector.upper()):
        with pytest.raises(ValueError):
            call(robot, method, args, frame=frame)
    with pytest.raises((TypeError, ValueError)) as info:
        call(robot, method, args, frame=3)
    assert "frame" in str(info.value)


BAD_WRENCHES = {
    "short": [0.0] * 5,
    "long": [0.0] * 7,
    "empty": [],
    "nan": [0.0, 0.0, math.nan, 0.0, 0.0, 0.0],
    "inf": [math.inf] + [0.0] * 5,
    "string": "wrench",
    "2d": np.zeros((6, 1)),
    "nested": [[0.0] * 6],
    "none_in_list": [None] * 6,
}


@pytest.mark.parametrize("bad", list(BAD_WRENCHES))
@pytest.mark.parametrize("method", WRENCH_METHODS)
def test_bad_wrench(robot, method, bad):
    names, _, _ = METHODS[method]
    args = valid_args(robot, names)
    with pytest.raises(ValueError) as info:
        call(robot, method, args, wrench=BAD_WRENCHES[bad])
    msg = str(info.value)
    assert "argument 'wrench'" in msg, msg
    if bad not in ("nan", "inf"):
        assert "(6,)" in msg, msg


@pytest.mark.parametrize("method", WRENCH_METHODS)
def test_wrench_and_frame(robot, method):
    names, shape, _ = METHODS[method]
    args = valid_args(robot, names)
    w = np.array([1.0, -2.0, 0.5, 0.1, 0.0, -0.3])
    ref = call(robot, method, args, wrench=w)
    assert ref.shape == shape(robot.dof) and np.all(np.isfinite(ref))
    np.testing.assert_array_equal(call(robot, method, args, wrench=w.tolist()), ref)
    np.testing.assert_array_equal(call(robot, method, args, wrench=np.repeat(w, 2)[::2]), ref)
    np.testing.assert_array_equal(call(robot, method, args, wrench=w, frame=robot.end_effector), ref)
    np.testing.assert_array_equal(call(robot, method, args, wrench=np.zeros(6, dtype=int)), call(robot, method, args))
    for frame in robot.frame_names:
        assert np.all(np.isfinite(call(robot, method, args, wrench=w, frame=frame)))
    with pytest.raises(ValueError) as info:
        call(robot, method, args, wrench=w, frame="no_such_frame")
    assert "'no_such_frame'" in str(info.value)
    with pytest.raises(ValueError) as info:
        call(robot, method, args, frame=robot.end_effector)
    assert "'frame'" in str(info.value) and "'wrench'" in str(info.value)
    with pytest.raises(ValueError) as info:
        call(robot, method, args, frame="no_such_frame")
    assert "frame" in str(info.value)


def test_builtin_unknown_name():
    with pytest.raises(ValueError) as info:
        ex.Robot.builtin("no_such_robot")
    assert "no_such_robot" in str(info.value) and "pam4" in str(info.value)


# --------------------------------------------------------------------------
# 4a. Fuzzing the parser with random text
# --------------------------------------------------------------------------


def parse_or_model_error(text, source="fuzz.urdf"):
    """The only acceptable outcomes: a Robot, or a ModelError naming the source."""
    try:
        r = ex.Robot.from_urdf_string(text, source=source)
    except ex.ModelError as e:
        assert str(e).startswith(f"{source}:"), str(e)
        return None
    assert isinstance(r, ex.Robot) and r.dof >= 1
    return r


@FUZZ
@given(st.binary(max_size=2000), st.sampled_from(["latin-1", "utf-8"]))
def test_fuzz_random_bytes(data, encoding):
    parse_or_model_error(data.decode(encoding, errors="replace"))


@FUZZ
@given(st.text(max_size=2000))
def test_fuzz_random_text(text):
    parse_or_model_error(text)


URDF_TOKENS = [
    "<robot",
    "</robot>",
    "<link",
    "</link>",
    "<joint",
    "</joint>",
    "<inertial>",
    "</inertial>",
    "<mass",
    "<inertia",
    "<origin",
    "<axis",
    "<limit",
    "<dynamics",
    "<parent",
    "<child",
    "<exorehab",
    "</exorehab>",
    "<drive",
    ">",
    "/>",
    " ",
    'name="a"',
    'name="b"',
    'name="j"',
    'link="a"',
    'link="b"',
    'type="revolute"',
    'type="continuous"',
    'type="fixed"',
    'type="prismatic"',
    'xyz="0 0 1"',
    'xyz="1 0"',
    'rpy="0 0 0"',
    'value="1"',
    'value="-1"',
    'value="nan"',
    'ixx="1" iyy="1" izz="1"',
    'ixx="1" iyy="1" izz="5"',
    'lower="-1" upper="1" effort="1" velocity="1"',
    'lower="1" upper="-1"',
    'joint="j"',
    'gear_ratio="x"',
    'end_effector="b"',
    "<!--",
    "-->",
    "&amp;",
    "&bogus;",
    "<![CDATA[",
    "]]>",
    '"',
    "=",
]


@FUZZ
@given(st.lists(st.sampled_from(URDF_TOKENS), max_size=80))
def test_fuzz_token_soup(tokens):
    parse_or_model_error("".join(tokens))


PAM4_TEXT = (MODELS / "pam4.urdf").read_text()


@FUZZ
@given(st.data())
def test_fuzz_mutated_builtin_urdf(data):
    """Random splices of a real URDF: delete, insert or duplicate a span."""
    text = PAM4_TEXT
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(text)))
        j = data.draw(st.integers(i, min(len(text), i + 200)))
        op = data.draw(st.sampled_from(["delete", "insert", "duplicate", "replace"]))
        if op == "delete":
            text = text[:i] + text[j:]
        elif op == "insert":
            text = text[:i] + data.draw(st.text(max_size=20)) + text[i:]
        elif op == "duplicate":
            text = text[:j] + text[i:j] + text[j:]
        else:
            text = text[:i] + data.draw(st.sampled_from(["nan", "-1", "0", "1e308", "x", '"', "<", ">"])) + text[j:]
    r = parse_or_model_error(text)
    event("accepted" if r is not None else "rejected")
    if r is not None:
        check_finite_symmetric(r.mass_matrix(np.zeros(r.dof)), r.dof)


# --------------------------------------------------------------------------
# 4b. Structured fuzzing: random URDF trees
# --------------------------------------------------------------------------

BAD_NUMBERS = ["nan", "inf", "-inf"]


def fmt(v):
    return v if isinstance(v, str) else repr(float(v))


def vec(vals):
    return " ".join(fmt(v) for v in vals)


@st.composite
def maybe_bad_vector(draw, elements, clean):
    """(text, valid): three numbers, sometimes (unless clean) one non-finite."""
    vals = draw(st.lists(elements, min_size=3, max_size=3))
    if not clean and draw(st.integers(0, 4)) == 0:
        vals[draw(st.integers(0, 2))] = draw(st.sampled_from(BAD_NUMBERS))
        return vec(vals), False
    return vec(vals), True


@st.composite
def axis_strategy(draw, clean):
    kind = 9 if clean else draw(st.integers(0, 4))
    if kind == 0:
        return "0 0 0", False
    if kind == 1:
        return vec([0.0, draw(st.sampled_from(BAD_NUMBERS)), 1.0]), False
    component = st.one_of(st.just(0.0), st.floats(0.1, 1.0), st.floats(-1.0, -0.1))
    vals = draw(st.lists(component, min_size=3, max_size=3))
    if all(x == 0.0 for x in vals):
        vals[draw(st.integers(0, 2))] = 1.0
    return vec(vals), True


@st.composite
def inertial_strategy(draw, clean):
    """(element or None, valid)."""
    kinds = ["none", "good", "good", "good", "point", "massless"]
    if not clean:
        kinds += ["neg_mass", "mass0", "notpd", "triangle", "nan"]
    kind = draw(st.sampled_from(kinds))
    if kind == "none":
        return None, True
    el = ET.Element("inertial")
    com, com_ok = draw(maybe_bad_vector(st.floats(-0.5, 0.5), clean))
    rpy = vec(draw(st.lists(st.floats(-math.pi, math.pi), min_size=3, max_size=3)))
    ET.SubElement(el, "origin", xyz=com, rpy=rpy)
    a, b = draw(st.floats(0.01, 1.0)), draw(st.floats(0.01, 1.0))
    lo, hi = abs(a - b), a + b
    c = draw(st.floats(lo + 0.05 * hi, hi - 0.05 * hi)) if hi - lo > 0.1 * hi else (lo + hi) / 2
    mass, moments, off, valid = draw(st.floats(0.01, 10.0)), [a, b, c], [0.0, 0.0, 0.0], com_ok
    if kind == "point":
        moments = [0.0, 0.0, 0.0]
    elif kind == "massless":
        mass, moments = 0.0, [0.0, 0.0, 0.0]
    elif kind == "neg_mass":
        mass, valid = -draw(st.floats(0.01, 10.0)), False
    elif kind == "mass0":
        mass, valid = 0.0, False
    elif kind == "notpd":
        moments[draw(st.integers(0, 2))] = -draw(st.floats(0.01, 1.0))
        valid = False
    elif kind == "triangle":
        moments = [a, b, a + b + draw(st.floats(0.1, 5.0))]
        valid = False
    elif kind == "nan":
        moments[draw(st.integers(0, 2))] = draw(st.sampled_from(BAD_NUMBERS))
        valid = False
    ET.SubElement(el, "mass", value=fmt(mass))
    ixx, iyy, izz = (fmt(m) for m in moments)
    ixy, ixz, iyz = (fmt(o) for o in off)
    ET.SubElement(el, "inertia", ixx=ixx, ixy=ixy, ixz=ixz, iyy=iyy, iyz=iyz, izz=izz)
    return el, valid


@st.composite
def urdf_tree(draw):
    """(xml text, expected: True = must load, False = must fail, None = unknown, dof)."""
    n_links = draw(st.integers(1, 7))
    clean = draw(st.booleans())  # clean: only valid values (the model must load if it has a revolute joint)
    robot = ET.Element("robot", name="fuzz_robot")
    valid, dof = True, 0
    links = []
    for i in range(n_links):
        link = ET.SubElement(robot, "link", name=f"link{i}")
        el, ok = draw(inertial_strategy(clean))
        if el is not None:
            link.append(el)
        valid &= ok
        links.append(link)
    joint_names = []
    for i in range(1, n_links):
        jt = draw(st.sampled_from(["revolute", "continuous", "fixed"] + ([] if clean else ["prismatic"])))
        parent = draw(st.integers(0, i - 1))
        j = ET.SubElement(robot, "joint", name=f"joint{i}", type=jt)
        ET.SubElement(j, "parent", link=f"link{parent}")
        ET.SubElement(j, "child", link=f"link{i}")
        if draw(st.booleans()):
            xyz, ok1 = draw(maybe_bad_vector(st.floats(-1.0, 1.0), clean))
            rpy, ok2 = draw(maybe_bad_vector(st.floats(-math.pi, math.pi), clean))
            ET.SubElement(j, "origin", xyz=xyz, rpy=rpy)
            valid &= ok1 and ok2
        moving = jt in ("revolute", "continuous")
        if jt != "fixed" and draw(st.booleans()):
            axis, ok = draw(axis_strategy(clean))
            ET.SubElement(j, "axis", xyz=axis)
            valid &= ok or not moving
        limit_kinds = ["good", "good", "zero_velocity"]
        if not clean:
            limit_kinds += ["none", "swapped", "neg_velocity"]
        elif jt != "revolute":
            limit_kinds += ["none", "swapped"]  # fine for continuous and fixed joints
        limit_kind = draw(st.sampled_from(limit_kinds))
        if limit_kind != "none":
            lo, hi = sorted([draw(st.floats(-3.0, 3.0)), draw(st.floats(-3.0, 3.0))])
            vel = draw(st.floats(0.1, 10.0))
            if limit_kind == "swapped":
                lo, hi = hi + 0.5, lo
            elif limit_kind == "neg_velocity":
                vel = -vel
            elif limit_kind == "zero_velocity":
                vel = 0.0  # means "not specified": accepted
            ET.SubElement(
                j, "limit", lower=fmt(lo), upper=fmt(hi), effort=fmt(draw(st.floats(0.01, 100.0))), velocity=fmt(vel)
            )
        if jt == "revolute":
            valid &= limit_kind in ("good", "zero_velocity")
        elif jt == "continuous":
            valid &= limit_kind != "neg_velocity"
        if draw(st.booleans()):
            friction = draw(st.floats(0.0 if clean else -0.2, 1.0))
            ET.SubElement(j, "dynamics", friction=fmt(friction), damping=fmt(draw(st.floats(0.0, 1.0))))
            valid &= friction >= 0.0 or not moving
        if jt == "prismatic":
            valid = False
        dof += moving
        if moving:
            joint_names.append(f"joint{i}")
    if dof == 0:
        valid = False
    # exorehab extension
    ext_kinds = ["none", "none", "ee", "drive"] + ([] if clean else ["bad_ee", "bad_drive", "drive_nan"])
    ext_kind = draw(st.sampled_from(ext_kinds))
    if ext_kind != "none":
        ext = ET.SubElement(robot, "exorehab")
        if ext_kind == "ee":
            ext.set("end_effector", f"link{draw(st.integers(0, n_links - 1))}")
        elif ext_kind == "bad_ee":
            ext.set("end_effector", "no_such_link")
            valid = False
        elif joint_names and ext_kind == "drive":
            ET.SubElement(
                ext, "drive", joint=draw(st.sampled_from(joint_names)), gear_ratio=fmt(draw(st.floats(0.5, 200.0)))
            )
        else:
            target = draw(st.sampled_from(joint_names)) if joint_names and ext_kind == "drive_nan" else "no_such_joint"
            ET.SubElement(ext, "drive", joint=target, gear_ratio="nan" if ext_kind == "drive_nan" else "2")
            valid = False
    # shuffle the top-level element order (allowed by URDF)
    children = list(robot)
    order = draw(st.permutations(range(len(children))))
    for c in children:
        robot.remove(c)
    for k in order:
        robot.append(children[k])
    expected = valid
    # random structural mutations: the outcome is then unknown, but must be clean
    for _ in range(draw(st.sampled_from([0, 0, 0, 0, 1, 2, 3]))):
        expected = None
        elements = list(robot.iter())
        target = draw(st.sampled_from(elements))
        op = draw(st.sampled_from(["drop_attr", "drop_element", "duplicate", "set_attr", "rename_link", "swap"]))
        if op == "drop_attr" and target.attrib:
            del target.attrib[draw(st.sampled_from(sorted(target.attrib)))]
        elif op == "drop_element" and target is not robot:
            for parent in robot.iter():
                if target in list(parent):
                    parent.remove(target)
                    break
        elif op == "duplicate" and target is not robot and target in list(robot):
            robot.append(ET.fromstring(ET.tostring(target)))
        elif op == "set_attr" and target.attrib:
            key = draw(st.sampled_from(sorted(target.attrib)))
            target.set(key, draw(st.one_of(st.text(max_size=12), st.sampled_from(["", "nan", "1e400", "-0", "1 2 3"]))))
        elif op == "rename_link":
            draw(st.sampled_from(links)).set("name", draw(st.sampled_from(["link0", "link1", "ghost", ""])))
        elif op == "swap":
            joints = robot.findall("joint")
            if joints:
                j = draw(st.sampled_from(joints))
                p, c = j.find("parent"), j.find("child")
                if p is not None and c is not None:
                    p.attrib, c.attrib = c.attrib, p.attrib
    return ET.tostring(robot, encoding="unicode"), expected, dof


@FUZZ
@given(urdf_tree(), st.data())
def test_fuzz_random_urdf_trees(tree, data):
    text, expected, dof = tree
    try:
        r = ex.Robot.from_urdf_string(text, source="tree.urdf")
    except ex.ModelError as e:
        assert str(e).startswith("tree.urdf:"), str(e)
        event(f"rejected (expected {expected})")
        assert expected is not True, f"a valid URDF was rejected: {e}\n{text}"
        return
    assert expected is not False, f"an invalid URDF was accepted:\n{text}"
    event(f"accepted (expected {expected})")
    if expected:
        assert r.dof == dof
    q = np.array(data.draw(st.lists(st.floats(-math.pi, math.pi), min_size=r.dof, max_size=r.dof)))
    m = r.mass_matrix(q)
    check_finite_symmetric(m, r.dof)
    eig = np.linalg.eigvalsh(m)
    assert eig.min() >= -1e-9 * max(1.0, float(np.abs(eig).max())), f"M not positive semi-definite: {eig}"
    g = r.gravity(q)
    assert g.shape == (r.dof,) and np.all(np.isfinite(g))


# --------------------------------------------------------------------------
# 4c. Random arrays into every method
# --------------------------------------------------------------------------

ROBOT_INSTANCES = {name: make() for name, make in ROBOTS.items()}
FINITE = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
ELEMENT = st.one_of(FINITE, FINITE, FINITE, st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, 5e-324, 1e-300]))


@st.composite
def vector_for(draw, n):
    """A float vector, usually finite of length n, else of another length or with NaN/inf; list or array."""
    kind = draw(st.sampled_from(["good"] * 6 + ["length", "special"]))
    length = draw(st.integers(0, n + 3)) if kind == "length" else n
    vals = draw(st.lists(ELEMENT if kind == "special" else FINITE, min_size=length, max_size=length))
    return np.array(vals, dtype=np.float64) if draw(st.booleans()) else vals


def bad_vector(v, n):
    return len(v) != n or not all(math.isfinite(x) for x in v)


@FUZZ
@given(st.sampled_from(list(ROBOTS)), st.sampled_from(list(METHODS)), st.data())
def test_fuzz_random_arrays(robot_name, method, data):
    r = ROBOT_INSTANCES[robot_name]
    n = r.dof
    names, shape, extra = METHODS[method]
    args = {a: data.draw(vector_for(n), label=a) for a in names}
    errors = [a for a in names if bad_vector(args[a], n)]
    kw = {}
    frame_error = False
    if extra is not None and data.draw(st.booleans()):
        frame = data.draw(st.sampled_from([*r.frame_names, "no_such_frame"]), label="frame")
        kw["frame"] = frame
        frame_error = frame == "no_such_frame"
    if extra == "wrench" and data.draw(st.booleans()):
        kw["wrench"] = data.draw(vector_for(6), label="wrench")
        if bad_vector(kw["wrench"], 6):
            errors.append("wrench")
    if extra == "wrench" and "frame" in kw and "wrench" not in kw:
        frame_error = True
    try:
        out = getattr(r, method)(*[args[a] for a in names], **kw)
    except ValueError as e:
        assert not isinstance(e, ex.ModelError)
        msg = str(e)
        assert errors or frame_error, f"unexpected error for valid input: {msg}"
        event("ValueError")
        named = [f"argument '{a}'" in msg for a in errors] + ["frame" in msg] * frame_error
        assert any(named), f"message names none of the bad arguments {errors} (frame error: {frame_error}): {msg}"
        return
    assert not errors and not frame_error, f"bad input accepted: {errors}, frame_error={frame_error}"
    event("computed")
    assert out.shape == shape(n) and out.dtype == np.float64
    assert np.all(np.isfinite(out)), f"{method} returned non-finite values for finite input: {out}"
