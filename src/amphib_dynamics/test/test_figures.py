"""ramp_figure: writes Fig. 5 as PNG; bad input is one line and exit status 1."""

from pathlib import Path

import pytest

from amphib_dynamics import figures


def test_ramp_figure_writes_png_with_all_phases(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'fig5.png'
    assert figures.main(['--out', str(out), '--rate-hz', '20']) == 0
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert 'stage 1, stage 2, afloat' in capsys.readouterr().out


def test_ramp_figure_bad_scenario_is_one_line(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text('params: {vehicle: {mass: 3}}\n')
    assert figures.main(['--scenario', str(bad), '--out', str(tmp_path / 'x.png')]) == 1
    err = capsys.readouterr().err.strip()
    assert '\n' not in err and 'vehicle.mass_kg' in err
    assert figures.main(['--scenario', str(tmp_path / 'missing.yaml')]) == 1
