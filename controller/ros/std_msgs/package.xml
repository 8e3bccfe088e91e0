<?xml version="1.0"?>
<package format="2">
  <name>std_msgs</name>
  <version>0.0.0</version>
  <description>The std_msgs definitions the Kinova plant uses (a subset, as ROS1 defines them).</description>
  <maintainer email="sandservo@example.invalid">sandservo</maintainer>
  <license>BSD</license>
</package>
