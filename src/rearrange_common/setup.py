from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'rearrange_common'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        # config/ is a link to the repository's config/, the one source of truth.
        ('share/' + PACKAGE + '/config', sorted(glob('config/*.yaml') + glob('config/*.xml'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Rearrangement team',
    maintainer_email='robotics@example.com',
    description='Shared configuration loading and validation for the rearrangement cell.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
        ],
    },
)
