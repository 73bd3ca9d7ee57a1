from setuptools import find_packages, setup

package_name = 'wmds_motion_control'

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
    maintainer='WMDS developers',
    maintainer_email='wmds-dev@example.org',
    description=('Motion control of the WMDS: wheel loads, force distribution, steer and'
                 ' slip, PI loop, power model.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'motion_control = wmds_motion_control.motion_control_node:main',
        ],
    },
)
