"""Control allocation: exponential law (eq. 27), mixing, asymmetric saturation with differential priority."""
from firmware_py.flight.allocation.allocator import Allocator, exp_law, mix_pair

__all__ = ["Allocator", "exp_law", "mix_pair"]
