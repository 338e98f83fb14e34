from setuptools import find_packages, setup

package_name = 'bag_pkg'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Instrument tracking maintainers',
    maintainer_email='maintainers@example.com',
    description='rosbag2-compatible MCAP bag reading, writing and recovery in pure Python '
                '(no rosbag2 needed).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'recover_bag = bag_pkg.recover_cli:main',
        ],
    },
)
