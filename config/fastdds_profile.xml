<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS defaults for the nodes of dmp_obstacle_avoidance (FASTRTPS_DEFAULT_PROFILES_FILE; dmp-oa demo and
     launch/demo.launch.py set it). A DataWriter::write may wait up to max_blocking_time inside Fast DDS (for the
     history, the send resources); the default, 100 ms, is a hundred control periods. 2 ms: a publish that
     cannot complete in time fails (the node counts it) and the loop goes on. It does not remove the stall a
     SIGKILLed peer can still cause inside the publish (docs/architecture.md, "A peer that dies"). -->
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
