"""A stranger's scenario is safe to run (docs/architecture.md, "Threat model"): the plugin reads
the scenario as SUMO does (includes, gzip), passes SUMO only the options it knows to be safe,
refuses every output-bearing attribute and device param, hands SUMO the checked copy, and bounds
the simulated time. SUMO's own lists (``sumo --save-template``, its additional-file schema) are
the source of the cases."""
from __future__ import annotations

import gzip
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from aif_controller.cosim import inputs
from aif_controller.cosim.scenario import GUI_OPTIONS, load_scenario
from aif_controller.errors import UserError
from conftest import read_csv, run_cli
from test_reliability import add_option, assert_error, li  # noqa: F401  (li is a fixture)

XS = "{http://www.w3.org/2001/XMLSchema}"


def sumo_home() -> Path:
    import sumo

    return Path(sumo.SUMO_HOME)


def routes_of(cfg: Path) -> Path:
    return cfg.with_name("noncompliant.rou.xml")


OTHER = re.compile(r'\s*<vehicle id="other".*?</vehicle>', re.S)


def move_other_into(cfg: Path, href: str, target: Path) -> None:
    """Move the vehicle 'other' (which carries the lateral incursion) out of the route file into
    ``target``, included by ``href``."""
    routes = routes_of(cfg)
    text = routes.read_text()
    other = OTHER.search(text).group(0)
    target.parent.mkdir(parents=True, exist_ok=True)
    data = f"<routes>{other}\n</routes>\n".encode()
    target.write_bytes(gzip.compress(data) if target.suffix == ".gz" else data)
    routes.write_text(text.replace(other, f'\n    <include href="{href}"/>'))


# -- one reading: includes ---------------------------------------------------------------------
def test_an_included_vehicles_maneuver_runs_and_check_lists_it(li, tmp_path):  # noqa: F811
    move_other_into(li, "other.xml", li.with_name("other.xml"))
    proc = run_cli("run", li, "--out", tmp_path / "o", "--controller", "constant")
    assert proc.returncode == 0, proc.stderr
    summary = read_csv(tmp_path / "o" / "summary.csv")[0]
    # the incursion ran: without it 'other' keeps its lane and there is no conflict
    assert summary["outcome"] != "no_conflict" and summary["first_conflict_time"], summary
    proc = run_cli("check", li)
    assert "other: lateral_incursion" in proc.stdout, proc.stdout
    assert "other: <vehicle>" in proc.stdout


def test_includes_resolve_relative_to_the_including_file_and_gzip(li):  # noqa: F811
    inner = li.parent / "sub" / "inner.xml"
    inner.parent.mkdir()
    inner.write_text('<routes><include href="../deep/other.xml.gz"/></routes>\n')
    move_other_into(li, "sub/inner.xml", li.parent / "deep" / "other.xml.gz")
    sc = load_scenario(li)
    assert "other" in sc.maneuvers
    assert sc.file_of("other") == li.parent / "sub" / ".." / "deep" / "other.xml.gz"
    assert [p.name for p in sc.inputs[0].files] == ["noncompliant.rou.xml", "inner.xml", "other.xml.gz"]


def test_a_missing_include_is_refused_naming_it(li, capfd, tmp_path):  # noqa: F811
    move_other_into(li, "nothere.xml", tmp_path / "elsewhere.xml")
    line = assert_error(capfd, 2, "run", li, "--out", tmp_path / "o", "--controller", "constant",
                        ("noncompliant.rou.xml", '<include href="nothere.xml">', "not found",
                         "Cannot read file"))
    assert not (tmp_path / "o" / "trace.csv").exists(), line


def test_an_include_loop_is_refused(li):  # noqa: F811
    a = li.with_name("a.xml")
    a.write_text('<routes><include href="b.xml"/></routes>')
    li.with_name("b.xml").write_text('<routes><include href="a.xml"/></routes>')
    move_other_into(li, "a.xml", tmp := li.with_name("unused.xml"))
    assert tmp.exists()
    with pytest.raises(UserError, match="includes itself"):
        load_scenario(li)


@pytest.mark.parametrize("bad_id", ["ot,her", "ot\"her", "ot'her"])
def test_sumos_refusal_of_an_id_is_exit_2_with_its_reason(li, capfd, tmp_path, bad_id):  # noqa: F811
    routes = routes_of(li)
    escaped = bad_id.replace('"', "&quot;").replace("'", "&apos;")
    routes.write_text(routes.read_text().replace('id="other"', f'id="{escaped}"'))
    assert_error(capfd, 2, "run", li, "--out", tmp_path / "o", "--controller", "constant",
                 ("Invalid vehicle id", "Contains invalid characters", "noncompliant.rou.xml"))


def add_vehicle(cfg: Path, attributes: str, vtype: str = "car") -> None:
    """Add a vehicle 'extra' of ``vtype`` ('fast': maxSpeed 50 m/s) on the westbound lane, away
    from the ego, to the route file."""
    routes = routes_of(cfg)
    routes.write_text(routes.read_text().replace("</routes>", (
        '    <vType id="fast" length="4.2" width="1.72" sigma="0" maxSpeed="50"/>\n'
        f'    <vehicle id="extra" type="{vtype}" route="westbound" depart="0" {attributes}/>\n'
        "</routes>")))


@pytest.mark.parametrize("attributes, reason", [
    ('departPos="9000"', "Invalid departPos 9000.00 given for vehicle 'extra'"),
    ('departPos="10" arrivalPos="9000"', "Vehicle 'extra' will not be able to arrive"),
])
def test_a_warning_that_drops_input_is_exit_2_with_sumos_reason_and_the_file(  # noqa: F811
        li, capfd, tmp_path, attributes, reason):
    add_vehicle(li, attributes)
    line = assert_error(capfd, 2, "run", li, "--out", tmp_path / "o", "--controller", "constant",
                        (reason, "(vehicle 'extra' is in", "noncompliant.rou.xml"))
    assert not (tmp_path / "o" / "trace.csv").exists(), line
    assert reason in (tmp_path / "o" / "sumo.log").read_text()
    proc = run_cli("check", li)  # its dry run is a run: the same refusal
    assert proc.returncode == 2 and reason in proc.stdout, proc.stdout


def test_a_harmless_warning_stays_in_sumo_log(li, tmp_path):  # noqa: F811
    add_vehicle(li, 'departPos="10" departSpeed="30"', vtype="fast")
    proc = run_cli("run", li, "--out", tmp_path / "o", "--controller", "constant")
    assert proc.returncode == 0 and "Warning" not in proc.stderr, proc.stderr
    assert "Choosing new speed factor" in (tmp_path / "o" / "sumo.log").read_text()


# -- SUMO options by an allow-list ---------------------------------------------------------------
def test_the_allow_list_is_of_sumos_canonical_names_and_reads_no_file_unchecked():
    template = inputs.sumo_template()
    assert len(template) > 300
    for name in inputs.SAFE_OPTIONS | GUI_OPTIONS:
        assert name in template, f"{name} is not one of SUMO's canonical option names"
        if template[name]["type"] == "FILE":
            assert name in inputs.INPUT_FILE_OPTIONS + inputs.GUI_FILE_OPTIONS, name
    for name in inputs.SAFE_OPTIONS:  # nothing allowed writes a file, by SUMO's own description
        assert "output" not in name and "save" not in template[name]["help"].lower(), name


@pytest.mark.parametrize("name, value", [
    ("tripinfo", "t.xml"), ("vehroutes", "v.xml"), ("ndump", "n.xml"), ("netstate", "n.xml"),
    ("summary", "s.xml"), ("l", "l.txt"), ("C", "c.sumocfg"), ("no-such-option", "1"),
    ("device.ssm.probability", "1"), ("device.rerouting.output", "r.xml"), ("threads", "2"),
    ("ignore-route-errors", "true"), ("gui-testing.setting-output", "g.xml"),
])
def test_synonyms_one_letter_forms_devices_and_unknown_options_are_refused(li, capfd, tmp_path,  # noqa: F811
                                                                             name, value):
    add_option(li, name, value)
    cwd_before = set(li.parent.iterdir())
    assert_error(capfd, 2, "run", li, "--out", tmp_path / "o", "--controller", "constant",
                 (f"option <{name}>",))
    assert set(li.parent.iterdir()) == cwd_before


@pytest.mark.parametrize("name", ["edgedata-files", "alternative-net-file", "selection-file"])
def test_sumo_guis_unchecked_file_options_are_refused_in_a_gui_run(li, name):  # noqa: F811
    li.with_name("x.xml").write_text("<data/>")
    add_option(li, name, "x.xml")
    with pytest.raises(UserError, match=name):
        load_scenario(li, allow_options=GUI_OPTIONS)


def test_a_synonym_of_an_allowed_option_names_the_canonical_one(li, capfd, tmp_path):  # noqa: F811
    short = next(s for s, c in inputs.sumo_synonyms().items() if c == "begin")  # SUMO's "b"
    li.write_text(li.read_text().replace('<begin value="0"/>', f'<{short} value="0"/>'))
    assert_error(capfd, 2, "run", li, "--out", tmp_path / "o", "--controller", "constant",
                 (f"<{short}>", "write it as <begin>"))


def test_a_gui_settings_file_with_a_snapshot_is_refused_for_a_gui_run(li, tmp_path):  # noqa: F811
    settings = li.with_name("view.xml")
    settings.write_text(f'<viewsettings><snapshot file="{tmp_path}/shot.png" time="1"/>'
                        f'</viewsettings>')
    add_option(li, "gui-settings-file", "view.xml")
    with pytest.raises(UserError, match="<snapshot"):
        load_scenario(li, allow_options=GUI_OPTIONS)
    settings.write_text('<viewsettings><delay value="20"/></viewsettings>')
    assert load_scenario(li, allow_options=GUI_OPTIONS).options["gui-settings-file"] == "view.xml"


# -- output-bearing attributes -------------------------------------------------------------------
def schema_file_attributes() -> list[tuple[str, str]]:
    """(element, attribute) of SUMO's additional-file schema for every attribute naming a file."""
    root = ET.parse(sumo_home() / "data" / "xsd" / "additional_file.xsd").getroot()
    types = {}
    for ct in root.iter(XS + "complexType"):
        names = [a.get("name") for a in ct.iter(XS + "attribute")
                 if a.get("name") and re.search(r"file|output|^dest$", a.get("name"), re.I)]
        if names and ct.get("name"):
            types[ct.get("name")] = names
    out = sorted({(el.get("name"), attr) for el in root.iter(XS + "element")
                  if el.get("type") in types for attr in types[el.get("type")]})
    assert len(out) >= 15, out
    return out


def add_additional(cfg: Path, body: str) -> Path:
    add = cfg.with_name("add.xml")
    add.write_text(f"<additional>\n{body}\n</additional>\n")
    text = cfg.read_text()
    cfg.write_text(text.replace("</input>", '    <additional-files value="add.xml"/>\n    </input>'))
    return add


@pytest.mark.parametrize("element, attribute", schema_file_attributes())
def test_every_file_attribute_of_the_additional_schema_is_refused(li, tmp_path, element,  # noqa: F811
                                                                    attribute):
    add_additional(li, f'<{element} id="d" lane="east_0" pos="5" freq="1" period="1" '
                       f'{attribute}="{tmp_path}/out.xml"/>')
    with pytest.raises(UserError) as err:
        load_scenario(li)
    message = str(err.value)
    assert "add.xml" in message and f"<{element}" in message and f"{attribute}=" in message


@pytest.mark.parametrize("param", [
    '<param key="has.ssm.device" value="true"/>',
    '<param key="device.ssm.file" value="/tmp/ssm.xml"/>',
    '<param key="has.toc.device" value="true"/>',
    '<param key="device.rerouting.output" value="r.xml"/>',
])
@pytest.mark.parametrize("owner", ["vType", "vehicle"])
def test_device_params_that_write_are_refused(li, param, owner):  # noqa: F811
    routes = routes_of(li)
    pattern = r'(<vType id="car"[^>]*?)/>' if owner == "vType" else r'(<vehicle id="other"[^>]*>)'
    text = routes.read_text()
    replacement = (r"\1>" + param + "</vType>") if owner == "vType" else (r"\1" + param)
    routes.write_text(re.sub(pattern, replacement, text, count=1, flags=re.S))
    with pytest.raises(UserError, match="device"):
        load_scenario(li)


def test_a_device_that_writes_nothing_is_allowed(li):  # noqa: F811
    routes = routes_of(li)
    routes.write_text(routes.read_text().replace(
        '<param key="aif.maneuver"', '<param key="has.rerouting.device" value="true"/>'
                                     '<param key="aif.maneuver"', 1))
    assert "other" in load_scenario(li).maneuvers


def test_check_writes_no_detector_output(li, tmp_path, monkeypatch):  # noqa: F811
    target = tmp_path / "e1.xml"
    add_additional(li, f'<inductionLoop id="d" lane="east_0" pos="5" period="1" file="{target}"/>')
    monkeypatch.chdir(tmp_path)
    proc = run_cli("check", li)
    assert proc.returncode == 2 and "inductionLoop" in proc.stderr
    assert not target.exists()


# -- what SUMO reads is what was checked ---------------------------------------------------------
def test_sumo_is_handed_the_checked_bytes_not_the_files_on_disk(li, tmp_path):  # noqa: F811
    sc = load_scenario(li)
    routes = routes_of(li)
    # after the check, the file on disk gains an edgeData output and loses the manoeuvre
    routes.write_text(routes.read_text().replace('<param key="aif.maneuver"', '<param key="x"')
                      .replace("</routes>", f'<edgeData id="e" file="{tmp_path}/x.xml"/></routes>'))
    staging = tmp_path / "stage"
    staging.mkdir()
    cfg, names = inputs.stage(sc, staging)
    staged = ET.parse(cfg).getroot()
    files = {e.tag: e.get("value") for e in staged}
    route_copy = Path(files["route-files"])
    assert route_copy.parent == staging and names[str(route_copy)] == str(routes)
    text = route_copy.read_text()
    assert 'key="aif.maneuver"' in text and "edgeData" not in text
    assert all(Path(files[k]).parent == staging for k in inputs.INPUT_FILE_OPTIONS if k in files)


def test_a_net_changed_after_the_check_is_refused(li, tmp_path):  # noqa: F811
    sc = load_scenario(li)
    sc.net_file.write_bytes(sc.net_file.read_bytes() + b"\n<!-- changed -->\n")
    (tmp_path / "stage").mkdir()
    with pytest.raises(UserError, match="changed after it was checked"):
        inputs.stage(sc, tmp_path / "stage")


def test_a_run_leaves_no_staged_copy_behind(li, tmp_path):  # noqa: F811
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    proc = run_cli("run", li, "--out", tmp_path / "o", "--controller", "constant",
                   env={"TMPDIR": str(tmp)})
    assert proc.returncode == 0, proc.stderr
    assert list(tmp.iterdir()) == []


# -- simulated time --------------------------------------------------------------------------------
def test_a_scenario_without_end_is_refused_by_run_unless_asked(li, capfd, tmp_path):  # noqa: F811
    li.write_text(re.sub(r"\s*<end value=\"[^\"]*\"/>", "", li.read_text()))
    assert_error(capfd, 2, "run", li, "--out", tmp_path / "o", "--controller", "constant",
                 ("no <end>", "--max-sim-time 3600"))
    proc = run_cli("run", li, "--out", tmp_path / "o2", "--controller", "constant",
                   "--max-sim-time", "3600")
    assert proc.returncode == 0, proc.stderr
    proc = run_cli("check", li)
    assert "warning:" in proc.stdout and "no <end>" in proc.stdout, proc.stdout


def test_an_end_beyond_the_maximum_is_refused(li, capfd, tmp_path):  # noqa: F811
    li.write_text(li.read_text().replace('<end value="3"/>', '<end value="700"/>'))
    assert_error(capfd, 2, "run", li, "--out", tmp_path / "o", "--controller", "constant",
                 ("lasts 700 s", "--max-sim-time 700"))
    assert_error(capfd, 2, "run", li, "--out", tmp_path / "o", "--controller", "constant",
                 "--max-sim-time", "-1", ("--max-sim-time",))


# -- property: whatever a scenario sets, nothing is written outside the run directory ------------
def schema_elements() -> dict[str, list[str]]:
    """Element name -> its attribute names, from SUMO's additional-file schema."""
    root = ET.parse(sumo_home() / "data" / "xsd" / "additional_file.xsd").getroot()
    types = {ct.get("name"): [a.get("name") for a in ct.iter(XS + "attribute") if a.get("name")]
             for ct in root.iter(XS + "complexType") if ct.get("name")}
    return {el.get("name"): types[el.get("type")] for el in root.iter(XS + "element")
            if el.get("type") in types and types[el.get("type")]}


def snapshot(root: Path, skip: Path) -> dict[str, tuple]:
    out = {}
    for path in sorted(root.rglob("*")):
        if skip in path.parents or path == skip:
            continue
        st = path.lstat()
        out[str(path.relative_to(root))] = (path.is_dir(), st.st_size,
                                            None if path.is_dir() else st.st_mtime_ns)
    return out


def mutate(rng, cfg: Path, case: int, options, writers, elements, devices, sentinel: Path) -> list[str]:
    """Add 1 or 2 random options, additional elements or vehicle params, half of them drawn from
    those that name a file; what was added."""
    def value(kind: str, name: str) -> str:
        if kind == "FILE" or re.search(r"file|output|dest", name, re.I):
            return rng.choice([str(sentinel / f"out{case}_{rng.randrange(99)}.xml"), f"rel{case}.xml"])
        return {"BOOL": "true", "INT": "1", "FLOAT": "1", "TIME": "1"}.get(kind, rng.choice(["1", "x"]))

    def plausible(attr: str, tag: str) -> str:
        return {"id": f"m{case}", "lane": "east_0", "lanes": "east_0", "edge": "east",
                "edges": "east", "pos": "5", "period": "1", "freq": "1", "begin": "0",
                "type": "SaveTLSStates", "source": "x"}.get(attr) or value("", attr)

    added, adds, params = [], [], []
    for _ in range(rng.randint(1, 2)):
        what = rng.choice(["option", "element", "param"])
        if what == "option":
            name, kind = rng.choice(writers if rng.random() < 0.5 else options)
            add_option(cfg, name, value(kind, name))
            added.append(f"<{name}>")
        elif what == "element":
            files = [tag for tag, attrs in elements.items() if any(re.search(r"file|output|dest", a, re.I) for a in attrs)]
            tag = rng.choice(files if rng.random() < 0.5 else sorted(elements))
            attrs = {a: plausible(a, tag) for a in elements[tag]
                     if a in ("id", "lane", "pos", "period", "freq", "edges") or
                     re.search(r"file|output|dest", a, re.I) or rng.random() < 0.2}
            adds.append(f"<{tag} " + " ".join(f'{k}="{v}"' for k, v in attrs.items()) + "/>")
            added.append(f"<{tag} {sorted(attrs)}>")
        else:
            device = rng.choice(["ssm", "toc", "fcd", "battery"] + devices)
            key = rng.choice([f"has.{device}.device", f"device.{device}.file",
                              f"device.{device}.output", f"device.{device}.probability"])
            params.append(f'<param key="{key}" value="{value("", key) if "has" not in key else "true"}"/>')
            if key.startswith("device.") and rng.random() < 0.7:
                params.append(f'<param key="has.{device}.device" value="true"/>')
            added.append(key)
    if adds:
        add_additional(cfg, "\n".join(adds))
    if params:
        routes = routes_of(cfg)
        routes.write_text(routes.read_text().replace('<param key="aif.maneuver"',
                                                     "".join(params) + '<param key="aif.maneuver"', 1))
    return added


@pytest.mark.slow
def test_random_options_attributes_and_params_write_nothing_outside_the_run_directory(tmp_path):
    import os
    import random
    import shutil
    import subprocess
    import sys

    from conftest import NETS, REPO, SCENARIOS

    rng = random.Random(32)
    template = inputs.sumo_template()
    options = [(n, a["type"]) for n, a in template.items()]
    options += [(s, a["type"]) for a in template.values() for s in a.get("synonymes", "").split()]
    options += [(n, template[n]["type"]) for n in sorted(inputs.SAFE_OPTIONS)]  # deeper, too
    writers = [(n, a["type"]) for n, a in template.items() if a["type"] == "FILE"]
    writers += [(s, a["type"]) for a in template.values() if a["type"] == "FILE"
                for s in a.get("synonymes", "").split()]
    devices = sorted({n.split(".")[1] for n in template if n.startswith("device.")})
    elements = schema_elements()
    world = tmp_path / "world"
    sentinel, home, cwd, tmp, runs = (world / d for d in ("sentinel", "home", "cwd", "tmp", "runs"))
    for d in (sentinel, home, cwd, tmp, runs):
        d.mkdir(parents=True)
    (sentinel / "keep.txt").write_text("sentinel\n")
    shutil.copytree(NETS, world / "sumo_nets")
    cases = []
    for case in range(30):
        dst = world / "scenarios" / f"c{case}"
        shutil.copytree(SCENARIOS / "lateral_incursion", dst)
        cfg = dst / "noncompliant.sumocfg"
        cfg.write_text(cfg.read_text().replace('<end value="12"/>', '<end value="2"/>'))
        cases.append((case, cfg, mutate(rng, cfg, case, options, writers, elements, devices,
                                        sentinel)))
    before = snapshot(world, runs)
    env = {**os.environ, "HOME": str(home), "TMPDIR": str(tmp),
           "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    codes = []
    for case, cfg, added in cases:
        command = ["run", str(cfg), "--out", str(runs / f"r{case}"), "--controller", "constant"]
        if case % 6 == 0:
            command = ["check", str(cfg)]
        proc = subprocess.run([sys.executable, "-m", "aif_controller", *command], cwd=cwd, env=env,
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode in (0, 1, 2, 3), (added, proc.stderr)
        assert "Traceback" not in proc.stderr, (added, proc.stderr)
        codes.append(proc.returncode)
        after = snapshot(world, runs)
        assert after == before, (added, set(after) ^ set(before),
                                 {k for k in after if k in before and after[k] != before[k]})
    assert 0 in codes and 2 in codes, codes  # some ran, some were refused


# -- the operating system's share ------------------------------------------------------------------
def test_landlock_confines_the_writes_of_a_process_to_the_given_directories(tmp_path):
    import subprocess
    import sys

    from aif_controller.cosim.confine import landlock_abi

    if landlock_abi() < 1:
        pytest.skip("this kernel has no Landlock: the run is not confined (docs/architecture.md)")
    inside, outside = tmp_path / "inside", tmp_path / "outside"
    inside.mkdir()
    outside.mkdir()
    code = (f"from aif_controller.cosim.confine import confine_writes\n"
            f"assert confine_writes([{str(inside)!r}])\n"
            f"open({str(inside / 'ok')!r}, 'w').write('x')\n"
            f"try:\n    open({str(outside / 'no')!r}, 'w').write('x')\n"
            f"except PermissionError:\n    print('refused')\n")
    from conftest import REPO

    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"}, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "refused"
    assert (inside / "ok").exists() and not (outside / "no").exists()


def test_only_the_program_confines_itself():
    from aif_controller.cosim.confine import is_program

    assert not is_program()  # a test runner importing the package is never confined


def test_a_killed_runs_staged_copy_is_removed_by_the_next_run(li, tmp_path):  # noqa: F811
    """A process killed (SIGKILL) while holding its staging directory leaves it behind; the next
    run removes it, and leaves alone the one a live process holds."""
    import os
    import signal
    import subprocess
    import sys

    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = {**os.environ, "TMPDIR": str(tmp), "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    hold = ("import os, signal, sys, time; from aif_controller.cosim.inputs import held_directory; "
            "from aif_controller.cosim.sumo import STAGING_PREFIX; "
            "p, fd = held_directory(STAGING_PREFIX + sys.argv[1]); (p / 'scenario.sumocfg')"
            ".write_text('<configuration/>'); print(p, flush=True); ")
    killed = subprocess.run([sys.executable, "-c", hold + "os.kill(os.getpid(), signal.SIGKILL)",
                             "killed-"], env=env, capture_output=True, text=True)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    dead = Path(killed.stdout.strip())
    assert dead.is_dir()
    held = subprocess.Popen([sys.executable, "-c", hold + "time.sleep(120)", "live-"], env=env,
                            stdout=subprocess.PIPE, text=True)
    try:
        live = Path(held.stdout.readline().strip())
        assert live.is_dir() and dead.is_dir()  # the live one's start left the dead one's alone
        proc = run_cli("run", li, "--out", tmp_path / "o", "--controller", "constant",
                       env={"TMPDIR": str(tmp)})
        assert proc.returncode == 0, proc.stderr
        assert sorted(tmp.iterdir()) == [live]
    finally:
        held.kill()
        held.wait()


def test_a_held_directory_is_visible_to_the_clean_up_only_once_locked(tmp_path, monkeypatch):
    """Another process's clean-up (parallel runs of a batch) removes a directory whose lock
    nobody holds: it must never see one between its creation and its lock."""
    import fcntl
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    flock = fcntl.flock
    seen = []

    def watching(fd, op):
        if op == fcntl.LOCK_EX:  # the creator locks: what could a clean-up remove now?
            seen.extend(p for p in tmp_path.glob("aif-sumo-input-*") if p.is_dir())
        return flock(fd, op)

    monkeypatch.setattr(fcntl, "flock", watching)
    path, fd = inputs.held_directory("aif-sumo-input-")
    try:
        assert seen == [] and path.is_dir() and path.name.startswith("aif-sumo-input-")
        monkeypatch.setattr(fcntl, "flock", flock)
        assert inputs.remove_stale_directories("aif-sumo-input-") == [] and path.is_dir()
    finally:
        inputs.release_directory(path, fd)
    assert list(tmp_path.iterdir()) == []
