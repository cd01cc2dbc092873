<?xml version="1.0"?>
<!-- The live pre-filter between a lidar driver and the mapping.
     roslaunch reflectfilter reflectfilter.launch topics:=/points profile:=hesai-qt64
     Outputs: /reflectfilter/labelled, /reflectfilter/valid, /reflectfilter/objects,
     /diagnostics; with postfilter:=true also /reflectfilter/final (the re-labelled scans the
     post-filter made final) and /reflectfilter/map (the fused map, latched).
     Any config field can be added as <param name="outlier/n_inlier" .../>. -->
<launch>
  <arg name="topics" default="" doc="input topic(s); empty: guessed from the graph"/>
  <arg name="config" default="" doc="YAML config file (reflectfilter config prints one)"/>
  <arg name="profile" default="" doc="sensor profile (reflectfilter profiles)"/>
  <arg name="queue_size" default="1" doc="scans waiting; when full the oldest is dropped"/>
  <arg name="workers" default="1" doc="scans filtered at once (one filter run may take longer than the sensor's period); published in the order received"/>
  <arg name="worker_mode" default="thread" doc="where the workers filter: thread (the node's own) or process (one each)"/>
  <arg name="postfilter" default="false" doc="also fuse the scans: ~final and ~map"/>
  <arg name="fixed_frame" default="" doc="post-filter: the frame scans are fused in (poses from /tf); empty: as if taken from one place"/>
  <arg name="map_rate" default="0.5" doc="post-filter: ~map is published at most this often (Hz)"/>
  <arg name="map_voxel" default="0.05" doc="post-filter: one map point per cube of this size (m); 0 keeps every point"/>
  <arg name="end_after" default="2.0" doc="post-filter: seconds without a scan that end the sequence"/>
  <arg name="python" default="python3" doc="the Python that has reflectfilter and rospy"/>
  <node name="reflectfilter" pkg="reflectfilter" type="reflectfilter_node" output="screen"
        required="true">
    <env name="REFLECTFILTER_PYTHON" value="$(arg python)"/>
    <param name="topics" value="$(arg topics)"/>
    <param name="config" value="$(arg config)"/>
    <param name="profile" value="$(arg profile)"/>
    <param name="queue_size" value="$(arg queue_size)"/>
    <param name="workers" value="$(arg workers)"/>
    <param name="worker_mode" value="$(arg worker_mode)"/>
    <param name="fuse" value="$(arg postfilter)"/>
    <param name="fixed_frame" value="$(arg fixed_frame)"/>
    <param name="map_rate" value="$(arg map_rate)"/>
    <param name="map_voxel" value="$(arg map_voxel)"/>
    <param name="end_after" value="$(arg end_after)"/>
  </node>
</launch>
