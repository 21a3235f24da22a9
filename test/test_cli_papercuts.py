"""The newcomer's papercuts: --version, help texts a terminal can show, wheel position labels."""
import re

import pytest

from terrasim_ros import __version__
from terrasim_ros.cli import build_parser, main, plain_text


def test_version(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(['--version'])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.strip() == f'terrasim {__version__}'


def test_help_texts_have_no_sphinx_markup_and_end_in_a_sentence():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == '_SubParsersAction')
    assert len(sub.choices) >= 5
    for name, p in sub.choices.items():
        text = p.format_help()
        assert not re.search(r':(func|class|mod|meth|data|attr):|``', text), (name, text)
        if p.description:
            assert p.description.rstrip().endswith(('.', ')')), (name, p.description)


def test_plain_text():
    assert plain_text('see :func:`a.b.c` and ``--x`` or :class:`~pkg.mod.Klass`') == \
        'see a.b.c and --x or Klass'


def test_wheel_position_labels():
    from terrasim_ros.plots import position_labels
    four = [(0.22, 0.26, 0), (0.22, -0.26, 0), (-0.22, 0.26, 0), (-0.22, -0.26, 0)]
    assert position_labels(four) == ['front left', 'front right', 'rear left', 'rear right']
    six = [(0.7, 0.6, 0), (0.7, -0.6, 0), (0.0, 0.6, 0), (0.01, -0.6, 0), (-0.6, 0.6, 0),
           (-0.6, -0.6, 0)]
    assert position_labels(six) == ['front left', 'front right', 'middle left', 'middle right',
                                    'rear left', 'rear right']


def test_el_dorado_wheels_are_where_the_rover_file_says():
    # config/rovers/el_dorado_ii.yaml: wheel_1 front left ... wheel_4 rear right
    from terrasim_ros.core.rover import load_rover
    from terrasim_ros.plots import position_labels
    model = load_rover('el_dorado_ii')
    assert dict(zip(model.wheel_names, position_labels(model.wheel_position_nominal))) == {
        'wheel_1': 'front left', 'wheel_2': 'front right', 'wheel_3': 'rear left',
        'wheel_4': 'rear right'}
