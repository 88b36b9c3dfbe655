"""Bad input: every problem names the file and what is wrong; the usable rest is diagnosed."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from msgs_fixtures import invalid_ros_names
from rosbags.rosbag2 import StoragePlugin, Writer

from hwm_msgs_py.bag import write_samples_bag
from hwm_msgs_py.convert import rig_series
from hwm_msgs_py.errors import BagError
from hwm_msgs_py.reindex import reindex
from hwm_msgs_py.rig_reader import list_topics, read_rig_bag
from hwm_msgs_py.typestore import typestore
from hwm_sim.apps.diagnosis import diagnose
from hwm_sim.apps.diagnosis.dataset import DiagnosisInputError, load_bags
from hwm_sim.apps.diagnosis.importer import LogImportError, import_logs
from hwm_sim.apps.diagnosis.summary import load_summary
from hwm_sim.cli import main
from hwm_sim.core.config import load_config
from hwm_sim.core.pipeline import offline_run
from hwm_sim.core.spin_profile import Programme

CFG = load_config()


@pytest.fixture(scope="module")
def rig():
    profile = Programme([{"ramp_to_rpm": 500, "duration_s": 1.5}, {"hold_rpm": 500, "duration_s": 2.0}])
    return offline_run(CFG, profile, 3.5, run_id="good").rig


def _with_id(rig, run_id, **changes):
    return dataclasses.replace(rig, run_info={**rig.run_info, "run_id": run_id, **changes})


def _write(path, rig, drop=()):
    series = [s for s in rig_series(rig) if s.topic not in drop]
    return write_samples_bag(path, None, None, rig.run_info, extra_topics=series)


def _write_without_run_info(path, rig):
    store = typestore()
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for s in rig_series(rig)[:1]:
            conn = writer.add_connection(s.topic, s.msgtype, typestore=store)
            for ns, payload in zip(s.log_ns.tolist(), s.payload):
                writer.write(conn, ns, bytes(payload))


def test_every_bad_bag_is_named_and_the_usable_runs_kept(tmp_path, rig):
    folder = tmp_path / "ds"
    folder.mkdir()
    _write(folder / "a_good", _with_id(rig, "good"))
    _write(folder / "b_no_damper", _with_id(rig, "no_damper"), drop=("/rig/loadcell/damper_left_2",))
    _write_without_run_info(folder / "c_no_info", rig)
    keep = np.ones(len(rig), bool)
    keep[1000:1200] = False
    gappy = _with_id(rig, "gap")
    gappy = dataclasses.replace(gappy, stamp_ns=gappy.stamp_ns[keep],
                                loadcell={k: v[keep] for k, v in gappy.loadcell.items()},
                                lvdt=gappy.lvdt[keep], accel=gappy.accel[keep], drum_angle=gappy.drum_angle[keep],
                                drum_speed=gappy.drum_speed[keep])
    _write(folder / "d_gap", gappy)
    odd = _with_id(rig, "odd_layout", layout="R1L3")
    odd = dataclasses.replace(odd, loadcell={**odd.loadcell, "damper_left_3": np.zeros(len(rig))})
    _write(folder / "e_layout", odd, drop=("/rig/loadcell/damper_left_3",))
    loaded = load_bags(folder, CFG)
    assert sorted(r.run_id for r in loaded.runs) == ["good", "no_damper"]
    text = "\n".join(loaded.dropped)
    assert "b_no_damper: " in text and "missing channel /rig/loadcell/damper_left_2" in text
    assert "features of damper_left_2 dropped" in text
    assert "c_no_info" in text and "/rig/run_info" in text
    assert "d_gap" in text and "time gap" in text
    assert "e_layout" in text and "layout 'R1L3' is not in the config's layouts" in text
    salvaged = next(r for r in loaded.runs if r.run_id == "no_damper")
    assert not any(k[1] == "damper_left_2" for k in loaded.features[salvaged.run_id])
    assert any(k[1] == "damper_left_1" for k in loaded.features[salvaged.run_id])


def test_layout_unknown_to_the_config_is_named(tmp_path, rig):
    folder = tmp_path / "ds"
    folder.mkdir()
    r4 = _with_id(rig, "r4", layout="R4L4")
    r4 = dataclasses.replace(r4, loadcell={**r4.loadcell, **{f"damper_{s}_{i}": np.zeros(len(rig))
                                                                 for s in ("right", "left") for i in range(1, 5)}})
    _write(folder / "r4", r4)
    _write(folder / "good", _with_id(rig, "good"))
    loaded = load_bags(folder, CFG)
    assert [r.run_id for r in loaded.runs] == ["good"]
    assert any("layout 'R4L4' is not in the config's layouts" in d for d in loaded.dropped)


def test_one_run_is_diagnosed_in_sample_and_says_so(tmp_path, rig):
    folder = tmp_path / "one"
    folder.mkdir()
    _write(folder / "only", _with_id(rig, "only"))
    rep = diagnose(folder, tmp_path / "out", effects=["unbalance_error"], jobs=1, plots=False, log=lambda m: None)
    assert any("no test split is possible" in n for n in rep["notes"])
    assert rep["runs"]["train"] == rep["runs"]["heldout"] == ["only"]


def test_empty_or_unusable_folders_stop_with_a_message(tmp_path, rig):
    with pytest.raises(DiagnosisInputError, match="no bags"):
        load_bags(tmp_path, CFG)
    _write_without_run_info(tmp_path / "x", rig)
    with pytest.raises(DiagnosisInputError, match="no usable run"):
        load_bags(tmp_path, CFG)
    assert main(["diagnose", str(tmp_path / "nowhere"), "--out", str(tmp_path / "o")]) == 2


def test_the_folder_above_a_data_set_is_named_as_such(tmp_path, rig):
    # a data set's bags are <run>/<run>.mcap beside their metadata.yaml, which is also where the
    # recorder keeps its open file: not a killed recording, and not a bag
    for run_id in ("a", "b"):
        _write(tmp_path / "data" / run_id, _with_id(rig, run_id))
    with pytest.raises(DiagnosisInputError) as err:
        load_bags(tmp_path, CFG)
    assert f"{tmp_path / 'data'}: not a bag but a folder of 2 bags (a, b): a data set" in str(err.value)
    assert "never closed" not in str(err.value) and "reindex" not in str(err.value)
    assert len(load_bags(tmp_path / "data", CFG).runs) == 2
    # nor does reindex take the data set for a killed recording and write into it
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    with pytest.raises(BagError, match="not a bag but a folder of 2 bags"):
        reindex(tmp_path / "data")
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before


def test_summary_csv_problems_are_located(tmp_path):
    (tmp_path / "t.csv").write_text("channel,speed_rpm,source,max,min,amplitude\n"
                                    "x,610.99,experiment,0.0043,-0.0041,0.0042\n"
                                    "x,610.99,experiment,0.0044,-0.0041,0.0042\n"
                                    "y,610.99,experiment,abc,-0.005,0.006\n"
                                    "damper_left_9,610.99,experiment,50,-50,50\n"
                                    "x,610.99,simulation,1,1,1\n")
    loaded = load_summary(tmp_path, CFG)
    text = "\n".join(loaded.dropped + loaded.notes)
    assert "t.csv:3: second row for channel x" in text
    assert "t.csv:4: not a number" in text
    assert "damper_left_9" in text and "1 rows with source other than 'experiment' ignored" in text
    assert set(loaded.features["610.99 rpm"]) == {("steady@611rpm", "x", f) for f in ("t32_max", "t32_min", "t32_amp")}
    (tmp_path / "t.csv").write_text("channel,speed,max\nx,1,2\n")
    with pytest.raises(DiagnosisInputError, match="missing column"):
        load_summary(tmp_path, CFG)


def _mapping(tmp_path, **time):
    channels = {"lvdt_x": "LX mm", "lvdt_y": "LY mm", "drum_speed": "tacho rpm"}
    lines = ["channels:"]
    for ch, col in channels.items():
        name, unit = col.split()
        lines.append(f"  {ch}: {{column: {name}, unit: {unit}}}")
    for e in ("spring_right", "spring_left", "damper_right_1", "damper_left_1", "damper_left_2"):
        lines.append(f"  loadcell/{e}: {{column: F_{e}, unit: N}}")
    for n in "1234":
        for a in "xyz":
            lines.append(f"  accel/{n}/{a}: {{column: A{n}{a}, unit: g}}")
    lines += [f"time: {time or {'column': 't_ms', 'unit': 'ms'}}".replace("'", ""),
              "run_info: {machine: LG WD-8990TDS, layout: R1L2, unbalance: {mass_kg: 0.62, radius_m: 0.24, z_m: 0.0},",
              "  speed_setpoint_rad_s: 52.36, accelerometers: {'1': [-0.27, 0, 0.2], '2': [0, 0.27, 0.2],",
              "  '3': [0.27, 0, 0.2], '4': [0, -0.27, -0.2]}}"]
    path = tmp_path / "map.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


def _lab_csv(path, rig, t_ms):
    cols = {"t_ms": t_ms, "LX": rig.lvdt[:, 0] * 1e3, "LY": rig.lvdt[:, 1] * 1e3,
            "tacho": rig.drum_speed * 60 / (2 * np.pi)}
    cols.update({f"F_{e}": v for e, v in rig.loadcell.items()})
    cols.update({f"A{n + 1}{a}": rig.accel[:, n, i] / 9.80665 for n in range(4) for i, a in enumerate("xyz")})
    names = list(cols)
    rows = np.stack([cols[n] for n in names], axis=1)
    path.write_text(",".join(names) + "\n" + "\n".join(",".join(f"{v:.10g}" for v in row) for row in rows) + "\n")


def test_import_csv_to_a_contract_bag_that_reads_back(tmp_path, rig):
    logs = tmp_path / "logs"
    logs.mkdir()
    _lab_csv(logs / "run_a.csv", rig, rig.t * 1e3)
    paths = import_logs(logs, _mapping(tmp_path), tmp_path / "bags", log=lambda m: None)
    back = read_rig_bag(paths[0])
    assert back.run_info["run_id"] == "run_a" and back.run_info["daq_rate_hz"] == pytest.approx(1000.0)
    assert np.allclose(back.lvdt, rig.lvdt, atol=1e-12)
    assert np.allclose(back.loadcell["damper_left_2"], rig.loadcell["damper_left_2"], atol=1e-8)
    assert np.allclose(back.accel, rig.accel, rtol=1e-8, atol=1e-9)
    assert np.allclose(back.drum_speed, rig.drum_speed, rtol=1e-9)
    # a contract version 2 bag, every topic a legal ROS 2 name
    assert back.run_info["schema"] == "hwm-rig/2" and not invalid_ros_names(list_topics(paths[0]))


def test_import_problems_name_file_and_column(tmp_path, rig):
    logs = tmp_path / "logs"
    logs.mkdir()
    _lab_csv(logs / "bad.csv", rig, rig.t * 1e3)
    text = (logs / "bad.csv").read_text().replace("F_spring_left", "F_spring_lft", 1)
    (logs / "bad.csv").write_text(text)
    with pytest.raises(LogImportError, match=r"bad.csv: channels.loadcell/spring_left: no column 'F_spring_left'"):
        import_logs(logs / "bad.csv", _mapping(tmp_path), tmp_path / "out", log=lambda m: None)
    (tmp_path / "m2.yaml").write_text(_mapping(tmp_path).read_text().replace("  lvdt_y: {column: LY, unit: mm}\n", ""))
    with pytest.raises(LogImportError, match="channels not mapped: lvdt_y"):
        import_logs(logs / "bad.csv", tmp_path / "m2.yaml", tmp_path / "out2", log=lambda m: None)


def test_import_tdms_with_waveform_time(tmp_path, rig):
    nptdms = pytest.importorskip("nptdms")
    cols = {"LX": rig.lvdt[:, 0] * 1e3, "LY": rig.lvdt[:, 1] * 1e3, "tacho": rig.drum_speed * 60 / (2 * np.pi)}
    cols.update({f"F_{e}": v for e, v in rig.loadcell.items()})
    cols.update({f"A{n + 1}{a}": rig.accel[:, n, i] / 9.80665 for n in range(4) for i, a in enumerate("xyz")})
    objects = [nptdms.ChannelObject("rig", name, values, properties={"wf_increment": 0.001})
               for name, values in cols.items()]
    with nptdms.TdmsWriter(tmp_path / "run_t.tdms") as writer:
        writer.write_segment(objects)
    text = _mapping(tmp_path).read_text()
    for name in cols:
        text = text.replace(f"column: {name},", f"column: rig/{name},")
    text = text.replace("time: {column: t_ms, unit: ms}", "time: {waveform: rig/LX}")
    (tmp_path / "tdms.yaml").write_text(text)
    back = read_rig_bag(import_logs(tmp_path / "run_t.tdms", tmp_path / "tdms.yaml", tmp_path / "bags",
                                    log=lambda m: None)[0])
    assert back.run_info["daq_rate_hz"] == pytest.approx(1000.0)
    assert np.allclose(back.lvdt, rig.lvdt, atol=1e-12)
    assert np.allclose(back.loadcell["spring_left"], rig.loadcell["spring_left"], atol=1e-9)
