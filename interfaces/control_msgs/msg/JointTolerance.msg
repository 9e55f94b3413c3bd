# A tolerance of one joint, in its units (rad, rad/s, rad/s^2 for a revolute joint).
# 0 keeps the controller's default for that quantity; a negative value means no limit.
string name
float64 position
float64 velocity
float64 acceleration
