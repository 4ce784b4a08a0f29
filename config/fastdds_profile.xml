<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS defaults for the nodes of dmp_obstacle_avoidance (FASTRTPS_DEFAULT_PROFILES_FILE; dmp-oa demo and
     launch/demo.launch.py set it, together with ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT so that rmw_fastrtps
     applies this file as it is).

     Participants: UDPv4 on 127.0.0.1 alone, no shared-memory transport. A shared-memory port is guarded by a mutex
     in shared memory; a peer SIGKILLed while it held its port's mutex left the survivors' Fast DDS threads waiting
     on that mutex for up to seconds, and with them the publish of the 1 kHz setpoint (gdb: the asynchronous writer
     thread in SharedMemManager::Port::try_push -> interprocess_mutex::lock; docs/architecture.md, "A peer that
     dies"). ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST would make rmw_fastrtps add that transport whatever this file
     or FASTDDS_BUILTIN_TRANSPORTS say; the interface allow-list below keeps discovery and traffic on the host.

     Writers: a DataWriter::write may wait up to max_blocking_time inside Fast DDS (for the history, the send
     resources); the default, 100 ms, is a hundred control periods. 2 ms: a publish that cannot complete in time
     fails (the node counts it) and the loop goes on. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
    <transport_descriptors>
        <transport_descriptor>
            <transport_id>dmp_obstacle_avoidance_udp_localhost</transport_id>
            <type>UDPv4</type>
            <interfaceWhiteList>
                <address>127.0.0.1</address>
            </interfaceWhiteList>
        </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="dmp_obstacle_avoidance_participant" is_default_profile="true">
        <rtps>
            <userTransports>
                <transport_id>dmp_obstacle_avoidance_udp_localhost</transport_id>
            </userTransports>
            <useBuiltinTransports>false</useBuiltinTransports>
        </rtps>
    </participant>
    <data_writer profile_name="dmp_obstacle_avoidance_writer" is_default_profile="true">
        <qos>
            <reliability>
                <max_blocking_time>
                    <sec>0</sec>
                    <nanosec>2000000</nanosec>
                </max_blocking_time>
            </reliability>
        </qos>
    </data_writer>
</profiles>
