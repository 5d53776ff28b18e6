from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'coordinator_node'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/models', sorted(glob('models/*'))),
        ('share/' + PACKAGE + '/launch', sorted(glob('launch/*.launch.py'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Rearrangement team',
    maintainer_email='robotics@example.com',
    description='HetGNN coordinator, baselines, the episode loop and the /rearrange service.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'coordinator = coordinator_node.coordinator_node:main',
            'bringup = coordinator_node.bringup:main',
            'benchmark = coordinator_node.benchmark:main',
            'benchmark_failures = coordinator_node.benchmark_failures:main',
            'profile_episode = coordinator_node.profile_episode:main',
            'goal_occupancy = coordinator_node.goal_occupancy:main',
            'results_doc = coordinator_node.results_doc:main',
            'demo = coordinator_node.demo:main',
            'load_test = coordinator_node.load_test:main',
            'rearrange_client = coordinator_node.rearrange_client:main',
            'record_regression = coordinator_node.record_regression:main',
            'train_coordinator = coordinator_node.train_coordinator:main',
            'evaluate_coordinator = coordinator_node.evaluate_coordinator:main',
            'label_stability = coordinator_node.label_stability:main',
        ],
    },
)
