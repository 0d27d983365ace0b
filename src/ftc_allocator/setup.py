from glob import glob

from setuptools import find_packages, setup

package_name = 'ftc_allocator'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='FTC path following maintainers',
    maintainer_email='maintainers@ftc-path-following.org',
    description='Orientated tyre-force allocation to four in-wheel motors (seed 000 eqs 23-32) as a pure module and an rclpy node.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'torque_allocator = ftc_allocator.allocator_node:main',
        ],
    },
)
