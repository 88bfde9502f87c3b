"""The kernels' numba cache is stamped with every kernel module's source (kernels/cache.py):
a kernel compiles other modules' kernels into itself, so that a change to one of them must
recompile it."""
from __future__ import annotations

import shutil

from aif_controller.model import kernels
from aif_controller.model.kernels import cache


def test_every_kernel_is_stamped_with_the_whole_package():
    stamp = cache.package_digest()
    for kernel in (kernels.predict, kernels.safety_rows, kernels.lane_terms, kernels.on_lanes):
        locator = kernel._cache._impl.locator
        assert getattr(type(locator), "_aif_package", False), type(locator)
        assert locator.get_source_stamp() == stamp


def test_a_change_to_any_module_changes_the_stamp(tmp_path):
    for path in sorted(cache.HERE.glob("*.py")):
        shutil.copy(path, tmp_path / path.name)
    before = cache.package_digest(tmp_path)
    assert before == cache.package_digest()
    # norms.py is compiled into prediction.predict: editing it alone must change predict's stamp
    norms = tmp_path / "norms.py"
    norms.write_text(norms.read_text() + "\n# changed\n")
    assert cache.package_digest(tmp_path) != before
    norms.unlink()
    assert cache.package_digest(tmp_path) != before  # a module removed
