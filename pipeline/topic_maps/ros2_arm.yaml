# Example topic map for a ROS 2 arm recorded with `ros2 bag record -s mcap` (rosbag2, ros2msg/cdr).
# Leader-follower teleoperation: the follower's /joint_states is the observation, the leader arm's
# joint states (what the operator commanded) are the action. Adjust topics and joint names to your robot.
name: ros2_arm
fps: 10                      # dataset rate; rosbag2 has no episode metadata to take it from
robot_type: ros2_arm
features:
  observation.state:
    topic: /joint_states
    schema: [sensor_msgs/msg/JointState]
    field: position
    names: [joint1, joint2, joint3, joint4, joint5, joint6, gripper]   # picked by name, in this order
  action:
    topic: /leader/joint_states
    schema: [sensor_msgs/msg/JointState]
    field: position
    names: [joint1, joint2, joint3, joint4, joint5, joint6, gripper]
  observation.images.front:
    topic: /front_camera/image_raw
    schema: [sensor_msgs/msg/Image]
  observation.images.wrist:
    topic: /wrist_camera/image_raw/compressed
    schema: [sensor_msgs/msg/CompressedImage]
