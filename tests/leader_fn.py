"""A ``python`` leader used by tests: the paper's first circle leader written as a plain Python function."""

import math


def circle0(t: float):
    th = 0.5 * t
    c, s = math.cos(th), math.sin(th)
    return ([1.5 * c, 1.5 * s], [-0.75 * s, 0.75 * c], [-0.375 * c, -0.375 * s])
