"""RBF network forward pass and the Eqs. 41-42 update; model file round trip and errors."""
import json
import math

import pytest
from hypothesis import given, settings, strategies as st

from companion.control.frbfnn import RbfNetwork, default_centres, fractional_power
from companion.control.model_file import ModelFileError, load_model, save_model

SCALE = (0.5, 2.0, 20.0, 125.6)


def net(**kw):
    args = dict(centres=default_centres(10, 4), input_scale=SCALE, width=1.0)
    args.update(kw)
    return RbfNetwork(**args)


def test_default_centres_deterministic_in_box():
    c = default_centres(10, 4)
    assert c == default_centres(10, 4) and len(c) == 10
    assert all(-1.0 <= v <= 1.0 for row in c for v in row)
    assert len({tuple(r) for r in c}) == 10
    assert c[0] == pytest.approx([0.0, -1 / 3, -3 / 5, -5 / 7])     # Halton point 1 in bases 2,3,5,7


def test_gaussian_forward_hand_computed():
    n = RbfNetwork([[0, 0, 0, 0], [1, 0, 0, 0]], (1, 1, 1, 1), width=2.0, weights=[2.0, -1.0], bias=0.5)
    x = (1.0, 1.0, 0.0, 0.0)
    # |x-c0|^2 = 2, |x-c1|^2 = 1, sigma^2 = 4
    assert n.forward(x) == pytest.approx(2 * math.exp(-0.5) - math.exp(-0.25) + 0.5, rel=1e-12)


def test_cosine_forward_hand_computed():
    n = RbfNetwork([[1, 0, 0, 0], [0, 2, 0, 0]], (1, 1, 1, 1), width=1.0, kernel="cosine", kappa=0.1,
                   weights=[1.0, 1.0])
    # x = (3, 4, 0, 0): |x| = 5; phi0 = 3/(5*1+0.1), phi1 = 8/(5*2+0.1)
    assert n.forward((3.0, 4.0, 0.0, 0.0)) == pytest.approx(3 / 5.1 + 8 / 10.1, rel=1e-12)


def test_input_normalisation():
    n = RbfNetwork([[1, 1, 1, 1]], SCALE, width=1.0, weights=[1.0])
    assert n.forward(SCALE) == pytest.approx(1.0)   # input == scale lands on the centre


@pytest.mark.parametrize("kernel", ["gaussian", "cosine"])
def test_classical_update_is_gradient_step(kernel):
    """q = 1: w <- w - h d(eps)/dw with eps = (d - gamma)^2 / 2; check dw against a finite difference."""
    h = 0.03
    n = net(kernel=kernel, kappa=1e-3, q=1.0, step=h, weights=[0.1 * i - 0.4 for i in range(10)], bias=0.2)
    x, d = (0.2, -0.5, 3.0, 40.0), 1.7
    w0, b0 = list(n.weights), n.bias

    def eps(weights, bias):
        m = net(kernel=kernel, kappa=1e-3, weights=weights, bias=bias)
        return 0.5 * (d - m.forward(x)) ** 2

    e = d - n.forward(x)
    n.update(e)
    dx = 1e-6
    for i in range(10):
        wp, wm = list(w0), list(w0)
        wp[i] += dx
        wm[i] -= dx
        grad = (eps(wp, b0) - eps(wm, b0)) / (2 * dx)
        assert n.weights[i] - w0[i] == pytest.approx(-h * grad, rel=1e-5, abs=1e-12)
    grad_b = (eps(w0, b0 + dx) - eps(w0, b0 - dx)) / (2 * dx)
    assert n.bias - b0 == pytest.approx(-h * grad_b, rel=1e-5)


@pytest.mark.parametrize("mode,w,expected_p", [
    # nu = 0.75 -> 1 - nu = 0.25; |w| = 0.0625 -> |w|^0.25 = 0.5; cos(pi/4) = 0.70711
    ("abs", 0.0625, 0.5), ("abs", -0.0625, 0.5),
    ("sign", 0.0625, 0.5), ("sign", -0.0625, -0.5),
    ("real-part", 0.0625, 0.5), ("real-part", -0.0625, math.cos(math.pi / 4) * 0.5),
])
def test_fractional_update_matches_eq41(mode, w, expected_p):
    assert fractional_power(w, 0.25, mode, 0.0) == pytest.approx(expected_p, rel=1e-12)
    q, h, hf = 0.3, 0.02, 0.05
    n = RbfNetwork([[0, 0, 0, 0]], (1, 1, 1, 1), width=1.0, weights=[w], bias=w, q=q, step=h,
                   step_frac=hf, nu=0.75, negative_weights=mode)
    phi = math.exp(-1.0)                      # x = (1, 0, 0, 0), sigma = 1
    e = 2.0 - n.forward((1.0, 0.0, 0.0, 0.0))
    n.update(e)
    # Eq. 41 / 42 by hand
    assert n.weights[0] == pytest.approx(w + e * (q * h + (1 - q) * hf * expected_p) * phi, rel=1e-12)
    assert n.bias == pytest.approx(w + e * (q * h + (1 - q) * hf * expected_p), rel=1e-12)


def test_real_part_vanishes_at_nu_half():
    assert fractional_power(-0.3, 0.5, "real-part", 0.0) == pytest.approx(0.0, abs=1e-16)


def test_zero_weight_needs_floor_for_pure_fractional_step():
    args = dict(centres=[[0, 0, 0, 0]], input_scale=(1, 1, 1, 1), width=1.0, q=0.0, step_frac=0.1, nu=0.9)
    stuck = RbfNetwork(weight_floor=0.0, **args)
    stuck.forward((0, 0, 0, 0))
    stuck.update(1.0)
    assert stuck.weights == [0.0] and stuck.bias == 0.0
    free = RbfNetwork(weight_floor=1e-3, **args)
    free.forward((0, 0, 0, 0))
    free.update(1.0)
    assert free.weights[0] == pytest.approx(0.1 * 1e-3 ** 0.1)


def test_online_learning_reduces_error():
    n = net(q=0.5, step=0.05, step_frac=0.05, nu=0.9, weight_floor=1e-3)
    target = lambda x: 3.0 * math.tanh(x[0] / 0.5) + 0.02 * x[3]
    xs = [(0.5 * math.sin(0.1 * k), math.cos(0.07 * k), 0.0, 50 * math.sin(0.03 * k)) for k in range(3000)]

    def mse():
        return sum((target(x) - n.forward(x)) ** 2 for x in xs[:300]) / 300

    before = mse()
    for x in xs:
        n.update(target(x) - n.forward(x))
    assert mse() < 0.3 * before


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6), min_size=4, max_size=4), st.floats(-1e6, 1e6),
       st.sampled_from(["abs", "sign", "real-part"]), st.sampled_from(["gaussian", "cosine"]),
       st.floats(0.05, 1.0), st.floats(0.0, 1.0))
def test_never_nan(x, target, mode, kernel, nu, q):
    n = net(kernel=kernel, negative_weights=mode, nu=nu, q=q, step=0.01, step_frac=0.01, weight_floor=1e-3,
            weights=[(-1) ** i * 0.5 for i in range(10)])
    for _ in range(3):
        g = n.forward(x)
        assert math.isfinite(g)
        n.update(target - g)
    assert all(math.isfinite(w) for w in n.weights) and math.isfinite(n.bias)


def _bits(n: RbfNetwork) -> list[str]:
    return [v.hex() for v in (*n.weights, n.bias, *n.phi)]


_weights = st.floats(-2.0, 2.0) | st.sampled_from([0.0, -0.0, 1e-3, -1e-3, 5e-4, -5e-4, 1e-12])


@settings(max_examples=300, deadline=None)
@given(st.lists(_weights, min_size=10, max_size=10), _weights,
       st.lists(st.lists(st.floats(-3.0, 3.0), min_size=4, max_size=4), min_size=1, max_size=6),
       st.lists(st.floats(-50.0, 50.0) | st.sampled_from([math.nan, math.inf, -math.inf]),
                min_size=6, max_size=6),
       st.sampled_from(["abs", "sign", "real-part"]), st.sampled_from([0.0, 1e-3, 0.5]),
       st.sampled_from([(0.5, 0.9), (0.0, 0.9), (1.0, 1.0), (0.3, 0.5), (0.7, 0.05)]))
def test_fused_adapt_forward_is_bit_identical_to_update_then_forward(w0, b0, xs, errors, mode, floor, qnu):
    """The hot path (adapt_forward) must give exactly the reference update() + forward(): every
    weight, the bias, the activations and the output to the last bit, and min/max of the weights."""
    q, nu = qnu
    kw = dict(negative_weights=mode, weight_floor=floor, q=q, nu=nu, step=0.02, step_frac=0.1,
              weights=w0, bias=b0, width=0.8)
    ref, fast = net(**kw), net(**kw)
    x_prev = (0.1, -0.2, 3.0, 20.0)
    assert ref.forward(x_prev).hex() == fast.forward(x_prev).hex()
    for k, e in enumerate(errors):
        x = [v * s for v, s in zip(xs[k % len(xs)], SCALE)]
        ref.update(e)
        g_ref = ref.forward(x)
        g_fast = fast.adapt_forward(e, x)
        assert g_fast.hex() == g_ref.hex()
        assert _bits(fast) == _bits(ref)
        assert (fast.w_lo, fast.w_hi) == (min(ref.weights), max(ref.weights))


def test_fused_adapt_forward_other_kernels_fall_back_to_the_reference():
    for kw in (dict(kernel="cosine"), dict(centres=default_centres(5, 3), input_scale=(1.0, 2.0, 3.0))):
        ref, fast = net(q=0.5, nu=0.9, step_frac=0.1, **kw), net(q=0.5, nu=0.9, step_frac=0.1, **kw)
        x = (0.3, -0.1, 2.0, 10.0)[:len(ref.inv_scale)]
        ref.forward(x), fast.forward(x)
        ref.update(1.5)
        assert fast.adapt_forward(1.5, x) == ref.forward(x)
        assert fast.weights == ref.weights and fast.bias == ref.bias


# ---- model file

def _saved(tmp_path):
    nets = {a: net(weights=[0.1 * i for i in range(10)], bias=0.3, q=0.5, step_frac=0.02, nu=0.9)
            for a in ("roll", "pitch", "yaw")}
    p = tmp_path / "model.json"
    save_model(str(p), nets, {"source_logs": ["a.mcap"], "dates": ["2026-12-12"], "sample_count": 19405})
    return p, nets


def test_model_round_trip(tmp_path):
    p, nets = _saved(tmp_path)
    m = load_model(str(p))
    assert m.provenance["sample_count"] == 19405
    x = (0.1, 0.2, 3.0, 10.0)
    for a in ("roll", "pitch", "yaw"):
        assert m.network(a).forward(x) == pytest.approx(nets[a].forward(x), rel=1e-12)
    assert m.network("roll", q=1.0).q == 1.0 and m.update["nu"] == 0.9


@pytest.mark.parametrize("mutate,key", [
    (lambda d: d.update(format_version=2), "format_version"),
    (lambda d: d.pop("kernel"), "kernel"),
    (lambda d: d["axes"]["roll"].update(weights=[1.0]), "axes.roll.weights"),
    (lambda d: d["axes"]["pitch"]["centres"][3].append(1.0), "axes.pitch.centres[3]"),
    (lambda d: d["axes"]["yaw"].update(width=-1), "axes.yaw.width"),
    (lambda d: d["axes"].update(thrust=d["axes"]["roll"]), "axes.thrust"),
    (lambda d: d["provenance"].pop("dates"), "provenance.dates"),
    (lambda d: d["update"].update(negative_weights="complex"), "update.negative_weights"),
])
def test_bad_model_file_names_key(tmp_path, mutate, key):
    p, _ = _saved(tmp_path)
    doc = json.loads(p.read_text())
    mutate(doc)
    p.write_text(json.dumps(doc))
    with pytest.raises(ModelFileError, match=key.replace("[", r"\[").replace("]", r"\]")):
        load_model(str(p))


def test_unreadable_model_file(tmp_path):
    with pytest.raises(ModelFileError, match="cannot read"):
        load_model(str(tmp_path / "missing.json"))
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ModelFileError, match="not valid JSON"):
        load_model(str(bad))


# ---- by hand: centres, P(w) at its edges, the forward pass for any input count, the update

def test_default_centres_are_halton_points_by_hand():
    # point 3 in base 2: 0.11b = 0.75 -> 0.5; point 5 in base 3: 12_3 -> 2/3 + 1/9 = 7/9 -> 5/9
    c = default_centres(5, 2)
    assert c[2][0] == pytest.approx(0.5) and c[4][1] == pytest.approx(2 * 7 / 9 - 1)
    assert c[3] == pytest.approx([2 * 0.125 - 1, 2 * 4 / 9 - 1])       # point 4: 0.001b, 11_3
    assert len(default_centres(3, 10)[0]) == 10                        # ten primes: ten inputs
    with pytest.raises(ValueError, match="^default centres support at most 10 inputs$"):
        default_centres(3, 11)


def test_fractional_power_at_zero_and_at_the_floor():
    assert fractional_power(0.0, 0.0, "abs", 0.0) == 1.0        # 0^0 = 1 (nu = 1: the classical step)
    assert fractional_power(0.0, 0.25, "abs", 0.0) == 0.0
    # sign(0) is read as +1: a zero weight lifted to the floor keeps a positive P in every mode
    for mode in ("abs", "sign", "real-part"):
        assert fractional_power(0.0, 0.25, mode, 0.0625) == pytest.approx(0.5)
    assert fractional_power(-0.01, 0.25, "sign", 0.0625) == pytest.approx(-0.5)
    assert fractional_power(0.01, 0.5, "abs", 0.0) == pytest.approx(0.1)    # above 0, below no floor


def test_update_ignores_non_finite_errors():
    for bad in (math.nan, math.inf, -math.inf):
        n = RbfNetwork([[0, 0, 0, 0]], (1, 1, 1, 1), width=1.0, weights=[0.3], bias=0.1, q=0.5,
                       step=0.1, step_frac=0.1, nu=0.5)
        n.forward((0.0, 0.0, 0.0, 0.0))
        n.update(bad)
        assert n.weights == [0.3] and n.bias == 0.1


def test_update_with_a_unit_fractional_step_is_eq41():
    # q = 0, step_frac = 1: w <- w + e P(w) phi, b <- b + e P(b); nu = 0.5, w = b = 0.25 -> P = 0.5
    n = RbfNetwork([[0, 0, 0, 0]], (1, 1, 1, 1), width=1.0, weights=[0.25], bias=0.25, q=0.0, step=0.3,
                   step_frac=1.0, nu=0.5)
    n.forward((1.0, 0.0, 0.0, 0.0))                 # phi = e^-1
    n.update(2.0)
    assert n.weights[0] == pytest.approx(0.25 + 2.0 * 0.5 * math.exp(-1.0), rel=1e-12)
    assert n.bias == pytest.approx(0.25 + 2.0 * 0.5, rel=1e-12)


def test_adapt_forward_with_a_unit_fractional_step_is_eq41_too():
    # the fused hot path with q = 0, step_frac = 1 (so its fractional factor is exactly 1): the
    # same Eq. 41 numbers as update() above, then the forward pass with the new weights
    n = RbfNetwork([[0, 0, 0, 0]], (1, 1, 1, 1), width=1.0, weights=[0.25], bias=0.25, q=0.0, step=0.3,
                   step_frac=1.0, nu=0.5)
    n.forward((1.0, 0.0, 0.0, 0.0))                 # phi = e^-1
    out = n.adapt_forward(2.0, (1.0, 0.0, 0.0, 0.0))
    w = 0.25 + 2.0 * 0.5 * math.exp(-1.0)
    assert n.weights[0] == pytest.approx(w, rel=1e-12) and n.bias == pytest.approx(1.25, rel=1e-12)
    assert out == pytest.approx(1.25 + w * math.exp(-1.0), rel=1e-12)


def test_gaussian_three_inputs_scaled_by_hand():
    # the general (not the unrolled 4-input) path divides each input by its scale (2, 0.5, 4)
    n = RbfNetwork([[0.5, 1.0, -0.25]], (2.0, 0.5, 4.0), width=1.0, weights=[2.0], bias=0.0)
    # x / scale = (0.5, 1.0, 0.25): d^2 = 0 + 0 + (0.25 + 0.25)^2 = 0.25
    assert n.forward((1.0, 0.5, 1.0)) == pytest.approx(2.0 * math.exp(-0.25), rel=1e-12)


def test_update_before_any_forward_moves_only_the_bias():
    n = RbfNetwork([[0, 0, 0, 0], [1, 1, 1, 1]], (1, 1, 1, 1), width=1.0, weights=[0.5, -0.5], q=1.0, step=0.1)
    assert n.phi == [0.0, 0.0]
    n.update(2.0)
    assert n.weights == [0.5, -0.5] and n.bias == pytest.approx(0.2)


def test_keyword_defaults():
    n = RbfNetwork([[0, 0, 0, 0]], (1, 1, 1, 1), width=1.0)
    assert (n.kernel, n.kappa, n.weights, n.bias) == ("gaussian", 1e-6, [0.0], 0.0)
    assert (n.q, n.step, n.step_frac, n.nu, n.negative_weights, n.weight_floor) == (1.0, 0.01, 0.0, 1.0, "abs", 0.0)
    assert n.input_scale == [1.0, 1.0, 1.0, 1.0] and n.width == 1.0


def test_gaussian_four_inputs_each_component_by_hand():
    c = [0.1, 0.2, 0.3, 0.4]
    n = RbfNetwork([c], (1, 2, 4, 8), width=2.0, weights=[3.0], bias=-0.5)
    x = (0.6, 1.0, 2.0, 4.0)                       # scaled: (0.6, 0.5, 0.5, 0.5)
    d2 = 0.5 ** 2 + 0.3 ** 2 + 0.2 ** 2 + 0.1 ** 2   # 0.39
    assert n.forward(x) == pytest.approx(-0.5 + 3.0 * math.exp(-d2 / 4.0), rel=1e-12)
    assert n.phi == pytest.approx([math.exp(-d2 / 4.0)], rel=1e-12)


@pytest.mark.parametrize("dim", [1, 3, 5])
def test_gaussian_any_input_count_by_hand(dim):
    # two centres, c0 = (0.1, 0.2, ...), c1 = 0; x = (1, 1, ...); width 2; weights 2 and -1
    c0 = [0.1 * (k + 1) for k in range(dim)]
    n = RbfNetwork([c0, [0.0] * dim], [1.0] * dim, width=2.0, weights=[2.0, -1.0], bias=0.25)
    x = [1.0] * dim
    d0 = sum((1.0 - v) ** 2 for v in c0)
    p0, p1 = math.exp(-d0 / 4.0), math.exp(-dim / 4.0)
    assert n.forward(x) == pytest.approx(0.25 + 2.0 * p0 - p1, rel=1e-12)
    assert n.phi == pytest.approx([p0, p1], rel=1e-12)
    n.update(1.0)                                   # classical: w_i += 0.01 e phi_i
    assert n.weights == pytest.approx([2.0 + 0.01 * p0, -1.0 + 0.01 * p1], rel=1e-12)


@pytest.mark.parametrize("kw, msg", [
    (dict(centres=[[0, 0, 0]]), "centres must be a non-empty list of 4-vectors"),
    (dict(centres=[[0, 0, 0, 0], [0, 0, 0]]), "centres must be a non-empty list of 4-vectors"),
    (dict(centres=[]), "centres must be a non-empty list of 4-vectors"),
    (dict(input_scale=(1, 1, 0, 1)), "input_scale entries must be > 0, got [1, 1, 0, 1]"),
    (dict(input_scale=(1, 1, math.nan, 1)), "input_scale entries must be > 0, got [1, 1, nan, 1]"),
    (dict(kernel="laplace"), "kernel must be 'gaussian' or 'cosine', got 'laplace'"),
    (dict(negative_weights="complex"), "negative_weights must be 'real-part', 'abs' or 'sign', got 'complex'"),
    (dict(weights=[1.0, 2.0]), "2 weights for 1 centres"),
])
def test_constructor_refuses_with_the_reason(kw, msg):
    args = dict(centres=[[0, 0, 0, 0]], input_scale=(1, 1, 1, 1), width=1.0)
    args.update(kw)
    with pytest.raises(ValueError) as e:
        RbfNetwork(**args)
    assert str(e.value) == msg
