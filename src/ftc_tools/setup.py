from glob import glob

from setuptools import find_packages, setup

package_name = 'ftc_tools'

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
    description='Command line (scripts/ftc): run scenarios through the node graph, record MCAP bags (rosbag2 layout), metrics, replay and offline reprocessing.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'recorder = ftc_tools.recorder:main',
        ],
        # the ftc_graph fixture of ftc_tools.ros_testing (re-exported as ftc_tools.testing), for users' own integration tests
        'pytest11': [
            'ftc = ftc_tools.ros_testing',
        ],
    },
)
