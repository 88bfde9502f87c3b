"""The files of a scenario as SUMO reads them, what in them a run may not do, and the checked copy
SUMO is handed (docs/architecture.md, "SUMO options" and "Threat model").

One reading. A route or additional file is read with its ``<include href=...>`` elements resolved
as SUMO resolves them (relative to the including file, at any depth, gzip decompressed): each
include is replaced by the children of the included file's root. Every check of the plugin, and
``aif-sumo check``'s listing, works on that expanded tree (:class:`XmlInput`), and SUMO is given
that same tree (:func:`stage`), so that what SUMO loads is what was checked.

Allow-list. A sumocfg may set only the options in :data:`SAFE_OPTIONS`, by SUMO's canonical names
(those ``sumo --save-template`` writes); everything else, SUMO's synonyms (``tripinfo``,
``vehroutes``, ``ndump``, ...) and one-letter forms (``l``, ``C``) included, is refused with exit 2.

Output-bearing attributes. A route or additional file may not name a file of its own
(:func:`check_no_files`): no ``file``, ``output``, ``dest`` or ``*File`` attribute (detectors,
mean data, probes, calibrators, variable speed signs, rerouters, timed events, images; the list
of SUMO's additional-file schema, ``SUMO_HOME/data/xsd``), and no vehicle or vType param that
switches on a device writing files (``has.<device>.device`` outside :data:`SAFE_DEVICES`) or
names a device's file (``device.*.file``, ``device.*.output*``). They are refused, not rewritten:
the run's own files are its outputs.
"""
from __future__ import annotations

import gzip
import hashlib
import os
import re
import shutil
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import UserError
from .sumo_home import sumo_binary

#: sumocfg options a run passes to SUMO, by SUMO's canonical name (``sumo --save-template``):
#: what ordinary scenarios set, none of which writes a file, opens a port or reads a file the
#: plugin has not checked. The file options are read and checked by the plugin and handed to
#: SUMO as its checked copies (:func:`stage`).
SAFE_OPTIONS: frozenset[str] = frozenset((
    # input, read by the plugin
    "net-file", "route-files", "additional-files", "junction-taz",
    # time
    "begin", "end", "step-length",
    # processing
    "step-method.ballistic", "extrapolate-departpos", "lateral-resolution", "route-steps",
    "no-internal-links", "ignore-junction-blocker", "ignore-accidents",
    "collision.action", "collision.stoptime", "collision.check-junctions",
    "collision.check-junctions.mingap", "collision.mingap-factor", "intermodal-collision.action",
    "intermodal-collision.stoptime", "keep-after-arrival", "max-num-vehicles", "max-num-teleports",
    "scale", "time-to-teleport", "time-to-teleport.highways", "time-to-teleport.highways.min-speed",
    "time-to-teleport.disconnected", "time-to-teleport.remove", "time-to-teleport.remove-constraint",
    "time-to-teleport.bidi", "time-to-teleport.railsignal-deadlock", "time-to-teleport.ride",
    "waiting-time-memory", "startup-wait-threshold", "max-depart-delay", "sloppy-insert",
    "eager-insert", "emergency-insert", "insertion-checks", "random-depart-offset",
    "lanechange.duration", "lanechange.overtake-right", "tls.all-off", "tls.actuated.show-detectors",
    "tls.actuated.jam-threshold", "tls.actuated.detector-length", "tls.delay_based.detector-range",
    "tls.yellow.min-decel", "slope-centered", "time-to-impatience", "default.departspeed",
    "default.departlane", "default.action-step-length", "default.carfollowmodel", "default.speeddev",
    "default.emergencydecel", "emergencydecel.warning-threshold", "parking.maneuver",
    "use-stop-ended", "use-stop-started", "mapmatch.distance", "mapmatch.junctions",
    # routing
    "routing-algorithm", "weights.random-factor", "weights.random-factor.dynamic",
    "weights.minor-penalty", "weights.tls-penalty", "weights.priority-factor",
    "weights.separate-turns", "weights.turnaround-penalty", "weights.reversal-penalty",
    "device.rerouting.probability", "device.rerouting.explicit", "device.rerouting.deterministic",
    "device.rerouting.period", "device.rerouting.pre-period", "device.rerouting.adaptation-weight",
    "device.rerouting.adaptation-steps", "device.rerouting.adaptation-interval",
    "device.rerouting.threshold.factor", "device.rerouting.threshold.constant",
    "device.rerouting.with-taz", "device.rerouting.mode", "device.rerouting.synchronize",
    # pedestrians
    "pedestrian.model", "pedestrian.timegap-crossing", "pedestrian.striping.stripe-width",
    "pedestrian.striping.dawdling", "pedestrian.striping.mingap-to-vehicle",
    "pedestrian.striping.jamtime", "pedestrian.striping.jamtime.crossing",
    "pedestrian.striping.jamtime.narrow", "pedestrian.striping.reserve-oncoming",
    "pedestrian.striping.reserve-oncoming.junctions", "pedestrian.striping.walkingarea-detail",
    # report: console only (the run passes its own log options)
    "no-step-log", "step-log.period", "no-warnings", "aggregate-warnings", "duration-log.disable",
    # random: --seed wins over it on SUMO's command line
    "seed",
))

#: options of sumo-gui only, allowed in ``aif-sumo run --gui``; ``gui-settings-file`` is read,
#: checked (:func:`check_gui_settings`) and handed over as the checked copy. sumo-gui's other
#: file options (``edgedata-files``, ``alternative-net-file``, ``selection-file``) are not
#: allowed: SUMO would read files the plugin has not (docs/architecture.md, "SUMO options")
GUI_OPTIONS: frozenset[str] = frozenset((
    "start", "quit-on-end", "delay", "gui-settings-file", "game", "game.mode", "breakpoints",
    "window-size", "window-pos", "demo", "disable-textures", "registry-viewport",
    "tracker-interval"))
#: the GUI options that name files to read, resolved against the sumocfg's directory
GUI_FILE_OPTIONS = ("gui-settings-file",)
#: the file options the plugin reads and hands to SUMO as checked copies
INPUT_FILE_OPTIONS = ("net-file", "route-files", "additional-files")

#: why the commonest refused options are refused; any other: "is not an option aif-sumo passes"
REFUSAL_REASONS: dict[str, str] = {
    **dict.fromkeys(("remote-port", "num-clients", "traci-server"),
                    "opens a TraCI server port: the run would wait for a client"),
    **dict.fromkeys(("save-configuration", "save-configuration.relative", "save-template",
                     "save-schema", "save-commented", "print-options", "help", "version",
                     "configuration-file", "C"),
                    "makes SUMO write a file or print and exit instead of simulating"),
    "random": "draws a random seed, but --seed sets it (the same seed must give the same trace)",
    **dict.fromkeys(GUI_OPTIONS, "is an option of sumo-gui, not of a headless run"),
}

#: devices a vehicle or vType param ``has.<device>.device`` may switch on: none writes a file
SAFE_DEVICES = frozenset(("rerouting", "driverstate", "bluelight", "glosa", "friction"))
_FILE_ATTRIBUTE = re.compile(r"^(file|output|dest)$|File$|Output$")
_DEVICE_FILE_PARAM = re.compile(r"^device\.[^.]+\..*(file|output)", re.IGNORECASE)
_HAS_DEVICE_PARAM = re.compile(r"^has\.([^.]+)\.device$")
MAX_INCLUDE_DEPTH = 16  # SUMO has no limit; a deeper chain is a loop in all but name


def _local(tag) -> str:
    return tag.rsplit("}", 1)[-1] if isinstance(tag, str) else ""


def check_sumo_options(options: dict[str, str], cfg: Path, allow: frozenset[str] = frozenset()) -> None:
    """UserError naming the first option of a sumocfg not in :data:`SAFE_OPTIONS` (or ``allow``:
    a GUI run passes :data:`GUI_OPTIONS`); a synonym is named with its canonical name."""
    for name in options:
        if name in SAFE_OPTIONS or name in allow:
            continue
        canonical = sumo_synonyms().get(name)
        if canonical in SAFE_OPTIONS or canonical in allow:
            reason = f"is SUMO's other name for <{canonical}>: write it as <{canonical}>"
        elif canonical:
            reason = f"(SUMO's other name for <{canonical}>) {_refusal(canonical)}"
        else:
            reason = _refusal(name)
        raise UserError(f"{cfg}: option <{name}> {reason}; remove it from the configuration "
                        f"(the run writes trace.csv, summary.csv and sumo.log into --out)")


def _refusal(name: str) -> str:
    """Why a canonical option name outside the allow-list is refused."""
    if name in REFUSAL_REASONS:
        return REFUSAL_REASONS[name]
    if ("output" in name or "dump" in name or name.endswith((".file", "-log", ".files"))
            or name.startswith(("log", "save-state", "output-", "device."))):
        return "writes files outside the run directory (or switches on a device that does)"
    return ("is not an option aif-sumo passes to SUMO (the options a sumocfg may set are listed "
            "in docs/architecture.md, \"SUMO options\")")


def sumo_template() -> dict[str, dict[str, str]]:
    """SUMO's own list of its options, from ``sumo --save-template``: canonical name -> its
    ``type``, ``synonymes`` (space-separated, the one-letter forms among them) and ``help``;
    empty if the sumo binary cannot be run. Read on the error path only (a subprocess)."""
    import subprocess
    import tempfile

    binary = sumo_binary("sumo")
    if binary is None:
        return {}
    with tempfile.TemporaryDirectory(prefix="aif-sumo-template-") as tmp:
        target = Path(tmp) / "template.xml"
        try:
            subprocess.run([binary, "--save-template", str(target)], capture_output=True,
                           timeout=30, check=True)
            root = ET.parse(target).getroot()
        except (OSError, subprocess.SubprocessError, ET.ParseError):
            return {}
    return {_local(e.tag): dict(e.attrib) for e in root.iter() if "type" in e.attrib}


def sumo_synonyms() -> dict[str, str]:
    """Each of SUMO's synonyms and one-letter forms -> the canonical option name."""
    return {syn: name for name, attrs in sumo_template().items()
            for syn in attrs.get("synonymes", "").split()}


# -- reading ---------------------------------------------------------------------------------------
def read_bytes(path: Path, what: str) -> bytes:
    """The content of ``path``, decompressed if it ends in ``.gz`` (as SUMO reads it); UserError
    naming the file if it is missing or unreadable."""
    try:
        if not path.is_file():
            raise UserError(f"{path}: {what} not found")
        if path.suffix == ".gz":
            with gzip.open(path, "rb") as fh:
                return fh.read()
        return path.read_bytes()
    except EOFError:
        raise UserError(f"{path}: the {what} is a truncated gzip file") from None
    except OSError as exc:  # gzip.BadGzipFile, a name too long, a loop of links, ...
        raise UserError(f"{str(path)[:200]}: cannot read the {what}: {exc.strerror or exc}") from None


def parse_bytes(data: bytes, path: Path, what: str) -> ET.Element:
    """The root element of an XML document read from ``path``, or a UserError naming the file and
    line."""
    try:
        return ET.fromstring(data)
    except ET.ParseError as exc:
        line, col = getattr(exc, "position", (0, 0))
        raise UserError(f"{path}:{line}: malformed XML in the {what} (column {col}): "
                        f"{str(exc).split(':')[0]}") from None


@dataclass
class XmlInput:
    """A route or additional file with its includes expanded (the module docstring).

    ``root``: the expanded tree; ``files``: the file and every file it includes, in reading
    order; ``origin(elem)``: the file an element was written in.
    """

    path: Path
    what: str  # "route file" / "additional file"
    root: ET.Element
    files: tuple[Path, ...]
    _origins: dict[int, Path] = field(default_factory=dict, repr=False)

    def origin(self, elem: ET.Element) -> Path:
        return self._origins.get(id(elem), self.path)

    def iter(self):
        """(element, the file it was written in) for every element of the expanded tree."""
        for elem in self.root.iter():
            yield elem, self.origin(elem)


def read_input(path: Path, what: str) -> XmlInput:
    """Read a route or additional file as SUMO does: includes resolved and expanded in place. A
    missing or unreadable included file is bad input naming the including file and the href
    (SUMO itself would log "Cannot read file" and run on without its content)."""
    root = parse_bytes(read_bytes(path, what), path, what)
    inp = XmlInput(path, what, root, (path,))
    files = [path]
    _expand(root, path, (path.resolve(),), files, inp._origins, what)
    inp.files = tuple(files)
    return inp


def _expand(elem: ET.Element, path: Path, chain: tuple[Path, ...], files: list[Path],
            origins: dict[int, Path], what: str) -> None:
    children = []
    for child in list(elem):
        if _local(child.tag) != "include":
            origins[id(child)] = path
            _expand(child, path, chain, files, origins, what)
            children.append(child)
            continue
        href = child.get("href")
        if not href:
            raise UserError(f"{path}: an <include> without href=...; name the file to include")
        target = path.parent / href
        where = f"{path}: <include href=\"{href}\">"
        if target.resolve() in chain or len(chain) > MAX_INCLUDE_DEPTH:
            raise UserError(f"{where} includes itself (through {' -> '.join(p.name for p in chain)}); "
                            f"remove the loop")
        try:
            found = target.is_file()
        except OSError:
            found = False
        if not found:
            raise UserError(f"{where}: {target} not found; SUMO would log \"Cannot read file\" and "
                            f"run without its content: fix the href (relative to the including "
                            f"file's directory, {path.parent})")
        sub = parse_bytes(read_bytes(target, f"file included by {path}"), target, what)
        files.append(target)
        _expand(sub, target, chain + (target.resolve(),), files, origins, what)
        for grandchild in sub:
            origins.setdefault(id(grandchild), target)
            children.append(grandchild)
    elem[:] = children


def check_no_files(inp: XmlInput) -> None:
    """UserError naming the file, element and attribute (or param) of the first output-bearing
    attribute of a route or additional file (the module docstring)."""
    for elem, origin in inp.iter():
        tag = _local(elem.tag)
        owner = f"<{tag} id=\"{elem.get('id')}\">" if elem.get("id") else f"<{tag}>"
        for attr, value in elem.attrib.items():
            name = _local(attr)
            if _FILE_ATTRIBUTE.search(name):
                raise UserError(f"{origin}: {owner} has {name}=\"{value}\": a file SUMO would "
                                f"write or read besides the checked scenario; remove the "
                                f"attribute (and the element if it needs it): a run writes only "
                                f"into --out")
        if tag == "param":
            key = elem.get("key", "")
            has = _HAS_DEVICE_PARAM.match(key)
            if (has and has.group(1) not in SAFE_DEVICES) or _DEVICE_FILE_PARAM.match(key):
                raise UserError(f"{origin}: <param key=\"{key}\"> switches on a SUMO device that "
                                f"writes files (or names its file); remove it: a run writes only "
                                f"into --out (devices allowed: {', '.join(sorted(SAFE_DEVICES))})")


def check_gui_settings(path: Path) -> bytes:
    """The bytes of a ``gui-settings-file``; UserError if it asks sumo-gui for a ``<snapshot>``
    (a picture written wherever its ``file`` says)."""
    data = read_bytes(path, "gui-settings-file")
    root = parse_bytes(data, path, "gui-settings-file")
    for elem in root.iter():
        if _local(elem.tag) == "snapshot":
            raise UserError(f"{path}: <snapshot file=\"{elem.get('file', '')}\"> writes a picture "
                            f"outside the run directory; remove it (aif-sumo run --gui "
                            f"--screenshots DIR saves them into a directory you choose)")
    return data


# -- the checked copy SUMO reads ---------------------------------------------------------------
def stage(scenario, directory: Path) -> tuple[Path, dict[str, str]]:
    """Write the checked scenario into ``directory`` (private, created by the caller); return
    the sumocfg SUMO is to load and a map from each copy's path to the file it copies (for SUMO's
    messages). The copies: the net's bytes as read (their hash checked against the ones the
    plugin read), each route and additional file as its expanded tree, and a sumocfg of the
    allowed options by canonical name with these copies' absolute paths."""
    directory = Path(directory)
    names: dict[str, str] = {}
    net_copy = directory / "net.net.xml"
    net_bytes = read_bytes(scenario.net_file, "net file")
    if scenario.net_sha256 and hashlib.sha256(net_bytes).hexdigest() != scenario.net_sha256:
        raise UserError(f"{scenario.net_file}: the net file changed after it was checked; run again")
    _write_private(net_copy, net_bytes)
    names[str(net_copy)] = str(scenario.net_file)
    copies: dict[str, list[str]] = {"route-files": [], "additional-files": []}
    for i, inp in enumerate(scenario.inputs):
        option = "route-files" if inp.what == "route file" else "additional-files"
        copy = directory / f"{i:02d}_{option.split('-')[0]}.xml"
        _write_private(copy, ET.tostring(inp.root, encoding="utf-8", xml_declaration=True))
        copies[option].append(str(copy))
        names[str(copy)] = str(inp.path)
    values = {name: value for name, value in scenario.options.items() if name not in INPUT_FILE_OPTIONS}
    values["net-file"] = str(net_copy)
    for option, paths in copies.items():
        if paths:
            values[option] = ",".join(paths)
    for option in GUI_FILE_OPTIONS:
        if option in values:
            values[option] = ",".join(str(p.resolve()) for p in _file_list(values[option], scenario.sumocfg))
    if "gui-settings-file" in values:
        settings = directory / "gui-settings.xml"
        _write_private(settings, check_gui_settings(Path(values["gui-settings-file"])))
        values["gui-settings-file"] = str(settings)
    cfg = ET.Element("configuration")
    for name, value in values.items():
        ET.SubElement(cfg, name, value=value)
    staged = directory / "scenario.sumocfg"
    _write_private(staged, ET.tostring(cfg, encoding="utf-8", xml_declaration=True))
    names[str(staged)] = str(scenario.sumocfg)
    return staged, names


def _file_list(text: str, cfg: Path) -> list[Path]:
    return [(cfg.parent / part.strip()) for part in text.split(",") if part.strip()]


def _write_private(path: Path, data: bytes) -> None:
    """Write a new file only this user can read, never through an existing name."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o600)
    with os.fdopen(fd, "wb") as fh:
        fh.write(data)


# -- private temporary directories -------------------------------------------------------------
def held_directory(prefix: str) -> tuple[Path, int]:
    """A new private directory (mode 0700) under the system's temporary directory, and the
    descriptor of the ``flock`` it holds while in use: :func:`remove_stale_directories` removes
    one whose process was killed (SIGKILL), and only such. Release with :func:`release_directory`.
    First removes the stale ones of ``prefix``."""
    import fcntl
    import tempfile

    from .outputs import LOCK_FILE

    remove_stale_directories(prefix)
    # made under a hidden name and renamed once locked: another process's clean-up never sees
    # it between its creation and its lock
    hidden = Path(tempfile.mkdtemp(prefix="." + prefix))
    path = hidden.with_name(hidden.name[1:])
    claimed = False
    try:
        fd = os.open(hidden / LOCK_FILE, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC,
                     0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            os.mkdir(path, 0o700)  # claims the name; the rename then replaces the empty directory
            claimed = True
            os.rename(hidden, path)
        except BaseException:
            os.close(fd)
            raise
    except BaseException:
        # (a signal between the claim and the rename leaves the claimed name: it goes too)
        shutil.rmtree(hidden, ignore_errors=True)
        if claimed:
            shutil.rmtree(path, ignore_errors=True)
        raise
    return path, fd


def release_directory(path: Path, fd: int) -> None:
    """Remove a :func:`held_directory` and drop its lock."""
    shutil.rmtree(path, ignore_errors=True)
    os.close(fd)


def remove_stale_directories(prefix: str) -> list[Path]:
    """Remove this user's :func:`held_directory` directories of ``prefix`` whose lock nobody
    holds; returns them. One without a lock file, or still under its hidden name, is left alone
    for an hour: its process may be just creating it."""
    import fcntl
    import stat
    import tempfile
    import time

    from .outputs import LOCK_FILE

    removed = []
    temp = Path(tempfile.gettempdir())
    for path in [*temp.glob(prefix + "*"), *temp.glob("." + prefix + "*")]:
        try:
            st = os.lstat(path)
            if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid():
                continue
            if path.name.startswith(".") and time.time() - st.st_mtime < 3600:
                continue
            try:
                fd = os.open(path / LOCK_FILE, os.O_RDWR | os.O_NOFOLLOW | os.O_CLOEXEC)
            except FileNotFoundError:
                if time.time() - st.st_mtime < 3600:
                    continue
                fd = None
            try:
                if fd is not None:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                shutil.rmtree(path, ignore_errors=True)
                removed.append(path)
            except BlockingIOError:
                pass
            finally:
                if fd is not None:
                    os.close(fd)
        except OSError:
            continue
    return removed
