from glob import glob

from setuptools import find_packages, setup

package_name = 'ftc_controller'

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
    description='Path-following controllers: baseline follower, upper-layer sliding-mode controller (seed 000 eqs 17-22) and rear-steer flatness/backstepping control (seed 001).',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'rear_steer_controller = ftc_controller.rear_steer_node:main',
            'front_nominal_controller = ftc_controller.front_nominal_node:main',
            'smc_controller = ftc_controller.smc_node:main',
            'baseline_controller = ftc_controller.baseline_node:main',
            'path_tracker = ftc_controller.path_tracker_node:main',
        ],
    },
)
