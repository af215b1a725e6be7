# ROS4HRI (REP-155) list of the ids currently tracked (/humans/persons/tracked, ...).
std_msgs/Header header
string[] ids
