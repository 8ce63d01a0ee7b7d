"""PRISM: a NumPy/Numba discrete element engine for angular rock particles and wire structures.

SI units throughout (m, kg, s, N, Pa). Quaternions are (w, x, y, z), body → space.
"""
__version__ = "0.1.0"
