<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>lqrfl_ros</name>
  <version>0.1.0</version>
  <description>
    Fuzzy-tuned LQR (LQR-FL) trajectory control of a 2-DOF planar arm, after
    Hernandez-Pineda et al. (ICINCO 2023): plant simulator, IK trajectory, LQR controller
    and Mamdani fuzzy supervisor nodes, with an offline reproduction of the paper.
  </description>
  <maintainer email="dev@lqrfl-ros.invalid">lqrfl_ros developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- python-control is the reference the LQR design is checked and timed against (the
       tests and `lqrfl bench`); the nodes solve the Riccati equation with SciPy. -->
  <exec_depend>python3-control-pip</exec_depend>
  <!-- scikit-fuzzy is not on any node's path: lqrfl_ros/bench/fuzzy_reference.py wraps it
       as the independent reference the fast fuzzy tuner is checked and timed against
       (the tests and `lqrfl bench`); networkx is a dependency of skfuzzy.control that
       skfuzzy does not declare. -->
  <exec_depend>python3-scikit-fuzzy-pip</exec_depend>
  <exec_depend>python3-networkx</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
