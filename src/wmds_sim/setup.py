from setuptools import find_packages, setup

package_name = 'wmds_sim'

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
    description=('Simulated plant of the WMDS: base dynamics, lifting brake, BAMOCAR-D3 '
                 'and relay-module emulation on the CAN bus.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'plant = wmds_sim.plant_node:main',
        ],
    },
)
