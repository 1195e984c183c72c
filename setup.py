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
        (f'share/{PACKAGE}/config', glob('config/*.yaml') + glob('config/*.dbc')),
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
    ],
    extras_require={'test': ['pytest>=7', 'hypothesis>=6.80', 'ruff>=0.5']},
    zip_safe=True,
    entry_points={
        'console_scripts': [
            'biped-balance = biped_balance.cli:main',
        ],
    },
)
