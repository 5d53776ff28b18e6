from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'perception_node'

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
    description='RGB-D segmentation, object matching, voxel shape codes, and the perception node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'perception = perception_node.perception_node:main',
            'train_matching = perception_node.train_matching:main',
            'train_autoencoder = perception_node.train_autoencoder:main',
            'evaluate_perception = perception_node.evaluate_perception:main',
            'benchmark_perception = perception_node.benchmark_perception:main',
        ],
    },
)
