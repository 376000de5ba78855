"""Synthetic, non-repetitive scan pattern for the Livox Mid-360 mounted on the Go2.

The vendor's scan-pattern table is not available, so the pattern is synthesised from the published
spec (360 deg horizontal, -7 to +52 deg vertical, ~200 000 points/s) and from properties observed in
the vendor's table; ``docs/lidar-pattern.md`` says which parameter is matched and which is a guess.

Model
-----
* Samples come in *groups* of ``NUM_CHANNELS`` = 4: four laser channels fire together, so the four
  samples of a group share one firing time and one azimuth. Sample ``i`` belongs to group ``i // 4``
  and channel ``i % 4``; groups fire every ``4 / POINTS_PER_S`` s = 20 us.
* The channels sit ``CHANNEL_ZENITH_OFFSETS_DEG`` = (0, 3.0, 5.8, 8.4) deg apart in zenith (the
  spacings of the vendor table's first group: 37.8, 40.8, 43.6, 46.2 deg). Channel 0 is the highest.
* The azimuth steps by ``AZIMUTH_STEP_DEG`` (about -1.2 deg) per group: 300 groups (1 200 samples,
  6 ms) per revolution, plus a golden-ratio fraction of a step per revolution so that successive
  revolutions never land on the same azimuths.
* The band of four channels drifts in zenith: a constant drift that sweeps it from the top of the
  field to the bottom in ``SWEEP_GROUPS`` groups (46 000 samples, 0.23 s), reflected at the field's
  edges (a triangle wave), plus a small sinusoidal wobble whose period (sqrt(7) revolutions) is
  incommensurate with the revolution. The result is a wavy helix that fills the field over time.
* Tiny Gaussian jitter (``JITTER_DEG``) on every angle, seeded: the only randomness besides the
  wobble's phase and the start azimuth.

Angles follow the robot's conventions: azimuth about +z from +x (x forward, y left, z up), elevation
from the x-y plane, positive up; zenith = 90 deg - elevation.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import torch

# --- mounting and nominal rates -------------------------------------------------------------------
MOUNT_POS_BASE_M: tuple[float, float, float] = (0.249, 0.0, 0.135)
"""Sensor origin in the robot base frame, m (sensor axes assumed parallel to the base axes)."""
RAYS_PER_FRAME = 6000
"""Rays the simulator casts per 20 ms policy step (a sliding window over the pattern table)."""
POINTS_PER_S = 200_000
"""Nominal point rate, points/s."""
ELEVATION_RANGE_DEG: tuple[float, float] = (-7.0, 52.0)
"""Published vertical field of view, deg (elevation, positive up)."""

# --- pattern parameters ---------------------------------------------------------------------------
NUM_CHANNELS = 4
VENDOR_START_ZENITH_DEG: tuple[float, ...] = (37.8, 40.8, 43.6, 46.2)
"""Zenith angles of the vendor table's first group, deg (for reference; 37.8 is 0.2 deg above the
published field, so the synthetic band starts at the field's top edge, 38.0 deg, instead)."""
CHANNEL_ZENITH_OFFSETS_DEG: tuple[float, ...] = tuple(z - VENDOR_START_ZENITH_DEG[0] for z in VENDOR_START_ZENITH_DEG)
"""Zenith of each channel relative to channel 0, deg: (0, 3.0, 5.8, 8.4)."""
GROUPS_PER_REVOLUTION = 300
REVOLUTION_OFFSET_DEG = 1.2 * (math.sqrt(5.0) - 1.0) / 2.0
"""Extra azimuth travelled per revolution, deg (0.618 of a 1.2 deg step, irrational)."""
AZIMUTH_STEP_DEG = -(360.0 + REVOLUTION_OFFSET_DEG) / GROUPS_PER_REVOLUTION
"""Azimuth change from one group to the next, deg (about -1.2025)."""
SWEEP_GROUPS = 11_500
"""Groups the band's constant drift needs to cross the field once (46 000 samples, 0.23 s)."""
WOBBLE_AMPLITUDE_DEG = 1.0
"""Amplitude of the band's sinusoidal zenith wobble, deg."""
WOBBLE_PERIOD_GROUPS = GROUPS_PER_REVOLUTION * math.sqrt(7.0)
"""Period of the wobble, groups (about 2.65 revolutions, incommensurate with one revolution)."""
JITTER_DEG = 0.02
"""Standard deviation of the per-sample angular jitter, deg (clipped at 3 sigma)."""
DEFAULT_NUM_SAMPLES = 600_000
"""Default table length: 3 s at 200 000 points/s, 100 frames of 6 000 rays."""

_ZENITH_MIN_DEG = 90.0 - ELEVATION_RANGE_DEG[1]  # 38.0
_ZENITH_MAX_DEG = 90.0 - ELEVATION_RANGE_DEG[0]  # 97.0


def _triangle(x: np.ndarray, span: float) -> np.ndarray:
    """Reflect x into [0, span]: 0 -> 0, span -> span, 2*span -> 0, -x -> x."""
    return np.abs(np.mod(x + span, 2.0 * span) - span)


def _f32_at_least(x: float) -> np.float32:
    """Smallest float32 >= x (so a float32 clip never leaves the float64 interval)."""
    v = np.float32(x)
    return v if float(v) >= x else np.nextafter(v, np.float32(np.inf))


def _f32_at_most(x: float) -> np.float32:
    """Largest float32 <= x."""
    v = np.float32(x)
    return v if float(v) <= x else np.nextafter(v, np.float32(-np.inf))


def make_pattern(num_samples: int = DEFAULT_NUM_SAMPLES, seed: int = 0) -> np.ndarray:
    """Synthesise the scan-pattern table.

    Args:
        num_samples: number of samples (rays), >= 0; any count works, a trailing partial group is kept.
            A longer table begins with the rows of a shorter one of the same seed.
        seed: seeds the start azimuth, the wobble's phase and the jitter; equal seeds give equal tables.

    Returns:
        (num_samples, 2) float32 array of (azimuth_rad in [-pi, pi), elevation_rad in
        [-7 deg, +52 deg]) in firing order; sample i fires at ``firing_times_s(...)[i]``.
    """
    if num_samples < 0:
        raise ValueError(f"num_samples must be >= 0, got {num_samples}")
    # Three independent streams, so a longer table starts with exactly the samples of a shorter one.
    rng_setup, rng_az, rng_el = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3))
    az0_deg = rng_setup.uniform(-180.0, 180.0)
    wobble_phase = rng_setup.uniform(0.0, 2.0 * math.pi)

    idx = np.arange(num_samples)
    group = (idx // NUM_CHANNELS).astype(np.float64)
    channel = idx % NUM_CHANNELS
    num_groups = (num_samples + NUM_CHANNELS - 1) // NUM_CHANNELS

    # Azimuth: one value per group, shared by its channels.
    group_jitter = np.clip(rng_az.normal(0.0, JITTER_DEG, num_groups), -3 * JITTER_DEG, 3 * JITTER_DEG)
    az_deg = az0_deg + AZIMUTH_STEP_DEG * group + group_jitter[idx // NUM_CHANNELS]

    # Zenith of channel 0 (top of the band): drift + wobble, reflected inside the band's range.
    span = (_ZENITH_MAX_DEG - _ZENITH_MIN_DEG) - CHANNEL_ZENITH_OFFSETS_DEG[-1]  # 50.6 deg
    travel = span / SWEEP_GROUPS * group + WOBBLE_AMPLITUDE_DEG * (
        np.sin(2.0 * math.pi * group / WOBBLE_PERIOD_GROUPS + wobble_phase) - math.sin(wobble_phase))
    band_top = _ZENITH_MIN_DEG + _triangle(travel, span)
    sample_jitter = np.clip(rng_el.normal(0.0, JITTER_DEG, num_samples), -3 * JITTER_DEG, 3 * JITTER_DEG)
    zenith_deg = band_top + np.asarray(CHANNEL_ZENITH_OFFSETS_DEG)[channel] + sample_jitter
    zenith_deg = np.clip(zenith_deg, _ZENITH_MIN_DEG, _ZENITH_MAX_DEG)

    az = np.deg2rad(np.mod(az_deg + 180.0, 360.0) - 180.0).astype(np.float32)
    # float32(pi) > pi: keep the cast inside [-pi, pi) however the rounding goes (pi is never a float32).
    az = np.clip(az, _f32_at_least(-math.pi), _f32_at_most(math.pi))
    el = np.deg2rad(90.0 - zenith_deg).astype(np.float32)
    el = np.clip(el, _f32_at_least(math.radians(ELEVATION_RANGE_DEG[0])),
                 _f32_at_most(math.radians(ELEVATION_RANGE_DEG[1])))
    return np.stack([az, el], axis=-1)


def firing_times_s(num_samples: int, points_per_s: float = POINTS_PER_S) -> np.ndarray:
    """Firing time of each sample of a table, s, shape (num_samples,) float64.

    The four samples of a group share one time; groups are ``NUM_CHANNELS / points_per_s`` apart.
    """
    return (np.arange(num_samples) // NUM_CHANNELS) * (NUM_CHANNELS / points_per_s)


@functools.lru_cache(maxsize=1)
def cached_pattern() -> np.ndarray:
    """The default table (``make_pattern()``: 600 000 samples, seed 0), built once per process.

    The returned array is shared and read-only; copy it before modifying.
    """
    pattern = make_pattern()
    pattern.setflags(write=False)
    return pattern


def pattern_frame(pattern: np.ndarray, frame_index: int, rays_per_frame: int = RAYS_PER_FRAME) -> np.ndarray:
    """Rays of one policy step: rows [k * rays, (k + 1) * rays) of the table, modulo its length.

    Args:
        pattern: (M, 2) table from ``make_pattern``, M >= 1.
        frame_index: policy-step counter k (any integer; negative counts back from the end).
        rays_per_frame: rays per frame (may exceed M: the table then repeats within the frame).

    Returns:
        (rays_per_frame, 2) copy of the selected rows, same dtype as ``pattern``.
    """
    m = len(pattern)
    if m == 0:
        raise ValueError("pattern is empty")
    rows = (int(frame_index) * rays_per_frame + np.arange(rays_per_frame)) % m
    return pattern[rows]


def directions_sensor_frame(az_el: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
    """Unit ray directions in the sensor frame (x forward, y left, z up).

    Args:
        az_el: (..., 2) azimuth and elevation, rad (numpy array or torch tensor).

    Returns:
        (..., 3) unit vectors (cos el cos az, cos el sin az, sin el), same type, dtype and device.
    """
    if isinstance(az_el, torch.Tensor):
        az, el = az_el[..., 0], az_el[..., 1]
        cos_el = torch.cos(el)
        return torch.stack([cos_el * torch.cos(az), cos_el * torch.sin(az), torch.sin(el)], dim=-1)
    az_el = np.asarray(az_el)
    az, el = az_el[..., 0], az_el[..., 1]
    cos_el = np.cos(el)
    return np.stack([cos_el * np.cos(az), cos_el * np.sin(az), np.sin(el)], axis=-1)
