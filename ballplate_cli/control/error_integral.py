"""The controller states of the thesis's controllers: the integrals of the position errors.

Its own module, importing nothing of the package: the loop calls :func:`position_error_integral`
directly where it fills the controller-state slot (through :mod:`ballplate_cli.loop.components`),
so this file is among the sources of the loop's compiled code, and nothing else of ``control``
is.
"""

from numba import njit


@njit(cache=True, inline="always")
def position_error_integral(t, z, ref, cp, dz):
    """Controller states = integrals of the position errors, d/dt int e_p = p_s - p (3.4)."""
    dz[8] = ref[0] - z[0]
    dz[9] = ref[6] - z[4]
