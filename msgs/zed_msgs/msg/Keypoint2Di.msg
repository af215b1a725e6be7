# Stereolabs zed-ros2-interfaces layout (readtheroom.recordings.typestore).
uint32[2] kp
