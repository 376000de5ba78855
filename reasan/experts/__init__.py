"""Experts that see the simulator's truth, and their distillation into the deployed networks.

``safety``: the privileged control-barrier-function filter (the shield's teacher); ``ray_cbf``: the same filter
over the 180 rays alone (a shield without learning); ``teacher``: the expert as an rsl-rl teacher model over a
privileged observation group; ``distill``: the distillation agent config and checkpoint conversions.
"""
