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
        ('share/' + package_name, ['package.xml', 'requirements-workspace.txt']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.json')
         + glob('config/*.xml')),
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
            'diffdrive_sim = planar_robot.entry:diffdrive_sim',
            'drive_script = planar_robot.entry:drive_script',
            'scan_replayer = planar_robot.entry:scan_replayer',
            'laser_sim = planar_robot.entry:laser_sim',
            'sim_clock = planar_robot.entry:sim_clock',
            'scan_to_world = planar_robot.entry:scan_to_world',
            'scan_to_map = planar_robot.entry:scan_to_map',
            'localizer = planar_robot.entry:localizer',
            'foxglove_server = planar_robot.entry:foxglove_server',
            'bag_record = planar_robot.entry:bag_record',
            'bag_play = planar_robot.entry:bag_play',
            'bag_info = planar_robot.entry:bag_info',
            'bag_repair = planar_robot.entry:bag_repair',
            'plot_bag = planar_robot.entry:plot_bag',
            'lab_demo = planar_robot.entry:lab_demo',
        ],
        # The test helpers as a pytest plugin: pytest loads it from the installed package
        # (its egg-info's entry_points.txt, also with colcon's --symlink-install).
        'pytest11': ['planar_robot.testing.plugin = planar_robot.testing.plugin'],
    },
)
