from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'sim_pkg'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        (os.path.join('share', package_name, 'config'), glob('config/*')),
        (os.path.join('share', package_name, 'models'), glob('models/*')),
        (os.path.join('share', package_name, 'scenarios'), glob('scenarios/*')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Instrument tracking maintainers',
    maintainer_email='maintainers@example.com',
    description='MuJoCo simulation of a dVRK PSM under a dVRK ECM camera, with scenarios '
                'and the sim node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'sim_node = sim_pkg.sim_node:main'
        ],
    },
)
