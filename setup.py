"""ament_python set-up for cdsm_ros (also installable with pip)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'cdsm_ros'

setup(
    name=PACKAGE,
    version='0.1.0',
    # The flat layout said out loud: pip's editable install then uses a plain .pth file (the
    # project root on sys.path) instead of an import hook that warns about shadowing folders.
    package_dir={'': '.'},
    packages=find_packages(exclude=['test', 'test.*', 'bench', 'bench.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml', 'LICENSE']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml') + glob('config/*.dbc')),
        ('share/' + PACKAGE + '/config/trials', glob('config/trials/*.yaml')),
        ('share/' + PACKAGE + '/launch', glob('launch/*.launch.py')),
    ],
    include_package_data=True,
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='cdsm_ros maintainers',
    maintainer_email='maintainers@cdsm-ros.invalid',
    description='ROS 2 node suite for cable-driven soft continuum manipulators.',
    license='Apache-2.0',
    license_files=['LICENSE'],     # also in the wheel's dist-info
    python_requires='>=3.10',
    # cdsm_ros.entry: each one catches Ctrl-C and SIGTERM before the heavy imports.
    entry_points={
        'console_scripts': [
            'cdsm = cdsm_ros.entry:cdsm',
            'actuator_node = cdsm_ros.entry:actuator_node',
            'motor_sim_node = cdsm_ros.entry:motor_sim_node',
            'kinematics_node = cdsm_ros.entry:kinematics_node',
            'workspace_node = cdsm_ros.entry:workspace_node',
            'bringup = cdsm_ros.entry:bringup',
            'trial_runner = cdsm_ros.entry:trial_runner',
            'recorder = cdsm_ros.entry:recorder',
            'tracker_sim_node = cdsm_ros.entry:tracker_sim_node',
            'tip_controller = cdsm_ros.entry:tip_controller',
        ],
    },
)
