"""
The package's numba kernels, compiled when imported: ``python -m lqrfl_ros.core.compiled``.

Numba keeps the machine code beside each kernel's module (or in the user's cache directory
where the install is not writable), so only the first import on a machine or install
compiles, for several seconds; later ones load it. ``make venv`` runs this once, and so
should a deployment after installing, so that no node compiles while it starts.
"""

import importlib
import time

# Every module that defines a numba kernel.
KERNEL_MODULES = ('lqrfl_ros.core.control.newton_kleinman', 'lqrfl_ros.core.fuzzy.mamdani')


def main():
    """Import (compile, or load from the cache) every kernel module; say how long each took."""
    for name in KERNEL_MODULES:
        start = time.monotonic()
        importlib.import_module(name)
        print(f'{name}: ready in {time.monotonic() - start:.1f} s')


if __name__ == '__main__':
    main()
