"""Any SUMO net and route file that marks an ego runs, with no code change (tiny nets built here)."""
import pytest

from conftest import build_net, read_csv, run_ok

NODES = """<nodes>
  <node id="a" x="0" y="0" type="priority"/><node id="b" x="300" y="0" type="priority"/>
</nodes>"""
EDGES = """<edges>
  <edge id="ab" from="a" to="b" numLanes="2" speed="20"/>
</edges>"""


@pytest.fixture(scope="module")
def tiny_net(tmp_path_factory):
    return build_net(tmp_path_factory.mktemp("tiny"), NODES, EDGES, None,
                     "--offset.disable-normalization")


def write(tmp_path, net, time_block, routes):
    (tmp_path / "r.rou.xml").write_text(routes)
    (tmp_path / "s.sumocfg").write_text(f"""<configuration>
  <input><net-file value="{net}"/><route-files value="r.rou.xml"/></input>
  {time_block}
</configuration>""")
    return tmp_path / "s.sumocfg"


ROUTES = """<routes>
  <vType id="car" length="5" width="2" maxSpeed="20" sigma="0"/>
  <vType id="ego_type" length="4.5" width="1.8" maxSpeed="20" sigma="0">
    <param key="aif.horizon" value="10"/>
  </vType>
  <route id="r" edges="ab"/>
  <flow id="traffic" type="car" route="r" begin="0" end="20" period="4" departLane="0" departSpeed="max"/>
  <vehicle id="me" type="ego_type" route="r" depart="1" departLane="1" departPos="20" departSpeed="15">
    <param key="aif.controller" value="active_inference"/>
  </vehicle>
</routes>"""


def test_cfg_without_step_length_or_end_runs_until_the_ego_leaves(tmp_path, tiny_net):
    cfg = write(tmp_path, tiny_net, "", ROUTES)
    # without end a run may last 3600 s, more than run allows unless asked (docs/architecture.md)
    trace, summary = run_ok(cfg, tmp_path / "o", "--max-sim-time", "3600")
    assert float(trace[0]["time"]) == 1.0  # the ego departs at 1 s: the trace starts there
    assert trace[0]["ego_lane"] == "ab_1" and trace[0]["ego_speed"] == "15"
    assert summary["end_reason"] in ("ego_left_net", "ego_arrived")
    assert 280.0 / 15.0 - 1 < float(summary["end_time"]) < 360.0 / 15.0 + 2
    assert summary["outcome"] == "no_conflict"  # the flow is in the other lane
    assert any(r["other_id"].startswith("traffic.") for r in trace)


def test_fine_sumo_steps_and_a_sumo_driven_ego(tmp_path, tiny_net):
    cfg = write(tmp_path, tiny_net, '<time><step-length value="0.05"/><end value="6"/></time>', ROUTES)
    trace, summary = run_ok(cfg, tmp_path / "o", controller="sumo")
    times = [float(r["time"]) for r in trace]
    assert times[0] == 1.0 and times[-1] == pytest.approx(6.0) and len(times) == 26
    assert summary["end_reason"] == "end_time"
    speeds = [float(r["ego_speed"]) for r in trace]
    assert max(speeds) > 15.5  # SUMO's driver accelerates towards its maxSpeed
