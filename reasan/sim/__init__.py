"""Batched MuJoCo simulation: N worlds of one MjModel, torch tensors out."""

from reasan.sim.batched import BatchedSim, make_sim, resolve_backend

__all__ = ["BatchedSim", "make_sim", "resolve_backend"]
