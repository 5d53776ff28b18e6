from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'actor_node'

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
    description='Pinocchio IK, Ruckig trajectories, grasping with a stability predictor, pushing.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'actor = actor_node.actor_node:main',
            'generate_grasp_data = actor_node.generate_grasp_data:main',
            'train_grasp = actor_node.train_grasp:main',
            'evaluate_actors = actor_node.evaluate_actors:main',
        ],
    },
)
