"""The shape language: parsing, checking, the error corpus, the Python API and property tests."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from clbox.codegen import emit_shapes
from clbox.dsl import compile_shape, shape_to_text
from clbox.errors import DslError
from clbox.ir import Const, Param, structure_hash
from clbox.sampling import device_rho, random_directions
from clbox.shapes import all_names, ball, cube, rotate
from clbox.shapes.reference import rho_reference


def test_parse_and_resolve_basic():
    c = compile_shape("rotate(cube(2.5), y=$spin)", 3)
    assert c.shape.kind == "rotate"
    assert c.shape.children[0].kind == "cube"
    assert c.shape.children[0].args == (Const(2.5),)
    assert c.shape.args[1] == Param("spin")
    assert c.params == {"spin"}


def test_lets_comments_and_units():
    text = """# a .shape file
let h = 2.5            # half-side
let spin = 90deg
let s = rotate(cube(h), y = 0.5rad + spin)
s | sphere(h * 1.1)
"""
    c = compile_shape(text, 3)
    rot = c.shape.children[0]
    assert rot.args[1].value == pytest.approx(math.degrees(0.5) + 90)
    assert c.shape.children[1].args[0].value == pytest.approx(2.75)


def test_precedence():
    # -(2^2) + 10 - 6 = 0 -> out of range; a literal argument is checked at compile time
    with pytest.raises(DslError, match="r must be > 0, got 0"):
        compile_shape("ball(-2^2 + 10 - 3*2)", 2)
    c = compile_shape("ball(2^3^0 * 3 - 1)", 2)  # 2^(3^0) = 2
    assert c.shape.args[0].value == 5


def test_bare_shape_names_use_defaults():
    c = compile_shape("sphere & tetrahedron", 3)
    assert [k.kind for k in c.shape.children] == ["ball", "tetrahedron"]


def test_union_flattens():
    c = compile_shape("cube(1) | ball(1.2) | cross(1.5)", 3)
    assert c.shape.kind == "union" and len(c.shape.children) == 3


def test_python_api_builds_same_ir():
    a = compile_shape(rotate(cube(1), y="$spin") | ball(1.2), 3)
    b = compile_shape("rotate(cube(1), y=$spin) | ball(1.2)", 3)
    assert a.shape == b.shape


def test_parsed_form_round_trips():
    text = "blend(sphere(2), rotate(cube($h), x=10, z=-5), 0.25) & octahedron(3)"
    c = compile_shape(text, 3)
    again = compile_shape(shape_to_text(c.shape, 3), 3)
    assert again.shape == c.shape


def test_structure_hash_ignores_values():
    a = compile_shape("rotate(cube(1), y=10)", 3).shape
    b = compile_shape("rotate(cube(2), y=$s)", 3).shape
    c = compile_shape("rotate(ball(2), y=$s)", 3).shape
    assert structure_hash(a) == structure_hash(b) != structure_hash(c)


def test_no_value_reaches_the_source():
    c = compile_shape("rotate(cube(2.123456), y=33.5) | ball(7.777)", 3)
    src = emit_shapes({"main": c}, 3).source
    for text in ("2.123456", "33.5", "7.777"):
        assert text not in src


def test_hostile_names_never_reach_the_source():
    from clbox.span import Source

    c = compile_shape(Source("cube(1)", 'evil"\n#include </etc/passwd>'), 3)
    src = emit_shapes({"main": c}, 3).source
    line_directives = [ln for ln in src.splitlines() if ln.startswith("#line")]
    assert line_directives and all(ln.count('"') == 2 and "<" not in ln for ln in line_directives)
    assert "#include </etc" not in src


# ---- the error corpus: input, dimension, exact message (first line) -------------------------------
ERRORS = [
    ("octahedorn(1)", 3, "<expr>:1:1: unknown shape or function 'octahedorn' (did you mean octahedron?)"),
    ("cube(1, 2)", 3, "<expr>:1:9: cube takes at most 1 positional argument: cube(h = 1 in (0, inf))"),
    ("cube(side=1)", 3, "<expr>:1:6: cube has no argument 'side'; it takes cube(h = 1 in (0, inf))"),
    ("rotate(cube(1), yy=3)", 3, "<expr>:1:17: rotate has no argument 'yy' (did you mean y?); it takes "
                                 "rotate(s, x = 0, y = 0, z = 0)"),
    ("union(cube(1), circle(1))", 3, "<expr>:1:16: circle is a 2D shape, but this scene is 3D"),
    ("cube(-1)", 3, "<expr>:1:6: cube: h must be > 0, got -1"),
    ("polygon(2, 1)", 2, "<expr>:1:9: polygon: n must be >= 3, got 2"),
    ("polygon(4.5, 1)", 2, "<expr>:1:9: polygon: n must be a whole number, got 4.5"),
    ("cube($h) | ball(1)", 3, None),  # unbound only when values are bound: see test below
    ("cube(1", 3, "<expr>:1:7: unexpected end of input; expected ')', ',' or '|'"),
    ("cube(1) +", 3, "<expr>:1:10: unexpected end of input; expected '(', '+', '-', a $parameter, a name or a number"),
    ("cube(1) @ 2", 3, "<expr>:1:9: unexpected character '@'"),
    ("cube(1) | 2", 3, "<expr>:1:11: '|' (union) combines shapes, but this is a number"),
    ("cube(1) + 2", 3, "<expr>:1:1: '+' needs a number here, but this is a shape"),
    ("2 * 3", 3, "<expr>:1:1: a shape expression must end in a shape, not a number (e.g. cube(1))"),
    ("cube(ball(1))", 3, "<expr>:1:6: cube's h is a number, but this is a shape"),
    ("rotate(2, x=1)", 3, "<expr>:1:8: rotate's s must be a shape, but this is a number"),
    ("sin(1, 2)", 3, "<expr>:1:1: sin takes 1 argument, got 2"),
    ("cube(1/0)", 3, "<expr>:1:6: this arithmetic gives inf (division by zero or overflow)"),
    ("cube(x)", 3, "<expr>:1:6: the coordinate 'x' can only be used inside gauge(...)"),
    ("gauge(abs(x) + abs(w))", 3, "<expr>:1:20: 'w' is not a coordinate in 3D (use x, y, z)"),
    ("let cube = 2 ball(1)", 3, "<expr>:1:5: 'cube' is a built-in name and cannot be rebound with let"),
    ("blend(ball(1), cube(1), 2)", 3, "<expr>:1:25: blend: t must be <= 1, got 2"),
    ("union(cube(1))", 3, "<expr>:1:1: union combines two or more shapes, got 1"),
    ("cube(h=1, h=2)", 3, "<expr>:1:11: cube got 'h' twice"),
    ("hypercube(1)", 3, "<expr>:1:1: hypercube is a 4D shape, but this scene is 3D"),
    ("", 3, "<expr>:1:1: empty shape expression: write a shape such as cube(1)"),
    ("cube(1) ^ 2", 3, "<expr>:1:1: '^' needs a number here, but this is a shape"),
    ("foo", 3, "<expr>:1:1: unknown name 'foo'"),
    ("ball(sinn(30))", 3, "<expr>:1:6: unknown shape or function 'sinn' (did you mean sin?)"),
]


@pytest.mark.parametrize("text,dim,message", [e for e in ERRORS if e[2]])
def test_error_corpus(text, dim, message):
    with pytest.raises(DslError) as info:
        compile_shape(text, dim)
    first = str(info.value).splitlines()[0]
    assert first == message
    # the caret sits under the reported column
    line, col = map(int, first.split(":")[1:3])
    caret_line = str(info.value).splitlines()[2]
    assert caret_line.index("^") - 2 == col - 1


def test_unbound_and_out_of_range_params_at_bind_time():
    c = compile_shape("cube($h) | ball(1)", 3)
    layout = emit_shapes({"m": c}, 3).layout
    with pytest.raises(DslError, match=r"\$h has no value: set it in the scene's \[params\]"):
        layout.values({})
    with pytest.raises(DslError, match=r"cube: h must be > 0, got -2 \(from \$h = -2\)"):
        layout.values({"h": -2})
    assert layout.values({"h": 2})[0] == 2


def test_gauge_checks_positivity_and_homogeneity():
    bad = compile_shape("gauge(x + 2)", 3)
    with pytest.raises(DslError, match="homogeneous of degree 1|positive"):
        emit_shapes({"m": bad}, 3).layout.values({})
    neg = compile_shape("gauge(x)", 3)
    with pytest.raises(DslError, match="positive in every direction"):
        emit_shapes({"m": neg}, 3).layout.values({})
    ok = compile_shape("gauge(sqrt(x^2 + y^2 + z^2) / $r)", 3)
    u = random_directions(500, 3, 2)
    np.testing.assert_allclose(device_rho(ok, u, {"r": 2.5}, double=True), 2.5, rtol=1e-12)


# ---- property tests ---------------------------------------------------------------------------
_LEAVES = {
    2: ["circle({a})", "square({a})", "ellipse({a}, {b})", "polygon(5, {a})", "pnorm({a}, {p})"],
    3: ["sphere({a})", "cube({a})", "octahedron({a})", "box({a}, {b}, {a})", "pnorm({a}, {p})", "cross({b})"],
    4: ["hypersphere({a})", "hypercube({a})", "cell16({b})", "pnorm({a}, {p})"],
}
_ROT = {2: "rotate({s}, {t})", 3: "rotate({s}, x={t}, y={t2}, z={t})", 4: "rotate({s}, xw={t}, yz={t2})"}


def _shapes(dim):
    num = st.floats(0.3, 4.0).map(lambda v: f"{v:.4f}")
    ang = st.floats(-180, 180).map(lambda v: f"{v:.3f}")
    pexp = st.floats(0.6, 40).map(lambda v: f"{v:.3f}")
    leaf = st.builds(lambda tpl, a, b, p: tpl.format(a=a, b=b, p=p), st.sampled_from(_LEAVES[dim]), num, num, pexp)

    def extend(children):
        return st.one_of(
            st.builds(lambda a, b: f"({a} | {b})", children, children),
            st.builds(lambda a, b: f"({a} & {b})", children, children),
            st.builds(lambda a, b, t: f"blend({a}, {b}, {t:.3f})", children, children, st.floats(0, 1)),
            st.builds(lambda s, k: f"scale({s}, {k})", children, num),
            st.builds(lambda s, t, t2: _ROT[dim].format(s=s, t=t, t2=t2), children, ang, ang),
        )

    return st.recursive(leaf, extend, max_leaves=4)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_random_expressions_compile_and_are_finite_positive(data):
    dim = data.draw(st.sampled_from([2, 3, 4]))
    text = data.draw(_shapes(dim))
    c = compile_shape(text, dim)
    u = random_directions(2000, dim, 7)
    u[:dim] = np.eye(dim)
    u[dim] = 0.0  # the zero vector
    got = device_rho(c, u)
    assert np.all(np.isfinite(got)) and np.all(got > 0), text
    ref = rho_reference(c.shape, dim, u)
    np.testing.assert_allclose(got, ref, rtol=2e-5, err_msg=text)


_ALPHABET = st.sampled_from(list("()|&+-*/^,=$.#;\n 0123456789e") + ["cube", "ball", "let ", "x", "rotate",
                                                                      "sphere", "deg", "rad", "gauge", "pi"])


@settings(max_examples=400, deadline=None)
@given(tokens=st.lists(_ALPHABET, max_size=25), dim=st.sampled_from([2, 3, 4]))
def test_random_token_streams_raise_only_dsl_errors(tokens, dim):
    text = "".join(tokens)
    try:
        c = compile_shape(text, dim)
    except DslError as err:
        assert err.span is None or err.span.line >= 1
        return
    # accepted: binding values may still reject it, but only with a DslError
    try:
        emit_shapes({"m": c}, dim).layout.values({p: 1.0 for p in c.params})
    except DslError:
        pass


@settings(max_examples=300, deadline=None)
@given(text=st.text(max_size=40))
def test_random_unicode_raises_only_dsl_errors(text):
    try:
        compile_shape(text, 3)
    except DslError:
        pass


def test_every_registered_name_is_documented():
    from clbox.shapes import lookup

    for name in all_names():
        prim, dims = lookup(name)
        assert prim.doc, name
        assert dims
