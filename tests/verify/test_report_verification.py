"""The study report's verification section (written by the report writer for every study)."""

from swashlab.design.analysis.evaluation import Design
from swashlab.design.report.document import Doc
from swashlab.design.report.verification import verification_section
from swashlab.design.study.run import design_dict
from swashlab.design.verify import verify_design
from swashlab.models import thesis


def _record(best):
    return {"provenance": {"study_name": "one"}, "best": best}


def test_section_prints_one_verdict_per_check_and_the_linear_difference():
    design = Design("1mass", thesis())
    record = _record({"design": design_dict(design), "evaluation": {}})
    doc = Doc()
    summary = verification_section(doc, [record])
    md = doc.markdown()
    reference = verify_design(design, quick=True)
    assert "## Nonlinear verification" in md
    for check in reference.checks:
        assert f"| {check.name} |" in md
    # the numbers are the verification's, not a copy made elsewhere
    assert summary["large_signal_bandwidth_hz"] == reference.large_signal_bandwidth_hz
    assert "seconds" not in summary
    assert "| bandwidth | bandwidth_hz |" in md


def test_section_without_a_best_design_says_so():
    doc = Doc()
    assert verification_section(doc, [_record(None)]) is None
    assert "No best design to verify." in doc.markdown()


def test_section_draws_the_large_signal_bode_and_the_collective_supply(tmp_path):
    import json
    from pathlib import Path

    from swashlab.design.report.verification import FIGURE

    best = json.loads((Path(__file__).parent / "best_design.json").read_text())
    doc = Doc()
    summary = verification_section(doc, [_record({"design": best["design"]})], tmp_path)
    md = doc.markdown()
    assert f"]({FIGURE})" in md
    png = (tmp_path / FIGURE).read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
    # the figure's collective panel is the check the table prints: it does not hold the supply
    checks = {c["name"]: c for c in summary["checks"]}
    assert not checks["collective"]["passed"]
    assert checks["collective"]["numbers"]["min_supply_pressure_mpa"] < 20.1
    assert "trace" not in checks["collective"]
