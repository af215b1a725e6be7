# ROS4HRI (REP-155) point in an image, wire-compatible with ros4hri/hri_msgs.
# x and y are normalised by the image's width and height: (0, 0) is the top-left
# corner, (1, 1) the bottom-right. c is the confidence in the point, 0 to 1.
float32 x
float32 y
float32 c
