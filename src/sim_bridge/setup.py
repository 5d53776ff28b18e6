from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'sim_bridge'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/models', sorted(glob('models/*'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Rearrangement team',
    maintainer_email='robotics@example.com',
    description='PyBullet stand-in for the Panda cell and RealSense D415, and its bridge node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'sim_bridge = sim_bridge.sim_bridge_node:main',
            'render_scenes = sim_bridge.render_scenes:main',
            'sample_tasks = sim_bridge.sample_tasks:main',
            'bench_sim = sim_bridge.bench:main',
            'bench_topics = sim_bridge.bench_topics:main',
            'expert = sim_bridge.expert_cli:main',
            'generate_dataset = sim_bridge.generate_dataset:main',
            'dataset_sheet = sim_bridge.dataset_sheet:main',
        ],
    },
)
