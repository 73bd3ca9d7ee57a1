from glob import glob

from setuptools import find_packages, setup

package_name = 'wmds_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('../../config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='WMDS developers',
    maintainer_email='wmds-dev@example.org',
    description=('Bring-up of the WMDS graph: the wmds command (run, analyze, report, '
                 'bench), session recorder, reports.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'recorder = wmds_bringup.recorder_node:main',
            'wmds = wmds_bringup.cli:main',
        ],
    },
)
