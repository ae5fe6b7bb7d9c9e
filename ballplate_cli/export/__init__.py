"""Export a sampled controller for the lab's hardware (``ballplate export``).

:mod:`.plan` takes the controller of a config from the objects the simulation uses,
:mod:`.csource` writes it as portable C99 (:mod:`.pyc` translates the plant terms the
sliding-mode law needs), :mod:`.vectors` records input/output test vectors from the compiled
loop's own controller, :mod:`.toolchain` builds and measures the C code with the host's
compiler, :mod:`.sil` runs the compiled C controller inside the simulated closed loop, and
:mod:`.c` puts it together (:func:`~ballplate_cli.export.c.export_c`).
"""
