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


def test_ramp_figure_checks_out_before_the_run(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    """``--out fig.txt`` was an 18-line ValueError traceback after the run; ``--out adir``
    (a folder) or any name without an extension printed ``wrote adir`` while matplotlib
    wrote ``adir.png``."""
    folder = tmp_path / 'adir'
    folder.mkdir()
    for out, says in ((tmp_path / 'fig.txt', '.txt is not an image format'),
                      (tmp_path / 'noext', 'no extension'),
                      (folder, 'is a directory'),
                      (tmp_path / 'nodir' / 'f.png', 'does not exist')):
        assert figures.main(['--out', str(out), '--rate-hz', '5']) == 1, out
        err = capsys.readouterr().err.strip()
        assert '\n' not in err and err.startswith(f'ramp_figure: --out {out}: ') and \
            says in err, err
    figures.main(['--out', str(tmp_path / 'fig.txt'), '--rate-hz', '5'])
    assert '.png, ' in capsys.readouterr().err          # the supported formats are listed
    assert not list(tmp_path.glob('*.png')) and not list(folder.iterdir())
    assert figures.main(['--out', str(tmp_path / 'fig.SVG'), '--rate-hz', '5']) == 0
    assert f'wrote {tmp_path / "fig.SVG"} ' in capsys.readouterr().out
    assert (tmp_path / 'fig.SVG').read_bytes().lstrip().startswith(b'<?xml')


def test_ramp_figure_scenario_folder_or_missing_file_is_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert figures.main(['--scenario', str(tmp_path), '--out', str(tmp_path / 'x.png')]) == 1
    assert capsys.readouterr().err.strip() == f'ramp_figure: scenario {tmp_path}: is a directory'
    missing = tmp_path / 'missing.yaml'
    assert figures.main(['--scenario', str(missing), '--out', str(tmp_path / 'x.png')]) == 1
    assert capsys.readouterr().err.strip() == f'ramp_figure: scenario {missing}: no such file'
