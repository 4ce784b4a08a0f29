<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS defaults for the nodes of dmp_obstacle_avoidance (FASTRTPS_DEFAULT_PROFILES_FILE; dmp-oa demo and
     launch/demo.launch.py set it). A DataWriter::write waits at most max_blocking_time inside Fast DDS (for the
     participant's send resources, the history, the flow controller); the default, 100 ms, is ten control
     periods, and after a peer was SIGKILLed a run of such waits stalled the 1 kHz loop for up to a second.
     2 ms: a publish that cannot complete in time fails (the node counts it) and the loop goes on. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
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
