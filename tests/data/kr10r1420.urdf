<?xml version="1.0"?>
<!-- KUKA KR 10 R1420: kuka_kr10_support/urdf/kr10r1420_macro.xacro of ros-industrial/kuka_experimental
     (commit 6fb9d8dc07ba2f86357db903acc61cc82c4d5434), expanded by hand with prefix "": ${radians(x)}
     written as repr(math.radians(x)); visual and collision meshes (not shipped here) and the
     materials include left out. Licence of kuka_kr10_support: BSD (package.xml), copyright its
     authors (C. Schindlbeck, S. Schmeisser; maintainer G.A. vd. Hoorn). See tests/data/README.md. -->
<robot name="kuka_kr10r1420">
  <link name="base_link"/>
  <link name="link_1"/>
  <link name="link_2"/>
  <link name="link_3"/>
  <link name="link_4"/>
  <link name="link_5"/>
  <link name="link_6"/>
  <link name="flange"/>
  <link name="base"/>
  <link name="tool0"/>
  <joint name="joint_a1" type="revolute">
    <origin xyz="0 0 0.450" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="link_1"/>
    <axis xyz="0 0 -1"/>
    <limit effort="0" lower="-2.9670597283903604" upper="2.9670597283903604" velocity="3.839724354387525"/>
  </joint>
  <joint name="joint_a2" type="revolute">
    <origin xyz="0.150 0 0" rpy="0 0 0"/>
    <parent link="link_1"/>
    <child link="link_2"/>
    <axis xyz="0 1 0"/>
    <limit effort="0" lower="-3.2288591161895095" upper="1.1344640137963142" velocity="3.6651914291880923"/>
  </joint>
  <joint name="joint_a3" type="revolute">
    <origin xyz="0.610 0 0" rpy="0 0 0"/>
    <parent link="link_2"/>
    <child link="link_3"/>
    <axis xyz="0 1 0"/>
    <limit effort="0" lower="-2.3911010752322315" upper="2.8448866807507573" velocity="4.71238898038469"/>
  </joint>
  <joint name="joint_a4" type="revolute">
    <origin xyz="0 0 0.02" rpy="0 0 0"/>
    <parent link="link_3"/>
    <child link="link_4"/>
    <axis xyz="-1 0 0"/>
    <limit effort="0" lower="-3.2288591161895095" upper="3.2288591161895095" velocity="6.649704450098396"/>
  </joint>
  <joint name="joint_a5" type="revolute">
    <origin xyz="0.660 0 0" rpy="0 0 0"/>
    <parent link="link_4"/>
    <child link="link_5"/>
    <axis xyz="0 1 0"/>
    <limit effort="0" lower="-2.0943951023931953" upper="2.0943951023931953" velocity="5.427973973702365"/>
  </joint>
  <joint name="joint_a6" type="revolute">
    <origin xyz="0.080 0 0" rpy="0 0 0"/>
    <parent link="link_5"/>
    <child link="link_6"/>
    <axis xyz="-1 0 0"/>
    <limit effort="0" lower="-6.1086523819801535" upper="6.1086523819801535" velocity="8.587019919812102"/>
  </joint>
  <joint name="joint_a6-flange" type="fixed">
    <parent link="link_6"/>
    <child link="flange"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <joint name="base_link-base" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="base"/>
  </joint>
  <joint name="flange-tool0" type="fixed">
    <parent link="flange"/>
    <child link="tool0"/>
    <origin xyz="0 0 0" rpy="0 1.5707963267948966 0"/>
  </joint>
</robot>
