# The state of a joint trajectory controller at one update.
std_msgs/Header header
string[] joint_names
# Desired state (the reference the controller tracks).
trajectory_msgs/JointTrajectoryPoint reference
# Measured state.
trajectory_msgs/JointTrajectoryPoint feedback
# reference - feedback.
trajectory_msgs/JointTrajectoryPoint error
# What the controller commands (efforts for a torque controller).
trajectory_msgs/JointTrajectoryPoint output

string[] multi_dof_joint_names
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_reference
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_feedback
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_error
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_output

float64 speed_scaling_factor
