"""Setup for biped_balance: an ament_python package that also installs with plain pip."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'biped_balance'

setup(
    name=PACKAGE,
    version='0.1.0',
    description='GRF/CoP integral feedback + gravity compensation biped balance control',
    license='Apache-2.0',
    python_requires='>=3.11',
    packages=find_packages(exclude=['test', 'test.*', 'bench', 'bench.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/launch', glob('launch/*.launch.py')),
        (f'share/{PACKAGE}/config',
         glob('config/*.yaml') + glob('config/*.dbc') + glob('config/*.xml')
         + glob('config/*.json')),
    ],
    install_requires=[
        'numpy>=1.26',
        'scipy>=1.11',
        'matplotlib>=3.6',
        'python-can>=4.3',
        'cantools>=39',
        'rosbags>=0.10',
        'PyYAML>=6',
        'tqdm>=4.64',
        'mcap>=1.1',
    ],
    extras_require={
        'test': ['pytest>=7', 'hypothesis>=6.80', 'ruff>=0.5'],
        # ROS 2 Jazzy from PyPI wheels (a venv without a ROS install). Never on the robot
        # PC: there rclpy comes from the Jazzy install (package.xml, rosdep); two rclpy in
        # one environment break. Always the ros-jazzy-* names (plain ros-rclpy is another
        # distribution).
        'ros': ['ros-jazzy-rclpy[fastrtps]', 'ros-jazzy-common-interfaces'],
    },
    zip_safe=True,
    entry_points={
        'console_scripts': [
            'biped-balance = biped_balance.cli:main',
            'hardware_bridge = hardware_bridge.nodes.bridge_node:main',
            'mock_hardware = hardware_bridge.nodes.mock_node:main',
            'cop_estimator = balance_controller.nodes.cop_estimator_node:main',
            'balance = balance_controller.nodes.balance_node:main',
            'balance_suite = biped_balance.nodes.suite:main',
        ],
    },
)
