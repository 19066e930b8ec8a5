from glob import glob

from setuptools import find_packages, setup

package_name = 'amphib_dynamics'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    package_data={package_name: ['data/*.yaml']},
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Amphib developers',
    maintainer_email='dev@example.com',
    description=open('package.xml').read().split('<description>')[1].split('</description>')[0],
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'sim = amphib_dynamics.nodes.sim:main',
            'tank_test = amphib_dynamics.nodes.tank_test:main',
            'motion_cue = amphib_dynamics.nodes.motion_cue:main',
            'ramp_figure = amphib_dynamics.figures:main',
        ],
    },
)
