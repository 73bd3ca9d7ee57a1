from setuptools import find_packages, setup

package_name = 'wmds_mca'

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
    description=('Vehicle input (manoeuvres, log replay) and the motion cueing algorithm'
                 ' of the WMDS.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'vehicle_input = wmds_mca.vehicle_input_node:main',
            'mca = wmds_mca.mca_node:main',
        ],
    },
)
