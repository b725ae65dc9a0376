"""The camera: its rate, delay and lost frames do what they say; off, it is the write-up's
sensor exactly; and the estimator must be given capture times, not arrival times."""

from __future__ import annotations

import numpy as np
import pytest

from lesson_lib.campaign import run_campaign
from lesson_lib.core.ballistics import PHYSICS_DT
from lesson_lib.loop.config import LoopConfig
from lesson_lib.sensing.camera import Camera, CameraConfig
from lesson_lib.sensing.observer import gaussian_observer


def _run(camera: Camera, steps: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(steps):
        for frame in camera.step(k * PHYSICS_DT, np.array([k, 0.0, 0.0]), rng):
            out.append((k, frame))
    return out


def test_off_it_is_the_write_ups_sensor():
    """A frame every step, delivered at once, the same noise draws as the plain observer."""
    frames = _run(Camera(gaussian_observer(0.005)), 50)
    assert [k for k, _ in frames] == list(range(50))
    rng = np.random.default_rng(0)
    plain = [np.array([k, 0.0, 0.0]) + rng.normal(0, 0.005, 3) for k in range(50)]
    for (k, frame), p in zip(frames, plain, strict=True):
        assert frame.t_capture == frame.t_arrival == k * PHYSICS_DT
        np.testing.assert_array_equal(frame.p, p)


@pytest.mark.parametrize("rate, period", [(60.0, 4), (120.0, 2), (80.0, 3)])
def test_the_frame_rate_spaces_the_captures(rate, period):
    frames = _run(Camera(gaussian_observer(0.0), rate_hz=rate), 240)
    captured = [round(f.t_capture / PHYSICS_DT) for _, f in frames]
    assert captured == list(range(0, 240, period))


def test_a_30_ms_delay_delivers_each_frame_30_ms_late():
    """At 240 Hz a 30 ms delay is 7.2 steps: each frame arrives at the 8th step after its
    capture, the first physics step at or after capture + 30 ms, and says where the ball
    was when it was captured."""
    frames = _run(Camera(gaussian_observer(0.0), rate_hz=60.0, delay_s=0.03), 240)
    for k, frame in frames:
        assert frame.t_arrival == pytest.approx(frame.t_capture + 0.03, abs=1e-12)
        assert k * PHYSICS_DT >= frame.t_arrival - 1e-12 and (k - 1) * PHYSICS_DT < frame.t_arrival
        assert frame.p[0] == round(frame.t_capture / PHYSICS_DT)  # the position at capture
    assert frames[0][0] == 8


def test_lost_frames_are_lost_at_their_rate():
    camera = Camera(gaussian_observer(0.0), rate_hz=120.0, drop_rate=0.25)
    frames = _run(camera, 24_000)
    assert camera.n_captured == 12_000 and camera.n_lost + len(frames) == 12_000
    assert abs(camera.n_lost / camera.n_captured - 0.25) < 4 * np.sqrt(0.25 * 0.75 / 12_000)


@pytest.mark.parametrize(
    "kwargs, words",
    [({"rate_hz": 0.0}, "rate_hz"), ({"delay_s": -0.01}, "delay_s"), ({"drop_rate": 1.0}, "drop_rate")],
)
def test_a_meaningless_camera_is_refused(kwargs, words):
    with pytest.raises(ValueError, match=words):
        Camera(gaussian_observer(), **kwargs)


def test_the_estimator_needs_capture_times():
    """60 Hz with a 30 ms delay, on 40 throws: given the capture times the loop still
    intercepts nearly all it attempts; given the arrival times (the ball seen where it was
    30 ms ago, at the wrong time) it misses most of them, by about 3 cm."""
    delayed = LoopConfig(camera=CameraConfig(60.0, 0.03))
    right = run_campaign(40, 0, delayed, workers=2).summary
    wrong = run_campaign(40, 0, LoopConfig(camera=CameraConfig(60.0, 0.03, frame_time="arrival")), workers=2).summary
    assert right.predicted_feasible >= 10
    assert right.intercepted_of_feasible >= 0.85 * right.predicted_feasible
    assert wrong.intercepted_of_feasible <= 0.5 * wrong.predicted_feasible
    assert wrong.miss_mm_attempted.median > 3 * right.miss_mm_attempted.median


def test_the_records_say_how_many_frames_came(loop):
    from lesson_lib.core.scenarios import DEMO_THROW
    from lesson_lib.loop import InterceptionLoop

    with InterceptionLoop(loop.arm, LoopConfig(camera=CameraConfig(60.0, drop_rate=0.2))) as lp:
        ep = lp.run(DEMO_THROW, seed=0)
    rec, steps = ep.to_record(), len(ep.t) - 1  # the controller saw one step per physics step
    assert rec.n_frames == len(range(0, steps, 4))  # 60 Hz: a frame every 4th step
    assert 0 < rec.n_frames_lost < rec.n_frames
    assert ep.n_dropped_observations == 0 and len(ep.obs_t) == rec.n_frames - rec.n_frames_lost


@pytest.mark.parametrize("kwargs", [{}, {"rate_hz": 60.0, "delay_s": 0.03}, {"rate_hz": 120.0, "drop_rate": 0.25}])
def test_noise_drawn_ahead_is_one_draw_per_frame(kwargs):
    """The Gaussian observer's noise, drawn many frames at once by the camera, is the noise one
    draw per frame gives, frame for frame, across several blocks, and a second run given its
    own generator draws from that one (the camera at once: even without ``reset``); a camera
    that loses frames draws one at a time."""
    from lesson_lib.sensing.camera import NOISE_AHEAD

    sigma = 0.005
    per_frame = gaussian_observer(sigma)

    def one_at_a_time(p, rng):  # the same sensor without ``noise``: no drawing ahead
        return per_frame(p, rng)

    steps = 3 * NOISE_AHEAD + 7
    ahead, plain = Camera(gaussian_observer(sigma), **kwargs), Camera(one_at_a_time, **kwargs)
    for seed in (0, 1):
        a, b = _run(ahead, steps, seed), _run(plain, steps, seed)
        assert len(a) == len(b) > NOISE_AHEAD // 2
        for (ka, fa), (kb, fb) in zip(a, b, strict=True):
            assert (ka, fa.t_capture, fa.t_arrival) == (kb, fb.t_capture, fb.t_arrival)
            np.testing.assert_array_equal(fa.p, fb.p)
        if kwargs:  # a camera with a rate starts its clock again
            ahead.reset()
            plain.reset()
