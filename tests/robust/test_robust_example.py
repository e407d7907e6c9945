"""``run_ch3_example`` end to end (prints the report, writes plots and certificates)."""

from lmicoop.certificate import Certificate
from lmicoop.robust.thesis import run_ch3_example


def test_run_ch3_example(tmp_path, capsys):
    assert run_ch3_example(tmp_path, t_final=20.0)
    out = capsys.readouterr().out
    assert "s**4 + 5*s**2 + 4" in out and "closest to the thesis: 'peak'" in out
    for name in ("fig3_1_state_feedback.png", "fig3_2_output_feedback.png",
                 "fig3_residual_cdf.png", "fig3_margins_output.png"):
        assert (tmp_path / name).stat().st_size > 1000
    cert = Certificate.load(tmp_path / "ch3_thesis_output.json")
    assert cert.hash_ok and cert.verify(mode="fast").ok
