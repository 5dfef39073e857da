"""The fallback's choice: vision when valid, else the camera-free estimate with the smaller
predicted error while it is under the bound, else none; a model past its bound is never
used. Unit level on :func:`loadcam.estimate.fallback.select`, then through the
controller's own ``controller_step``."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from loadcam.config import Config, from_dict
from loadcam.control import inputs as inp
from loadcam.control.step import Inputs, StepConfig, controller_step, initial_state
from loadcam.control.swing import SwingEstimate
from loadcam.estimate import esn, fallback
from loadcam.estimate import features as ft
from loadcam.estimate.fallback import EstimateParams, EstimatorState, select
from loadcam.types import Attitude
from tests.test_estimate_model import tiny_model

T0 = 10**12
DT_NS = 10_000_000
BOUND = 0.1
WARM_S = fallback.WARMUP_STEPS * 0.01


def params(**kw) -> EstimateParams:
    base = dict(
        max_error_rad=BOUND,
        cable_length_m=1.0,
        max_angle_rad=math.radians(30),
        hover_us=1360.0,
        rate_hz=100.0,
        physics_error_rate_rad_s=0.02,
        vision_sigma_rad=0.02,
    )
    base.update(kw)
    return EstimateParams(**base)


def fly(p: EstimateParams, vision_s: float, total_s: float, vel=(0.0, 0.0, 0.0)):
    """Vision (a small swing) for ``vision_s``, then none; returns [(t_s, est, choice)]."""
    st = EstimatorState()
    out = []
    for k in range(round(total_s * 100)):
        t = T0 + k * DT_NS
        vision = None
        if k * 0.01 < vision_s:
            a = 0.05 * math.sin(2 * math.pi * 0.5 * k * 0.01)
            vision = SwingEstimate(a, -a, 0.0, 0.0, 0.02, False)
        st, est, choice = select(
            st,
            p,
            t,
            vision=vision,
            pose_t_ns=t,
            vel=vel,
            attitude=(0.0, 0.0, 0.0),
            sent=(1500, 1500, 1360),
            dt=0.01,
        )
        out.append((k * 0.01, est, choice))
    return out


def test_vision_is_used_while_valid():
    steps = fly(params(), 2.0, 2.0)
    # vision's own estimate stands: no camera-free one is returned
    assert all(c.source == "vision" and e is None for _, e, c in steps)


def test_physics_takes_over_and_is_never_used_past_its_bound():
    steps = fly(params(), 1.0, 8.0)
    after = [(t, e, c) for t, e, c in steps if t >= 1.0]
    used = [(t, c) for t, _, c in after if c.source == "model"]
    assert used and all(c.model == "physics" for _, c in used)
    assert all(
        c.predicted_error_rad is not None and c.predicted_error_rad <= BOUND for _, c in used
    )
    # sqrt(0.02^2 + (0.02 t)^2) = 0.1 at t = 4.90 s after the last vision step
    last = max(t for t, _ in used) - 0.99
    assert last == pytest.approx(math.sqrt(BOUND**2 - 0.02**2) / 0.02, abs=0.02)
    assert all(
        e is not None and e.age_s == pytest.approx(t - 0.99)
        for t, e, c in after
        if c.source == "model"
    )
    off = [(e, c) for t, e, c in after if t > last + 1.0]
    assert off and all(e is None and c.source == "none" and c.past_bound for e, c in off)
    # and it keeps its own estimate in the log while off
    assert all(c.physics is not None and c.physics[2] > BOUND for _, c in off)


def test_the_network_takes_over_from_the_predictor_when_its_error_is_smaller():
    p = params(model=tiny_model(rmse=0.04))
    steps = fly(p, 1.0, 10.0)
    after = [(t, c) for t, _, c in steps if t >= 1.0]
    models = [c.model for _, c in after]
    assert models[0] == "physics" and models[-1] == "esn"
    switch = next(t for t, c in after if c.model == "esn") - 0.99
    assert switch == pytest.approx(math.sqrt(0.04**2 - 0.02**2) / 0.02, abs=0.02)
    assert all(c.source == "model" and c.predicted_error_rad <= BOUND for _, c in after)


@pytest.mark.parametrize("rmse", [0.1001, 0.3])
def test_a_network_past_the_bound_is_never_used(rmse):
    p = params(model=tiny_model(rmse=rmse), physics=False)
    steps = fly(p, 0.0, 3.0)
    assert all(e is None and c.source == "none" and c.past_bound for _, e, c in steps)
    assert all(c.esn is not None and c.esn[2] == rmse for t, _, c in steps if t >= WARM_S)


def test_a_network_outside_its_training_range_is_not_used():
    p = params(model=tiny_model(rmse=0.03), physics=False)
    inside = fly(p, 0.0, WARM_S + 1.0)
    assert all(c.source == "model" and not c.extrapolating for t, _, c in inside if t >= WARM_S)
    outside = fly(p, 0.0, WARM_S + 1.0, vel=(3.0, 0.0, 0.0))  # vel_n 3 m/s, trained on -1..1
    assert all(e is None and c.extrapolating and c.past_bound for _, e, c in outside)


def test_the_network_waits_for_its_reservoir_to_forget_its_start():
    p = params(model=tiny_model(rmse=0.03), physics=False)
    steps = fly(p, 0.0, WARM_S + 0.5)
    assert all(c.source == "none" for t, _, c in steps if t < WARM_S - 0.015)
    assert all(c.source == "model" and c.model == "esn" for t, _, c in steps if t >= WARM_S)


def test_a_network_wrong_in_flight_is_dropped_by_its_online_error():
    """The readout is random (a wrong model): vision shows its error while valid, and
    past ONLINE_MIN_S that running RMS, not the validation figure, is its predicted error."""
    p = params(model=tiny_model(rmse=0.03), physics=False, online=False)
    steps = fly(p, fallback.ONLINE_MIN_S + 1.0, fallback.ONLINE_MIN_S + 2.0)
    after = [(e, c) for t, e, c in steps if t >= fallback.ONLINE_MIN_S + 1.0]
    assert after and all(e is None and c.past_bound for e, c in after)
    assert all(c.esn is not None and c.esn[2] > BOUND for _, c in after)


def test_online_refinement_moves_the_readout_towards_vision():
    model = tiny_model(rmse=0.03)
    st = EstimatorState()
    p = params(model=model, forget_s=5.0)
    for k in range(1500):
        t = T0 + k * DT_NS
        vision = SwingEstimate(0.05, -0.02, 0.0, 0.0, 0.02, False)
        st, _, _ = select(
            st,
            p,
            t,
            vision=vision,
            pose_t_ns=t,
            vel=(0.0, 0.0, 0.0),
            attitude=(0.0, 0.0, 0.0),
            sent=(1500, 1500, 1360),
            dt=0.01,
        )
    assert st.readout is not model.readout
    _, u = ft.step(
        ft.FeatureState(),
        T0,
        (0.0, 0.0, 0.0),
        (0.0, 0.0, 0.0),
        (1500, 1500, 1360),
        p.max_angle_rad,
        p.hover_us,
        p.masses_kg,
    )
    s = esn.regressor(model.reservoir, u, st.x)
    target = np.array([0.05, -0.02, 0.0, 0.0])
    before = np.abs(esn.predict(model.readout, s) - target)[:2]
    after = np.abs(esn.predict(st.readout, s) - target)[:2]
    assert np.all(after < 0.01) and np.all(after < 0.1 * before)


# --------------------------------------------------------------------------- in the controller


class Harness:
    def __init__(self, estimate):
        self.cfg = StepConfig.from_config(
            # the setpoint-offset law, whose offset shows the swing term (issue 12's default
            # accel law acts on the acceleration and leaves swing_offset at 0)
            from_dict(
                Config,
                {"estimate": estimate, "control": {"swing_bridge_s": 0.3, "swing_law": "offset"}},
            )
        )
        self.st = initial_state(self.cfg)
        self.t = 10**10
        self.seq = 0

    def step(self, n=1, load=False, commands=()):
        for _ in range(n):
            self.t += DT_NS
            ld = None
            if load:
                self.seq += 1
                ld = inp.LoadSample(
                    self.seq,
                    self.t - 50_000_000,
                    True,
                    (math.sin(0.1), 0.0, math.cos(0.1)),
                    self.t,
                )
            pose = inp.PoseSample((0.0, 0.0, -1.5), (0.0, 0.0, 0.0), 0.0, self.t)
            self.st, self.out = controller_step(
                self.st, Inputs(pose, ld, Attitude(), None, tuple(commands)), self.cfg, self.t
            )
            commands = ()
        return self.out


def test_the_controller_flies_on_the_model_then_turns_the_swing_term_off():
    h = Harness({"physics_error_rate_rad_s": 0.05, "max_error_rad": 0.1})
    h.step(commands=[inp.ArmRequest(True)])
    h.step(commands=[inp.ModeRequest("swing_free_loiter")])
    h.step(100, load=True)
    assert h.out.swing_source == "vision" and h.out.swing_offset[0] > 0.05
    outs = [h.step() for _ in range(300)]
    model = [o for o in outs if o.swing_source == "model"]
    none = [o for o in outs if o.swing_source == "none"]
    assert model and none and outs.index(none[0]) > outs.index(model[-1])
    for o in model:  # flown on the physics predictor: the swing term stays on
        assert "swing_model_physics" in o.flags and "swing_off" not in o.flags
        assert o.swing is not None and o.swing_choice.predicted_error_rad <= 0.1
    assert max(abs(o.swing_offset[0]) for o in model) > 0.1  # damping the predicted swing
    # sqrt(0.02^2 + (0.05 t)^2) = 0.1 at 1.96 s after the anchor: the last estimate from a
    # fresh measurement (captured 50 ms before it arrived, fresh up to load_timeout_s = 0.1 s
    # of capture age: 0.05 s after the last arrival); the filter's bridged estimate (vision)
    # goes on to 0.1 s after it, when the stream is stale: 1.96 - 0.05 s on the model
    assert len(model) * 0.01 == pytest.approx(1.96 - 0.05, abs=0.02)
    for o in none:
        assert o.swing is None and {"swing_off", "swing_model_past_bound"} <= set(o.flags)
    assert abs(outs[-1].swing_offset[0]) < 0.01  # faded out, not stepped
    h.step(5, load=True)
    assert h.out.swing_source == "vision"


def test_without_the_fallback_vision_loss_is_as_before():
    h = Harness({"physics": False})
    h.step(commands=[inp.ArmRequest(True)])
    h.step(commands=[inp.ModeRequest("swing_free_loiter")])
    h.step(100, load=True)
    h.step(12)
    assert h.out.swing_source == "none" and "swing_off" in h.out.flags
    assert not any(f.startswith("swing_model") for f in h.out.flags)
    assert replace(h.out.swing_choice, physics=None) == fallback.Choice("none")
