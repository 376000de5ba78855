"""Experts that see the simulator's truth, and their distillation into the deployed networks.

``safety``: the privileged control-barrier-function filter (the shield's teacher); ``ray_cbf``: the same filter
over the 180 rays alone (a shield without learning); ``predictive``: a filter that follows candidate commands over
a short horizon, ``ray_predictive``: it over the rays (a second shield without learning); ``teacher``: the expert
as an rsl-rl teacher model over a privileged observation group (and the ray filter as one over the student's own observations); ``guidance``: the
map expert (follows a scene's guidance field; the nav policy's teacher), ``guidance_map``: its ground-truth map of a
layout, ``nav_expert``: it as teacher and scenario system; ``distill``: the distillation agent configs and
checkpoint conversions.
"""
