from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'tracker_pkg'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        (os.path.join('share', package_name, 'config'), glob('config/*')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Instrument tracking maintainers',
    maintainer_email='maintainers@example.com',
    description="Vision tracker of the instrument band: the paper's V-RBR / V-FL method and "
                'the tracker node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'tracker_node = tracker_pkg.tracker_node:main',
            'retrack_bag = tracker_pkg.retrack_cli:main'
        ],
    },
)
