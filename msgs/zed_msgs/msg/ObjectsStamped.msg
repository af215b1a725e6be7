# Stereolabs zed-ros2-interfaces layout (readtheroom.recordings.typestore).
std_msgs/Header header
Object[] objects
