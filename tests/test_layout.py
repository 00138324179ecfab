"""Named vector layouts (planning/layout.py) and the layouts of the landing NLP."""

import casadi as ca
import numpy as np
import pytest

from paraswarm.models import KinematicModel
from paraswarm.planning.landing import (
    LANDING_PARAMETERS,
    REACH_SMOOTHING_M,
    LandingOCP,
    LandingProblem,
    LandingSettings,
)
from paraswarm.planning.layout import VectorLayout

BLOCKS = [("T", ()), ("X", (7, 4)), ("U", (3,)), ("empty", (0,)), ("cube", (2, 3, 2)), ("s", 5)]


def _covers_once(layout: VectorLayout) -> None:
    """The blocks' slices tile ``range(layout.size)``: each entry in exactly one block."""
    hits = np.zeros(layout.size, dtype=int)
    for block in layout:
        hits[block.slice] += 1
        assert block.stop - block.start == block.size == int(np.prod(block.shape))
    np.testing.assert_array_equal(hits, 1)
    assert sum(b.size for b in layout) == layout.size
    starts = [b.start for b in layout]
    assert starts == sorted(starts)


def _unique(layout: VectorLayout) -> None:
    assert len(set(layout.names)) == len(layout.names) == len(layout.blocks)


# ----------------------------------------------------------------- the class
def test_pack_unpack_round_trip(rng):
    lay = VectorLayout(BLOCKS)
    values = {b.name: rng.normal(size=b.shape) for b in lay}
    values["T"] = 12.5
    v = lay.pack(values)
    assert v.shape == (lay.size,) and lay.size == 1 + 28 + 3 + 0 + 12 + 5
    back = lay.unpack(v)
    assert list(back) == list(lay.names)
    assert isinstance(back["T"], float) and back["T"] == 12.5
    for name in lay.names:
        np.testing.assert_array_equal(back[name], values[name])
        assert np.shape(back[name]) == lay[name].shape
    np.testing.assert_array_equal(lay.pack(back), v)  # and back again, bit for bit
    # C order: X[i, j] is entry start + 4 i + j
    assert v[lay.slice("X")][4 * 5 + 2] == values["X"][5, 2]


def test_slices_cover_the_vector_exactly_once_and_names_are_unique():
    lay = VectorLayout(BLOCKS)
    _covers_once(lay)
    _unique(lay)
    with pytest.raises(ValueError, match="given twice"):
        VectorLayout([("a", 2), ("b", ()), ("a", 1)])


def test_pack_fills_broadcasts_and_checks_sizes():
    lay = VectorLayout(BLOCKS)
    v = lay.pack(U=-1.0, fill=np.inf)
    assert np.all(v[lay.slice("U")] == -1.0) and np.all(np.isinf(np.delete(v, lay.indices("U"))))
    v = lay.pack({"X": np.arange(28.0)}, s=2.0)
    np.testing.assert_array_equal(v[lay.slice("X")], np.arange(28.0))
    np.testing.assert_array_equal(v[lay.slice("s")], 2.0)
    assert v[lay.index("T")] == 0.0
    with pytest.raises(ValueError, match="takes 3 values"):
        lay.pack(U=[1.0, 2.0])
    with pytest.raises(KeyError, match="no block 'V'"):
        lay.pack(V=1.0)
    with pytest.raises(ValueError, match="entries"):
        lay.unpack(np.zeros(lay.size + 1))


def test_lookup_index_span_and_extend():
    lay = VectorLayout(BLOCKS)
    assert lay.index("T") == 0 and lay["X"].start == 1 and lay.slice("U") == slice(29, 32)
    assert lay.indices("U") == (29, 30, 31)
    assert lay.span("X", "U") == slice(1, 32)
    assert "cube" in lay and "nope" not in lay
    with pytest.raises(ValueError, match="not a scalar"):
        lay.index("X")
    with pytest.raises(ValueError, match="comes before"):
        lay.span("U", "X")
    longer = lay.extend([("tail", (2, 2))])
    assert longer.names == (*lay.names, "tail") and longer.size == lay.size + 4
    assert all(longer[b.name] == b for b in lay)  # the same leading blocks: a prefix
    _covers_once(longer)
    with pytest.raises(ValueError, match="given twice"):
        lay.extend([("T", ())])


def test_vertcat_orders_casadi_blocks_like_pack():
    lay = VectorLayout([("T", ()), ("X", (3, 2)), ("U", (2,))])
    T, X, U = ca.MX.sym("T"), ca.MX.sym("X", 2, 3), ca.MX.sym("U", 2)  # X: (state, node) like the OCP
    w = lay.vertcat(T=T, X=X, U=U)
    assert w.numel() == lay.size
    f = ca.Function("f", [T, X, U], [w])
    Xv = np.arange(6.0).reshape(2, 3)
    got = np.asarray(f(1.0, Xv, [7.0, 8.0])).ravel()
    np.testing.assert_array_equal(got, lay.pack(T=1.0, X=Xv.T, U=[7.0, 8.0]))  # node by node
    with pytest.raises(ValueError, match="expected blocks"):
        lay.vertcat(T=T, X=X)
    with pytest.raises(ValueError, match="takes 2 entries"):
        lay.vertcat(T=T, X=X, U=ca.MX.sym("U", 3))


# ------------------------------------------------------- the landing NLP's layouts
OCP_CASES = [(0, {}), (1, {}), (3, {}),
             (1, {"avoidance_form": "ball"}), (1, {"avoidance_elastic_weight": 0.0}), (0, {"reach_weight": 0.03}),
             (2, {"reach_weight": 0.03})]


@pytest.fixture(scope="module", params=OCP_CASES, ids=lambda c: f"{c[0]}-{'-'.join(map(str, c[1].values()))}")
def ocp(request):
    n, kw = request.param
    return LandingOCP(LandingSettings(elements=6, **kw), n_obstacles=n)


def test_ocp_layouts_cover_the_nlp_exactly_once(ocp):
    nlp = ocp.nlp
    for lay, expr in ((ocp.w_layout, nlp["x"]), (ocp.p_layout, nlp["p"]), (ocp.g_layout, nlp["g"])):
        _covers_once(lay)
        _unique(lay)
        assert lay.size == expr.numel()
    assert (ocp.n_w, ocp.n_g) == (ocp.w_layout.size, ocp.g_layout.size)
    # the eq. 11 blocks lead; eq. 25's follow
    for full, base in ((ocp.w_layout, ocp.landing_w_layout), (ocp.p_layout, LANDING_PARAMETERS),
                       (ocp.g_layout, ocp.landing_g_layout)):
        assert full.names[:len(base.names)] == base.names
        assert all(full[b.name] == b for b in base)
    K, d = ocp.settings.elements, ocp.settings.degree
    assert ocp.w_layout["X"].shape == (K * d + 1, 4) and ocp.g_layout["collocation"].shape == (K, d, 4)
    reach = ("reach_excess", "reach_slack") if ocp.settings.reach_weight > 0 else ()
    assert ocp.landing_w_layout.names == ("T", "X", "U", "p", "n") + reach
    if reach:  # one row, one shortfall and one slack per inner element boundary
        assert ocp.g_layout["reach"].size == ocp.w_layout["reach_excess"].size == ocp.w_layout["reach_slack"].size \
            == K - 1
    obs = ocp.obstacles
    if obs is None:
        assert ocp.w_layout.names == ocp.landing_w_layout.names and "separation" not in ocp.g_layout
    else:
        assert ocp.p_layout["obstacles"].size == obs.parameters.size
        assert ocp.g_layout["separation"].size == obs.n_rows == obs.n_obstacles * ocp.checks.size
        assert ("elastic" in ocp.w_layout) == ("buffer" in ocp.w_layout) == obs.elastic
        if obs.elastic:
            assert ocp.w_layout["buffer"].size == obs.n_rows
        _covers_once(obs.parameters)
        _unique(obs.parameters)


def test_constraint_blocks_are_the_named_conditions(ocp):
    """At a vector with given node states and zero slacks, ``initial`` is ``x(0) - x_init``
    and the terminal blocks are the end's miss; theta enters ``terminal_xy`` as -I, and
    otherwise only the reach rows, as the unit direction from the drifted node to it."""
    km = KinematicModel(v_h=16.0, v_d=10.0, psi_dot_max=0.07)
    problem = LandingProblem(x0=(10.0, -20.0, 600.0, 0.3), model=km, target=(50.0, 70.0), z_f=5.0, psi_f=3.0)
    rng = np.random.default_rng(3)
    X = rng.normal(size=ocp.w_layout["X"].shape) * 100.0
    w = ocp.w_layout.pack(T=55.0, X=X, U=0.01)
    P = ocp.p_layout.pack(LANDING_PARAMETERS.unpack(problem.parameters(3.5)))
    g = np.asarray(ca.Function("g", [ocp.nlp["x"], ocp.nlp["p"]], [ocp.nlp["g"]])(w, P)).ravel()
    parts = ocp.g_layout.unpack(g)
    np.testing.assert_allclose(parts["initial"], X[0] - np.array(problem.x0), rtol=1e-14)
    np.testing.assert_allclose(parts["terminal_xy"], X[-1, :2] - np.array(problem.target), rtol=1e-14)
    assert parts["terminal_h"] == pytest.approx(X[-1, 2] - 5.0, rel=1e-14)
    assert parts["terminal_psi"] == pytest.approx(X[-1, 3] - 3.5, rel=1e-14)
    J = ca.Function("J", [ocp.nlp["x"], ocp.nlp["p"]],
                    [ca.jacobian(ocp.nlp["g"], ocp.nlp["p"])[:, ocp.p_layout.slice("theta")]])(w, P)
    expected = np.zeros((ocp.n_g, 2))
    expected[ocp.g_layout.slice("terminal_xy")] = -np.eye(2)
    J = np.asarray(J)
    if "reach" in ocp.g_layout:
        rows = ocp.g_layout.slice("reach")
        left = (X[ocp.reach_nodes, 2] - 5.0) / km.v_d
        D = np.asarray(problem.target)[None, :] - X[ocp.reach_nodes, :2]  # no wind: no drift
        eps = REACH_SMOOTHING_M
        expected[rows] = D / np.sqrt(np.sum(D ** 2, axis=1) + eps ** 2)[:, None]
        np.testing.assert_allclose(parts["reach"], np.sqrt(np.sum(D ** 2, axis=1) + eps ** 2) - km.v_h * left,
                                   rtol=1e-12)
        np.testing.assert_allclose(J, expected, rtol=1e-12, atol=1e-15)
    else:
        np.testing.assert_array_equal(J, expected)


def test_problem_parameters_are_named():
    km = KinematicModel(v_h=16.0, v_d=10.0, psi_dot_max=0.07, w_x=-3.0)
    problem = LandingProblem(x0=(1.0, 2.0, 300.0, 0.5), model=km, target=(4.0, 5.0), z_f=7.0)
    P = LANDING_PARAMETERS.unpack(problem.parameters(9.0))
    np.testing.assert_array_equal(P["theta"], [4.0, 5.0])
    np.testing.assert_array_equal(P["x0"], problem.x0)
    np.testing.assert_array_equal(P["kin"], km.theta)
    assert (P["z_f"], P["psi_f"]) == (7.0, 9.0)
    _covers_once(LANDING_PARAMETERS)
    _unique(LANDING_PARAMETERS)


def test_primal_vectors_of_the_family_fit_by_their_eq11_blocks():
    small, big = LandingOCP(LandingSettings(elements=6)), LandingOCP(LandingSettings(elements=6), n_obstacles=2)
    v = np.arange(float(small.n_w))
    fitted = big.fit(v)
    assert fitted.size == big.n_w
    np.testing.assert_array_equal(fitted[big.landing_w_layout.span("T", "n")], v)
    np.testing.assert_array_equal(fitted[big.w_layout.span("elastic", "buffer")], 0.0)
    np.testing.assert_array_equal(small.fit(fitted), v)  # and back: the leading blocks
    parts = big.unpack(fitted)
    assert parts["T"] == 0.0 and parts["X"].shape == (big.n_nodes, 4)
