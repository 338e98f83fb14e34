from setuptools import find_packages, setup

package_name = 'common_pkg'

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
    description="What every package of the project shares: the system contract's names, "
                'stamp conversions, the node kit (parameters, main runner) and the CLI runner.',
    license='Apache-2.0',
    entry_points={'console_scripts': []},
)
