from glob import glob

from setuptools import find_packages, setup

package_name = 'ftc_observer'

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
    description='Sliding-mode state observer, Luenberger baseline and time-delay fault estimator (seed 000 eqs 11-16) as pure modules and rclpy nodes.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'observer = ftc_observer.observer_node:main',
            'fault_estimator = ftc_observer.fault_estimator_node:main',
        ],
    },
)
