"""
The suite's DDS transport: UDPv4, not Fast DDS's shared memory, unless the user chose one.

A process killed with SIGKILL leaves its shared-memory ports behind, with their locks and
listeners. A node restarted in its place can be matched by its peers and still receive
nothing, because they keep writing to the dead port (eProsima/Fast-DDS#5053); and a
participant of another process that listened beside the dead one can later touch a port
segment Fast DDS has already unmapped, so deleting it is a segmentation fault. UDP on the
loopback keeps no such state between processes: a restarted node hears its topics again.

rmw_fastrtps adds the shared-memory transport itself for
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and ignores ``FASTDDS_BUILTIN_TRANSPORTS``
there, so that range is replaced by the package's profile, which discovers exactly as
LOCALHOST does (unicast to 127.0.0.1, no multicast) over UDPv4 only. Any other range keeps
Fast DDS's own discovery with the UDPv4 builtin transport.
"""

import os

from lqrfl_ros.core.config_paths import config_path

RANGE = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
PROFILES_FILE = 'FASTRTPS_DEFAULT_PROFILES_FILE'
BUILTIN_TRANSPORTS = 'FASTDDS_BUILTIN_TRANSPORTS'
PROFILE = 'fastdds_localhost_udp.xml'


def prefer_udp(environ=None):
    """
    Make this process and its children use UDPv4 only, unless the user chose a transport.

    A user's ``FASTDDS_BUILTIN_TRANSPORTS`` or profiles file of their own is left alone.
    Call before ``rclpy.init``: the middleware reads the environment when it creates the
    participant. Calling it again (a node started by the bootstrap) changes nothing. Return
    True if the environment was changed.
    """
    environ = os.environ if environ is None else environ
    ours = str(config_path(PROFILE))
    profiles = environ.get(PROFILES_FILE) or None
    if environ.get(BUILTIN_TRANSPORTS) or profiles not in (None, ours):
        return False
    if environ.get(RANGE) == 'LOCALHOST':
        # rmw_fastrtps ignores static peers under SYSTEM_DEFAULT: LOCALHOST keeps them.
        if environ.get('ROS_STATIC_PEERS'):
            return False
        environ[RANGE] = 'SYSTEM_DEFAULT'
        environ[PROFILES_FILE] = ours
        return True
    if profiles == ours:
        return False
    environ[BUILTIN_TRANSPORTS] = 'UDPv4'
    return True
