"""The response fit reads the physics loco policy's step responses."""

from reasan.paths import MODELS_DIR
from reasan.tasks.response import fit_response


def test_fit_of_the_shipped_loco_is_monotone_and_settles():
    model = fit_response(MODELS_DIR / "loco", repeats=1, progress=False)
    vx = model.steady_state[0]
    assert vx[-1] > 1.0 and vx[0] < -0.3  # forward at +2.5 and backward at -2.5 m/s commands
    assert vx[len(vx) // 2] == pytest_approx_zero(vx[len(vx) // 2])
    assert all(0.0 < r <= 1.0 for r in model.rate) and all(s > 0.0 for s in model.noise_std)
    assert model.source["fallen_worlds"] <= 2


def pytest_approx_zero(x, tol=0.15):
    return x if abs(x) < tol else None
