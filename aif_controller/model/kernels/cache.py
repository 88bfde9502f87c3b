"""numba's cache of the kernels, keyed on the sources of every kernel module.

numba keys a kernel's cache on the source of its own module alone, so that a kernel that
inlines one of another module (every kernel calls :mod:`.frame` or :mod:`.libm`, and
:func:`.prediction.predict` compiles :mod:`.norms` into itself) would be loaded stale from the
cache after a change to that other module: a ``git pull`` or an upgrade that changes
``norms.py`` alone would run the old norms. :func:`install` puts a locator in front of numba's
own that stamps every kernel's cache with the digest of all the modules of this package, so
that a change to any of them recompiles them all. It is numba's own in-tree (``__pycache__``)
or ``NUMBA_CACHE_DIR`` locator otherwise; kernels of other packages are left to numba.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

HERE = Path(__file__).resolve().parent


def package_digest(directory: Path = HERE) -> str:
    """SHA-256 (hex) of the names and bytes of every ``.py`` file of ``directory``, by name."""
    h = hashlib.sha256()
    for path in sorted(directory.glob("*.py")):
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def install() -> None:
    """Put the package-stamped locators first in numba's list (once; a numba without that
    list, or with another layout, keeps its own and the caveat of the module docstring)."""
    try:
        from numba.core import caching
    except ImportError:
        return

    def find(name):  # numba 0.60 names them with a leading underscore, 0.68 without
        return getattr(caching, name, None) or getattr(caching, "_" + name, None)

    impl = find("CacheImpl")
    bases = (find("UserProvidedCacheLocator"), find("InTreeCacheLocator"))
    if impl is None or None in bases or not isinstance(getattr(impl, "_locator_classes", None), list):
        return
    if any(getattr(c, "_aif_package", False) for c in impl._locator_classes):
        return
    stamp = package_digest()

    def stamped(base):
        class Locator(base):
            _aif_package = True

            @classmethod
            def from_function(cls, py_func, py_file):
                if Path(os.path.abspath(py_file)).parent != HERE:
                    return None
                return super().from_function(py_func, py_file)

            def get_source_stamp(self):
                return stamp

        Locator.__name__ = Locator.__qualname__ = f"Package{base.__name__}"
        return Locator

    impl._locator_classes = [stamped(b) for b in bases] + list(impl._locator_classes)
