"""The operating system's share of "nothing is written outside ``--out``" (docs/architecture.md,
"Threat model"): Linux Landlock, where the kernel offers it (5.13 and later).

:func:`confine_writes` restricts the calling process (and the threads and processes it starts
afterwards) so that it may create, write, truncate, rename or remove files only beneath the given
directories; reading stays allowed everywhere. It cannot be undone, so only a process that exists
for one simulation applies it: ``aif-sumo run`` as a program (:func:`is_program`), after its
output directory is claimed and before SUMO starts. On a kernel without Landlock (or another OS)
it does nothing and returns False: the checks of :mod:`.inputs` still hold, by construction of
what SUMO is handed, but the kernel does not enforce them a second time.

Through ``ctypes`` on the three Landlock system calls (no dependency); the ABI constants are
those of ``linux/landlock.h``.
"""
from __future__ import annotations

import ctypes
import os
import sys
from pathlib import Path

_SYS_CREATE_RULESET, _SYS_ADD_RULE, _SYS_RESTRICT_SELF = 444, 445, 446  # x86_64 and aarch64 alike
_CREATE_RULESET_VERSION = 1
_RULE_PATH_BENEATH = 1
_PR_SET_NO_NEW_PRIVS = 38
# linux/landlock.h, LANDLOCK_ACCESS_FS_*: the rights that change the file system (ABI 1), then
# REFER (ABI 2, links and renames across directories) and TRUNCATE (ABI 3)
_WRITE_ABI1 = sum(1 << bit for bit in (1, 4, 5, 6, 7, 8, 9, 10, 11, 12))
_REFER, _TRUNCATE = 1 << 13, 1 << 14


class _RulesetAttr(ctypes.Structure):
    _fields_ = [("handled_access_fs", ctypes.c_uint64)]


class _PathBeneathAttr(ctypes.Structure):
    _pack_ = 1
    _fields_ = [("allowed_access", ctypes.c_uint64), ("parent_fd", ctypes.c_int32)]


def _libc():
    libc = ctypes.CDLL(None, use_errno=True)
    libc.syscall.restype = ctypes.c_long
    return libc


def landlock_abi() -> int:
    """The kernel's Landlock ABI version; 0 where there is none (another OS, an older kernel, or
    Landlock switched off)."""
    if not sys.platform.startswith("linux"):
        return 0
    try:
        abi = _libc().syscall(_SYS_CREATE_RULESET, None, ctypes.c_size_t(0),
                              ctypes.c_uint32(_CREATE_RULESET_VERSION))
    except (OSError, AttributeError):
        return 0
    return max(int(abi), 0)


def is_program() -> bool:
    """Whether this process is the ``aif-sumo`` program (``python -m aif_controller`` or the
    ``aif-sumo`` script), not a library caller such as a test runner importing the package."""
    main = sys.modules.get("__main__")
    spec = getattr(main, "__spec__", None)
    return (getattr(spec, "name", "") == "aif_controller.__main__"
            or Path(sys.argv[0] if sys.argv else "").name == "aif-sumo")


def confine_writes(directories) -> bool:
    """Allow this process to change the file system only beneath ``directories`` (the existing
    ones); True if the kernel enforces it from now on, False where Landlock is unavailable."""
    abi = landlock_abi()
    if abi < 1:
        return False
    access = _WRITE_ABI1 | (_REFER if abi >= 2 else 0) | (_TRUNCATE if abi >= 3 else 0)
    libc = _libc()
    attr = _RulesetAttr(access)
    fd = libc.syscall(_SYS_CREATE_RULESET, ctypes.byref(attr), ctypes.c_size_t(ctypes.sizeof(attr)),
                      ctypes.c_uint32(0))
    if fd < 0:
        return False
    try:
        for directory in dict.fromkeys(str(Path(d).resolve()) for d in directories):
            if not os.path.isdir(directory):
                continue
            dir_fd = os.open(directory, os.O_PATH | os.O_DIRECTORY | os.O_CLOEXEC)
            try:
                rule = _PathBeneathAttr(access, dir_fd)
                if libc.syscall(_SYS_ADD_RULE, ctypes.c_int(fd), ctypes.c_int(_RULE_PATH_BENEATH),
                                ctypes.byref(rule), ctypes.c_uint32(0)) != 0:
                    return False
            finally:
                os.close(dir_fd)
        if libc.prctl(_PR_SET_NO_NEW_PRIVS, 1, 0, 0, 0) != 0:
            return False
        return libc.syscall(_SYS_RESTRICT_SELF, ctypes.c_int(fd), ctypes.c_uint32(0)) == 0
    finally:
        os.close(fd)


def run_directories(out_dir: Path) -> list[Path]:
    """What a run may write beneath: its directory, the temporary directory (SUMO's checked copy,
    :func:`.inputs.stage`), the package's own tree (numba's and Python's caches, ``__pycache__``),
    numba's cache directory if one is set, and ``/dev`` (``/dev/null``)."""
    import tempfile

    package = Path(__file__).resolve().parents[1]
    dirs = [Path(out_dir), Path(tempfile.gettempdir()), package, Path("/dev")]
    if os.environ.get("NUMBA_CACHE_DIR"):
        dirs.append(Path(os.environ["NUMBA_CACHE_DIR"]))
    return dirs
