"""A live pre-filter between a lidar driver and the mapping: the ROS node and its parts.

The parts that do not depend on a ROS client library sit here so that any node (ROS 1 now,
a ROS 2 node later) is a thin layer over them:

- :mod:`reflectfilter.node.convert`: received messages → scans (through the decoders of
  :mod:`reflectfilter.io.ros`), labelled scans → PointCloud2 parts, objects → markers;
- :mod:`reflectfilter.node.params`: the configuration from a YAML file and ROS parameters;
- :mod:`reflectfilter.node.queue`: the drop-oldest queue between the driver's callbacks and
  the filter, the pairing of two returns' clouds;
- :mod:`reflectfilter.node.worker`: the filter workers, the order they publish in, and the
  diagnostics figures; :mod:`reflectfilter.node.pool`: a worker's filter in a process;
- :mod:`reflectfilter.node.postfilter`: the post-filter thread and the fused map;
- :mod:`reflectfilter.node.messages` and :mod:`reflectfilter.node.ros1`: the rospy node
  (needs Debian's ROS 1 packages).
"""
