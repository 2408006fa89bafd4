"""Package layout: package.xml declares what the code imports, the launch file is coherent."""

import ast
import importlib.util
from pathlib import Path
import sys
import xml.etree.ElementTree as ET

import yaml

REPO = Path(__file__).resolve().parent.parent


def _tool(name: str):
    """Import a script of tools/ (not a package) as a module."""
    spec = importlib.util.spec_from_file_location(name, REPO / 'tools' / f'{name}.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


console_scripts = _tool('colcon_check').console_scripts
# Python import name -> rosdep key (ROS packages are their own key).
ROSDEP = {'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'matplotlib': 'python3-matplotlib',
          'yaml': 'python3-yaml', 'can': 'python3-can', 'rosbags': 'python3-rosbags-pip',
          'mcap': 'python3-mcap-pip'}


def imported_modules(root: Path) -> set:
    names = set()
    for path in root.rglob('*.py'):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names.update(a.name.split('.')[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module.split('.')[0])
    return names


def test_every_runtime_import_is_declared():
    xml = ET.parse(REPO / 'package.xml').getroot()
    assert xml.get('format') == '3'
    declared = {e.text for e in xml if e.tag in ('exec_depend', 'depend')}
    third_party = imported_modules(REPO / 'cdsm_ros') - set(sys.stdlib_module_names) - {
        'cdsm_ros'}
    missing = {m for m in third_party if ROSDEP.get(m, m) not in declared}
    assert not missing, f'imports not declared as exec_depend in package.xml: {missing}'


def test_launch_file_starts_installed_executables_with_known_parameters():
    tree = ast.parse((REPO / 'launch' / 'cdsm.launch.py').read_text())
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
             and getattr(n.func, 'id', None) == 'node']
    executables = {ast.literal_eval(c.args[0]) for c in calls}
    assert executables == {'motor_sim_node', 'actuator_node', 'kinematics_node',
                           'workspace_node', 'tracker_sim_node', 'tip_controller'}
    assert executables <= set(console_scripts())
    params = yaml.safe_load((REPO / 'config' / 'cdsm.yaml').read_text())['/**'][
        'ros__parameters']
    known = {f'actuation.{k}' for k in params['actuation']}
    used = {k.value for n in ast.walk(tree) if isinstance(n, ast.Dict) for k in n.keys
            if isinstance(k, ast.Constant) and str(k.value).startswith('actuation.')}
    assert used and used <= known


def test_every_params_file_parses_with_the_same_names():
    default = yaml.safe_load((REPO / 'config' / 'cdsm.yaml').read_text())['/**'][
        'ros__parameters']
    hardware = yaml.safe_load((REPO / 'config' / 'cdsm_hardware.yaml').read_text())['/**'][
        'ros__parameters']
    assert set(hardware['actuation']) == set(default['actuation'])
    assert hardware['actuation']['interface'] == 'socketcan'
    assert hardware['actuation']['channel'] == 'can0'
    assert hardware['actuation']['enable_on_start'] is False


def test_the_venv_share_directory_is_real_directories_of_links(tmp_path):
    """ros2launch's walk does not follow a symlinked directory: the launch file must be found."""
    import os
    import subprocess
    prefix = tmp_path / 'venv'
    (prefix / 'bin').mkdir(parents=True)
    subprocess.run([sys.executable, str(REPO / 'tools' / 'install_ros_layout.py'), str(prefix)],
                   check=True, capture_output=True)
    share = prefix / 'share' / 'cdsm_ros'
    assert not (share / 'launch').is_symlink() and not (share / 'config').is_symlink()
    walked = {f for _, _, files in os.walk(share) for f in files}
    assert {'cdsm.launch.py', 'cdsm.yaml', 'circle.yaml'} <= walked


def test_the_license_is_apache_2_and_every_declaration_agrees():
    text = (REPO / 'LICENSE').read_text()
    assert text.split()[:4] == ['Apache', 'License', 'Version', '2.0,']
    assert 'END OF TERMS AND CONDITIONS' in text
    lic = ET.parse(REPO / 'package.xml').getroot().find('license')
    assert (lic.text, lic.get('file')) == ('Apache-2.0', 'LICENSE')
    setup = {k.arg: ast.literal_eval(k.value) for n in ast.walk(ast.parse(
        (REPO / 'setup.py').read_text())) if isinstance(n, ast.Call)
        for k in n.keywords if k.arg in ('license', 'license_files')}
    assert setup == {'license': 'Apache-2.0', 'license_files': ['LICENSE']}
    # Installed beside package.xml (share/cdsm_ros), where a ROS install looks for it.
    share = [ast.literal_eval(n) for n in ast.walk(ast.parse((REPO / 'setup.py').read_text()))
             if isinstance(n, ast.List) and any(isinstance(e, ast.Constant)
                                                and e.value == 'package.xml' for e in n.elts)]
    assert share == [['package.xml', 'LICENSE']]
