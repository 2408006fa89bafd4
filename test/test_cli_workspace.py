"""``cdsm workspace``: the same JSON as the library, a PNG on request, refusals."""

import json

import pytest

from cdsm_ros.cli import main
from cdsm_ros.workspace_box import compute_from_params


def test_json_matches_library_and_plot(capsys, tmp_path):
    png = tmp_path / 'ws.png'
    assert main(['workspace', '--samples', '5000', '--seed', '3', '--plot', str(png)]) == 0
    out, err = capsys.readouterr()
    stats = json.loads(out)
    direct = compute_from_params({'workspace.samples': 5000, 'workspace.seed': 3}).stats
    for key in ('reach', 'samples', 'bounds', 'voxels'):
        assert stats[key] == direct[key]
    assert stats['convex_hull']['volume'] == pytest.approx(direct['convex_hull']['volume'])
    assert stats['sampling']['seed'] == 3 and stats['plot'] == str(png)
    assert 'workspace: ' in err                  # progress on stderr, JSON alone on stdout
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 20_000


def test_seed_changes_the_sample(capsys):
    main(['workspace', '--samples', '3000', '--seed', '1'])
    a = json.loads(capsys.readouterr()[0])
    main(['workspace', '--samples', '3000', '--seed', '2'])
    b = json.loads(capsys.readouterr()[0])
    assert a['convex_hull']['volume'] != b['convex_hull']['volume']
    assert a['reach'] == b['reach']            # the corner is in the boundary grid


@pytest.mark.parametrize('argv, message', [
    (['--samples', '0'], '--samples 0 is not allowed'),
    (['--seed', '-1'], '--seed -1 is not allowed'),
    (['--plot', 'out.jpg'], "--plot 'out.jpg': the plot is written as PNG"),
])
def test_refusals(capsys, argv, message):
    assert main(['workspace', *argv]) == 2
    out, err = capsys.readouterr()
    assert out == '' and message in err and err.count('\n') == 1


def test_bad_params_file(capsys, tmp_path):
    f = tmp_path / 'p.yaml'
    f.write_text('/**:\n  ros__parameters:\n    workspace: {length_source: nowhere}\n')
    assert main(['workspace', '--params', str(f), '--samples', '10']) == 2
    assert "workspace.length_source = 'nowhere' is not allowed" in capsys.readouterr()[1]
