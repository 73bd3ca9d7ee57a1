from setuptools import find_packages, setup

package_name = 'wmds_drive_can'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml', 'README.md']),
        ('share/' + package_name + '/dbc', ['wmds_drive_can/dbc/bamocar_d3.dbc']),
    ],
    install_requires=['setuptools'],
    package_data={package_name: ['dbc/*.dbc']},
    zip_safe=True,
    maintainer='WMDS developers',
    maintainer_email='wmds-dev@example.org',
    description=('CAN bridge to the six Unitek BAMOCAR-D3 inverters of the WMDS (codec, '
                 'DBC, python-can bus handling).'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'can_bridge = wmds_drive_can.can_bridge_node:main',
        ],
    },
)
