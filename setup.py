"""ament_python set-up for cdsm_ros (also installable with pip)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'cdsm_ros'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench', 'bench.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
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
    python_requires='>=3.10',
    entry_points={
        'console_scripts': [
            'cdsm = cdsm_ros.cli:main',
            'actuator_node = cdsm_ros.ros.actuator_node:main',
            'motor_sim_node = cdsm_ros.ros.motor_sim_node:main',
            'kinematics_node = cdsm_ros.ros.kinematics_node:main',
            'workspace_node = cdsm_ros.ros.workspace_node:main',
            'bringup = cdsm_ros.ros.bringup:main',
            'trial_runner = cdsm_ros.ros.trial_runner:main',
            'recorder = cdsm_ros.ros.recorder:main',
        ],
    },
)
