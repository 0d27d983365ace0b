from glob import glob

from setuptools import find_packages, setup

package_name = 'vehicle_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/scenarios', glob('scenarios/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='FTC path following maintainers',
    maintainer_email='maintainers@ftc-path-following.org',
    description='4WS4WD two-track vehicle plant with combined-slip tyres, actuators, faults and sensors, and the lockstep simulator node that closes the loop.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'simulator = vehicle_sim.simulator_node:main',
        ],
    },
)
