"""F-16 case 1 over an effectiveness interval: Lambda in [0.4, 1] as a zero-dynamics state."""

import numpy as np
import pytest

from sosvv.bound import bound
from sosvv.f16.interval import effectiveness_interval_case
from sosvv.verdict import simulate


@pytest.mark.slow
def test_one_certificate_covers_the_whole_interval():
    p, fit = effectiveness_interval_case((0.4, 1.0), check_points=2000)
    prob = p.normalized
    assert prob.nstates == 4 and prob.state_names[-1] == "Lambda"
    assert prob.cells[0].dynamics[-1].to_float().is_zero()  # Lambda' = 0
    r = bound(p, 2)
    assert r.certified == "proved"
    # every simulated trajectory (random x0 and Lambda) that stays in X is below the proved bound
    pts, finals, left, _ = simulate(prob, n=40, seed=1)
    phi = prob.terminal_cost.to_float()
    stay = ~left
    costs = phi(np.column_stack([np.ones(stay.sum()), finals[stay]]))
    assert stay.any() and costs.max() <= r.certified_bound
    assert np.ptp(prob.to_user(pts)[:, -1]) > 0.3  # the samples really span the interval
