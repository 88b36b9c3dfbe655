"""Studies: a reduced study writes results.json with the required keys; margins at rest."""
import json

import numpy as np
import pytest

from hwm_sim.apps.errors import UsageError
from hwm_sim.apps.studies.points import load_point_sets
from hwm_sim.cli import main
from hwm_sim.core.cabinet_stability import cabinet_stability
from hwm_sim.core.config import load_config
from hwm_sim.core.model import build_model
from hwm_sim.core.simulator import simulate
from hwm_sim.core.spin_profile import ExponentialSpinUp

CFG = load_config()
REQUIRED = {"controller", "speed_rpm", "unbalance_kg", "runup_peak_m", "steady_force_amp_N", "min_tip_margin",
            "min_slide_margin", "damper_energy_J", "cabinet", "cabinet_accel_amp_m_s2", "cabinet_accel_rms_m_s2"}


def test_reduced_control_study_writes_rows_with_the_required_keys(tmp_path, capsys):
    out = tmp_path / "control"
    rc = main(["study", "control", "--out", str(out), "--speeds", "400", "--unbalances", "0.62",
               "--controllers", "speed_scheduled", "--duration", "3", "--window", "1", "--control-rate", "250",
               "--cabinet", "rigid,compliant"])
    assert rc == 0
    rows = json.loads((out / "results.json").read_text())
    assert isinstance(rows, list) and {r["controller"] for r in rows} == {"passive", "speed_scheduled"}
    assert sorted(r["cabinet"] for r in rows) == ["compliant"] * 2 + ["rigid"] * 2
    for r in rows:
        assert REQUIRED <= set(r)
        assert r["steady_force_amp_N"] > 0 and 0 < r["min_tip_margin"] <= 1 and r["damper_energy_J"] > 0
        # the rigid cabinet does not move; the compliant one does, and rms < per-revolution peak
        accel = r["cabinet_accel_amp_m_s2"]
        assert accel == 0.0 if r["cabinet"] == "rigid" else 0 < r["cabinet_accel_rms_m_s2"] < accel
    passive = [r for r in rows if r["controller"] == "passive"]
    assert all(r["force_change_pct"] == 0.0 for r in passive)
    compliant = next(r for r in passive if r["cabinet"] == "compliant")
    assert compliant["cabinet_accel_change_pct"] == 0.0
    assert (out / "report.md").read_text().count("|") > 20 and list(out.glob("*.png"))
    assert "speed_scheduled" in capsys.readouterr().out


@pytest.mark.parametrize("study, column", [("layouts", "layout"), ("dampers", "d_m"), ("springs", "stiffness_N_m")])
def test_reduced_passive_studies_write_their_tables(tmp_path, study, column):
    out = tmp_path / study
    assert main(["study", study, "--out", str(out), "--speeds", "500", "--duration", "4", "--window", "1",
                 "--cabinet", "compliant"]) == 0
    rows = json.loads((out / "results.json").read_text())
    assert len({r[column] for r in rows}) >= 5
    assert all({"element_force_amp_N", "min_tip_margin", "tilt_amp_z_mrad"} <= set(r) for r in rows)
    assert all(r["cabinet"] == "compliant" and r["cabinet_accel_amp_m_s2"] > 0 for r in rows)


def test_dampers_study_moves_the_cabinet_points_to_the_middle(tmp_path):
    out = tmp_path / "d"
    main(["study", "dampers", "--out", str(out), "--speeds", "500", "--duration", "3", "--window", "1",
          "--cabinet", "rigid"])
    rows = json.loads((out / "results.json").read_text())
    d = sorted(r["d_m"] for r in rows)
    assert d[0] == pytest.approx(CFG.cabinet.width_m / 2 - 0.278) and d[-1] == pytest.approx(CFG.cabinet.width_m / 2)


def test_bad_study_arguments_are_named(tmp_path, capsys):
    assert main(["study", "control", "--out", str(tmp_path / "o"), "--controllers", "nope", "--duration", "1"]) == 2
    assert "nope" in capsys.readouterr().err
    assert main(["study", "layouts", "--out", str(tmp_path / "o"), "--unbalances", "1"]) == 2
    assert "--unbalances" in capsys.readouterr().err
    assert main(["study", "springs", "--out", str(tmp_path), "--cabinet", "soft"]) == 2
    assert "--cabinet" in capsys.readouterr().err
    assert main(["study", "control", "--out", str(tmp_path / "o"), "--points", "nope"]) == 2
    assert "'nope'" in capsys.readouterr().err
    assert main(["study", "control", "--out", str(tmp_path / "o"), "--points", "study", "--speeds", "600"]) == 2
    assert "--points" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_point_sets_load_and_bad_ones_are_named(tmp_path):
    sets = load_point_sets()
    assert sets["study"].speeds_rpm == (600, 800, 1000, 1200) and sets["study"].unbalances_kg == (0.62, 1.0)
    assert {s.role for s in sets.values()} == {"tuning", "seen", "heldout"}
    # a held-out set shares no speed and no unbalance with any set a design was tuned on or has seen
    for held in (s for s in sets.values() if s.role == "heldout"):
        for other in (s for s in sets.values() if s.role != "heldout"):
            assert not set(held.speeds_rpm) & set(other.speeds_rpm)
            assert not set(held.unbalances_kg) & set(other.unbalances_kg)
    bad = tmp_path / "points.yaml"
    for body, named in [("a: {role: tuning, speeds_rpm: [600], unbalances_kg: [1], speed: 2}", "unknown key 'speed'"),
                        ("a: {role: judged, speeds_rpm: [600], unbalances_kg: [1]}", "a.role"),
                        ("a: {role: tuning, speeds_rpm: [.nan], unbalances_kg: [1]}", "a.speeds_rpm"),
                        ("a: {role: tuning, speeds_rpm: [600], unbalances_kg: [-1]}", "a.unbalances_kg"),
                        ("a: {role: tuning, speeds_rpm: [600]}", "missing unbalances_kg"), ("a: [", "malformed")]:
        bad.write_text(body)
        with pytest.raises(UsageError) as err:
            load_point_sets(bad)
        assert str(bad) in str(err.value) and named in str(err.value)


def test_stability_margins_at_rest_are_one():
    m = build_model(CFG)
    rest = simulate(m, ExponentialSpinUp(0.0), 0.5, step_s=5e-4)
    st = cabinet_stability(rest.element_force, rest.element_cabinet_points, CFG.cabinet)
    assert np.allclose(st.tip_margin, 1.0, atol=1e-9) and np.allclose(st.slide_margin, 1.0, atol=1e-9)
    single = cabinet_stability(m.rest_force, m.cab_pts, CFG.cabinet)
    assert single.tip_margin.shape == (1,) and single.tip_margin[0] == pytest.approx(1.0)
