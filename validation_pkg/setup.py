from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'validation_pkg'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        (os.path.join('share', package_name, 'config'), glob('config/*')),
        (os.path.join('share', package_name, 'launch'), glob('launch/*')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Instrument tracking maintainers',
    maintainer_email='maintainers@example.com',
    description='Ground truth by Pinocchio, the MCAP recorder, the offline scorer and the '
                "paper's experiments.",
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'kinematics_node = validation_pkg.truth.kinematics_node:main',
            'recorder_node = validation_pkg.recording.recorder_node:main',
            'score_bag = validation_pkg.scoring.score_cli:main',
            'calibrate_tracker = validation_pkg.calibration.calibrate_cli:main',
            'paper_table1 = validation_pkg.experiments.table1_cli:main',
            'run_matrix = validation_pkg.matrix.matrix_cli:main',
            'register_camera = validation_pkg.registration.register_cli:main',
        ],
    },
)
