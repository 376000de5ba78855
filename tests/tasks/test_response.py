"""The response fit reads the physics loco policy's step responses."""

from reasan.paths import MODELS_DIR
from reasan.tasks.loco_cfg import CommandCfg
from reasan.tasks.response import fit_response


def test_fit_of_the_shipped_loco_is_monotone_and_settles():
    model = fit_response(MODELS_DIR / "loco", repeats=1, progress=False)
    vx, grid = model.steady_state[0], model.command_grid[0]
    low, high = CommandCfg().lin_vel_x_range_m_s
    trained = [v for c, v in zip(grid, vx) if low <= c <= high]  # past -1 m/s the loco was never commanded
    assert trained[-1] > 1.0 and trained[0] < -0.3  # forward at +2.5 and backward at the trained range's end
    assert all(b > a for a, b in zip(trained, trained[1:])), trained  # monotone where the loco was trained
    assert vx[len(vx) // 2] == pytest_approx_zero(vx[len(vx) // 2])
    assert all(0.0 < r <= 1.0 for r in model.rate) and all(s > 0.0 for s in model.noise_std)
    assert model.source["fallen_worlds"] <= 2


def pytest_approx_zero(x, tol=0.15):
    return x if abs(x) < tol else None
