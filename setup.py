"""ament_python packaging of planar_robot."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'planar_robot'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.json')),
        ('share/' + package_name + '/data', glob('data/*.dat') + glob('data/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='planar_robot maintainers',
    maintainer_email='planar_robot@example.com',
    description='A mobile-robotics lab as live ROS 2 software.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'diffdrive_sim = planar_robot.nodes.diffdrive_sim:main',
            'drive_script = planar_robot.nodes.drive_script:main',
            'scan_replayer = planar_robot.nodes.scan_replayer:main',
            'scan_to_world = planar_robot.nodes.scan_to_world:main',
            'foxglove_server = planar_robot.nodes.foxglove_server:main',
            'bag_record = planar_robot.bag.record_cli:main',
            'bag_play = planar_robot.bag.play_cli:main',
            'bag_info = planar_robot.bag.info_cli:main',
            'bag_repair = planar_robot.bag.repair_cli:main',
            'plot_bag = planar_robot.lab.plot_bag:main',
            'lab_demo = planar_robot.lab.demo:main',
        ],
    },
)
