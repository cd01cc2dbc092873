<?xml version="1.0"?>
<!-- The live pre-filter between a lidar driver and the mapping.
     roslaunch reflectfilter reflectfilter.launch topics:=/points profile:=hesai-qt64
     Outputs: /reflectfilter/labelled, /reflectfilter/valid, /reflectfilter/objects,
     /diagnostics. Any config field can be added as <param name="outlier/n_inlier" .../>. -->
<launch>
  <arg name="topics" default="" doc="input topic(s); empty: guessed from the graph"/>
  <arg name="config" default="" doc="YAML config file (reflectfilter config prints one)"/>
  <arg name="profile" default="" doc="sensor profile (reflectfilter profiles)"/>
  <arg name="queue_size" default="1" doc="scans waiting; when full the oldest is dropped"/>
  <arg name="python" default="python3" doc="the Python that has reflectfilter and rospy"/>
  <node name="reflectfilter" pkg="reflectfilter" type="reflectfilter_node" output="screen"
        required="true">
    <env name="REFLECTFILTER_PYTHON" value="$(arg python)"/>
    <param name="topics" value="$(arg topics)"/>
    <param name="config" value="$(arg config)"/>
    <param name="profile" value="$(arg profile)"/>
    <param name="queue_size" value="$(arg queue_size)"/>
  </node>
</launch>
