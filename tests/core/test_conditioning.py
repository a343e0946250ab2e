"""Reference conditioning: Kalman filter on report timestamps, smoother, gaps."""

import math

import numpy as np
import pytest

from companion.core.conditioning import (
    ConditionerParams,
    add_report,
    initial_conditioner,
    reference_at,
)

CP = ConditionerParams(order=5, noise_m=0.005, process_psd=0.5, smoother_hz=1.0,
                       max_accel_m_s2=6.0, max_error_m=0.5, timeout_s=0.5, hold_decay_s=0.3)


def _circle(t):
    return (math.sin(t), math.cos(t), -2.0)


def _run(reports, t_end, dt=0.001, cp=CP):
    """reports: list of (arrival time, sample time, position), sorted by arrival."""
    s = initial_conditioner()
    out = []
    i = 0
    for k in range(int(round(t_end / dt)) + 1):
        t = k * dt
        while i < len(reports) and reports[i][0] <= t + 1e-12:
            s = add_report(cp, s, reports[i][1], reports[i][2])
            i += 1
        if s.t_s is None and s.kf is None:
            continue
        s, p, v = reference_at(cp, s, t)
        out.append((t, p, v))
    return s, out


def test_no_output_before_the_first_report():
    with pytest.raises(ValueError, match="no reference report"):
        reference_at(CP, initial_conditioner(), 0.0)


def test_at_rest_on_a_still_target():
    reps = [(k * 0.05, k * 0.05, (1.0, 2.0, -3.0)) for k in range(100)]
    _, out = _run(reps, 5.0)
    t, p, v = out[-1]
    assert p == pytest.approx((1.0, 2.0, -3.0), abs=1e-9)
    assert v == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)


def test_tracks_a_moving_target_from_20hz_reports_and_is_smoother_than_them():
    rng = np.random.default_rng(0)
    reps = []
    for k in range(400):
        t = k * 0.05
        n = rng.normal(0.0, 0.005, 3)
        reps.append((t, t, tuple(np.add(_circle(t), n))))
    _, out = _run(reps, 20.0)
    late = [(t, p, v) for t, p, v in out if t > 5.0]
    err = [np.linalg.norm(np.subtract(p, _circle(t))) for t, p, _ in late]
    verr = [np.linalg.norm(np.subtract(v, (math.cos(t), -math.sin(t), 0.0))) for t, _, v in late]
    assert np.sqrt(np.mean(np.square(err))) < 0.02  # m
    assert np.sqrt(np.mean(np.square(verr))) < 0.08  # m/s
    # continuity: no staircase, the output moves by less than 3 mm per 1 ms step
    steps = [np.linalg.norm(np.subtract(late[i + 1][1], late[i][1])) for i in range(len(late) - 1)]
    assert max(steps) < 0.003


def test_latency_is_compensated_by_prediction():
    reps = [(k * 0.05 + 0.1, k * 0.05, _circle(k * 0.05)) for k in range(300)]  # 100 ms late
    _, out = _run(reps, 15.0)
    err = [np.linalg.norm(np.subtract(p, _circle(t))) for t, p, _ in out if t > 5.0]
    assert np.sqrt(np.mean(np.square(err))) < 0.03  # a held report would be ~0.13 m behind


def test_duplicates_and_out_of_order_reports_are_dropped_and_counted():
    s = initial_conditioner()
    s = add_report(CP, s, 1.0, (0.0, 0.0, 0.0))
    s = add_report(CP, s, 1.05, (0.05, 0.0, 0.0))
    kf = s.kf
    s = add_report(CP, s, 1.05, (9.0, 9.0, 9.0))  # duplicate timestamp
    s = add_report(CP, s, 1.01, (9.0, 9.0, 9.0))  # older than the newest
    assert s.kf == kf and s.dropped == 2


@pytest.mark.parametrize("bad", [(math.nan, 0.0, 0.0), (0.0, math.inf, 0.0)])
def test_non_finite_reports_are_refused_and_counted(bad):
    s = add_report(CP, initial_conditioner(), 0.0, (0.0, 0.0, 0.0))
    s2 = add_report(CP, s, 0.05, bad)
    assert s2.kf == s.kf and s2.refused == 1
    s3 = add_report(CP, s, math.nan, (0.0, 0.0, 0.0))
    assert s3.refused == 1


def test_a_gap_brings_the_reference_to_rest_and_it_resumes_smoothly():
    reps = [(k * 0.05, k * 0.05, _circle(k * 0.05)) for k in range(260)
            if not 5.0 <= k * 0.05 < 8.0]
    _, out = _run(reps, 12.0)
    during = [(t, p) for t, p, _ in out if 7.0 <= t < 8.0]
    spread = np.ptp(np.array([p for _, p in during]), axis=0)
    assert np.all(spread < 0.01)  # at rest
    frozen = np.array(during[-1][1])
    assert np.linalg.norm(frozen - np.array(_circle(5.0))) < 0.8  # near where it was last seen
    speeds = [np.linalg.norm(v) for t, _, v in out if t >= 8.0]
    assert max(speeds) < 3.0  # the return is bounded, not a jump
    err = [np.linalg.norm(np.subtract(p, _circle(t))) for t, p, _ in out if t >= 10.0]
    assert max(err) < 0.05  # and tracking is back within 2 s
