from setuptools import find_packages, setup

package_name = 'bench_pkg'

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
    description='The benchmarks of the project: every figure beside a floor measured in the '
                'same run, one table and one JSON file (launch_scripts/run_bench).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'run_bench = bench_pkg.run_bench:main',
            'bench_bag = bench_pkg.bag:main',
            'bench_sim = bench_pkg.sim:main',
            'bench_tracker = bench_pkg.tracker:main',
            'bench_live_graph = bench_pkg.live_graph:main',
            'bench_profile = bench_pkg.live_profile:main',
            'bench_recorder = bench_pkg.recorder:main',
            'bench_score = bench_pkg.score:main',
            'bench_network = bench_pkg.network:main',
            'bench_jpeg = bench_pkg.jpeg_cost:main',
            'mutation_check = bench_pkg.mutation_check:main',
        ],
    },
)
