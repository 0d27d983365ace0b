from glob import glob

from setuptools import find_packages, setup

package_name = 'fault_monitor'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.json')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='FTC path following maintainers',
    maintainer_email='maintainers@ftc-path-following.org',
    description='Residual-threshold fault monitor that switches in rear-wheel steering (seed 001) as a pure module and an rclpy node.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'fault_monitor = fault_monitor.monitor_node:main',
            'learned_monitor = fault_monitor.learned_monitor_node:main',
        ],
    },
)
