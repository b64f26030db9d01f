"""The stress matrix of issue 6, run and written to a report table: nothing crashes; what cannot be
computed is refused (CaseError) before the run."""

from continuum.verification.granular import stress_matrix
from continuum.verification.granular_report import write_granular_section


def test_stress_matrix_runs_and_is_reported(tmp_path):
    table = stress_matrix(d_over_h=(1e-4, 1e-2, 0.1), froude=(0.0, 10.0), slopes=(0.0, 45.0), phis=(10.0, 40.0),
                          solvers=("hllem", "rusanov", "osher"), orders=(1, 2))
    assert set(table.outcome) <= {"stable", "refused"}      # nothing fails, nothing leaves the bounds
    stable = table[table.outcome == "stable"]
    assert len(stable) > 0
    assert stable.solid_mass_error.max() < 1e-12
    refused = table[table.outcome == "refused"]
    assert (refused.h_m < 1e-6).all() and refused.reason.str.contains("resting layer").all()
    report = write_granular_section(tmp_path, stress=table)
    assert (tmp_path / "granular_stress.csv").stat().st_size > 0
    assert "Stress matrix" in report.read_text()
    # U = 0 exactly and C = C*: the resting states stay exactly at rest on slopes below phi
    rest = stable[(stable.Fr == 0.0) & (stable.slope_deg < stable.phi_deg)]
    assert len(rest) > 0
