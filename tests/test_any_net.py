"""Any network a user brings runs with no code change: here a two-lane road with a curve and a
priority junction, built with netconvert, the ego among several SUMO vehicles."""
from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest

sumo = pytest.importorskip("sumo")

NODES = """<nodes>
  <node id="n0" x="-150" y="0" type="priority"/>
  <node id="n1" x="0" y="0" type="priority"/>
  <node id="n2" x="60" y="60" type="priority"/>
  <node id="n3" x="60" y="260" type="priority"/>
  <node id="n4" x="-40" y="60" type="priority"/>
  <node id="n5" x="160" y="60" type="priority"/>
</nodes>
"""
# edge b is a quarter circle of 60 m radius
EDGES = """<edges>
  <edge id="a" from="n0" to="n1" numLanes="2" speed="13.9" priority="3"/>
  <edge id="b" from="n1" to="n2" numLanes="2" speed="13.9" priority="3"
        shape="0,0 7.83,0.51 15.53,2.04 22.96,4.57 30.00,8.04 36.53,12.40 42.43,17.57 47.60,23.47 51.96,30.00 55.43,37.04 57.96,44.47 59.49,52.17 60.00,60.00"/>
  <edge id="c" from="n2" to="n3" numLanes="2" speed="13.9" priority="3"/>
  <edge id="-c" from="n3" to="n2" numLanes="2" speed="13.9" priority="3"/>
  <edge id="-b" from="n2" to="n1" numLanes="2" speed="13.9" priority="3"
        shape="60.00,60.00 59.49,52.17 57.96,44.47 55.43,37.04 51.96,30.00 47.60,23.47 42.43,17.57 36.53,12.40 30.00,8.04 22.96,4.57 15.53,2.04 7.83,0.51 0,0"/>
  <edge id="-a" from="n1" to="n0" numLanes="2" speed="13.9" priority="3"/>
  <edge id="d" from="n4" to="n2" numLanes="1" speed="13.9" priority="1"/>
  <edge id="e" from="n2" to="n5" numLanes="1" speed="13.9" priority="1"/>
</edges>
"""
ROUTES = """<routes>
  <vType id="car" length="4.2" width="1.72" maxSpeed="12" sigma="0" speedFactor="1" speedDev="0"/>
  <vType id="slow" length="4.2" width="1.72" maxSpeed="8" sigma="0" speedFactor="1" speedDev="0"/>
  <vehicle id="ego" type="car" depart="0" departPos="80" departLane="0" departSpeed="10">
    <route edges="a b c"/>
    <param key="aif.controller" value="active_inference"/>
  </vehicle>
  <vehicle id="lead" type="slow" depart="0" departPos="130" departLane="1" departSpeed="8">
    <route edges="a b c"/>
  </vehicle>
  <vehicle id="oncoming" type="car" depart="0" departPos="100" departSpeed="10">
    <route edges="-c -b -a"/>
  </vehicle>
  <vehicle id="crossing" type="car" depart="2" departSpeed="10"><route edges="d e"/></vehicle>
</routes>
"""


@pytest.mark.slow
def test_curved_road_with_a_junction_and_sumo_traffic(tmp_path):
    (tmp_path / "c.nod.xml").write_text(NODES)
    (tmp_path / "c.edg.xml").write_text(EDGES)
    (tmp_path / "c.rou.xml").write_text(ROUTES)
    netconvert = Path(sumo.SUMO_HOME) / "bin" / "netconvert"
    subprocess.run([str(netconvert), "-n", "c.nod.xml", "-e", "c.edg.xml", "--no-turnarounds",
                    "--offset.disable-normalization", "-o", "c.net.xml"],
                   cwd=tmp_path, check=True, capture_output=True)
    (tmp_path / "c.sumocfg").write_text("""<configuration>
  <input><net-file value="c.net.xml"/><route-files value="c.rou.xml"/></input>
  <time><begin value="0"/><end value="24"/><step-length value="0.1"/></time>
</configuration>""")
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "aif_controller", "run", str(tmp_path / "c.sumocfg"),
                        "--out", str(out)], capture_output=True, text=True, timeout=500)
    assert r.returncode == 0, r.stderr
    summary = next(csv.DictReader((out / "summary.csv").open()))
    rows = list(csv.DictReader((out / "trace.csv").open()))
    assert summary["outcome"] != "collision"
    # keeps clear of the SUMO vehicles around it, all of which it perceives
    assert float(summary["min_distance"]) > 1.0
    assert max(int(row["n_perceived"]) for row in rows) == 3
    # stays on the road: SUMO maps the ego onto a lane of its route at every step
    edges = [row["ego_lane"].rsplit("_", 1)[0] for row in rows]
    assert all(e in ("a", "b", "c") or e.startswith(":n") for e in edges), set(edges)
    # follows its route round the curve and through the junction
    assert edges[-1] == "c"
    assert max(abs(float(row["ego_heading"])) for row in rows) > 1.4
