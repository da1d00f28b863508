<?xml version="1.0"?>
<robot name="allegro_right">
  <!-- Simplified model authored by goag from measured kinematic tables (dexsuite/dex-urdf@93505db); primitive geometry fitted to the measured link extents. -->
  <link name="base_link">
    <visual><origin xyz="-0.0091 0.000396 -0.04666" rpy="0.001163 -1.9e-05 0.000327"/><geometry><box size="0.040836 0.108726 0.096745"/></geometry></visual>
    <collision><origin xyz="-0.0091 0.000396 -0.04666" rpy="0.001163 -1.9e-05 0.000327"/><geometry><box size="0.040836 0.108726 0.096745"/></geometry></collision>
  </link>
  <link name="palm"/>
  <link name="link_0.0">
    <visual><origin xyz="-2.6e-05 0.0 0.011" rpy="0.0 0.0 0.0"/><geometry><box size="0.019547 0.0269 0.022"/></geometry></visual>
    <collision><origin xyz="-2.6e-05 0.0 0.011" rpy="0.0 0.0 0.0"/><geometry><box size="0.019547 0.0269 0.022"/></geometry></collision>
  </link>
  <link name="link_4.0">
    <visual><origin xyz="-2.6e-05 0.0 0.011" rpy="0.0 0.0 0.0"/><geometry><box size="0.019547 0.0269 0.022"/></geometry></visual>
    <collision><origin xyz="-2.6e-05 0.0 0.011" rpy="0.0 0.0 0.0"/><geometry><box size="0.019547 0.0269 0.022"/></geometry></collision>
  </link>
  <link name="link_8.0">
    <visual><origin xyz="-2.6e-05 0.0 0.011" rpy="0.0 0.0 0.0"/><geometry><box size="0.019547 0.0269 0.022"/></geometry></visual>
    <collision><origin xyz="-2.6e-05 0.0 0.011" rpy="0.0 0.0 0.0"/><geometry><box size="0.019547 0.0269 0.022"/></geometry></collision>
  </link>
  <link name="link_12.0">
    <visual><origin xyz="-0.01835 0.009 0.01636" rpy="0.0 0.0 0.0"/><geometry><box size="0.0417 0.034 0.04872"/></geometry></visual>
    <collision><origin xyz="-0.01835 0.009 0.01636" rpy="0.0 0.0 0.0"/><geometry><box size="0.0417 0.034 0.04872"/></geometry></collision>
  </link>
  <link name="wrist"/>
  <link name="link_1.0">
    <visual><origin xyz="0.0 -5e-05 0.027179" rpy="0.0 0.0 0.0"/><geometry><box size="0.0196 0.027 0.071242"/></geometry></visual>
    <collision><origin xyz="0.0 -5e-05 0.027179" rpy="0.0 0.0 0.0"/><geometry><box size="0.0196 0.027 0.071242"/></geometry></collision>
  </link>
  <link name="link_5.0">
    <visual><origin xyz="0.0 -5e-05 0.027179" rpy="0.0 0.0 0.0"/><geometry><box size="0.0196 0.027 0.071242"/></geometry></visual>
    <collision><origin xyz="0.0 -5e-05 0.027179" rpy="0.0 0.0 0.0"/><geometry><box size="0.0196 0.027 0.071242"/></geometry></collision>
  </link>
  <link name="link_9.0">
    <visual><origin xyz="0.0 -5e-05 0.027179" rpy="0.0 0.0 0.0"/><geometry><box size="0.0196 0.027 0.071242"/></geometry></visual>
    <collision><origin xyz="0.0 -5e-05 0.027179" rpy="0.0 0.0 0.0"/><geometry><box size="0.0196 0.027 0.071242"/></geometry></collision>
  </link>
  <link name="link_13.0">
    <visual><origin xyz="0.0 0.0 0.010759" rpy="0.0 0.0 0.0"/><geometry><box size="0.0196 0.0269 0.021853"/></geometry></visual>
    <collision><origin xyz="0.0 0.0 0.010759" rpy="0.0 0.0 0.0"/><geometry><box size="0.0196 0.0269 0.021853"/></geometry></collision>
  </link>
  <link name="link_2.0">
    <visual><origin xyz="0.0 -5e-05 0.020955" rpy="0.0 0.0 0.0"/><geometry><box size="0.0196 0.027 0.05249"/></geometry></visual>
    <collision><origin xyz="0.0 -5e-05 0.020955" rpy="0.0 0.0 0.0"/><geometry><box size="0.0196 0.027 0.05249"/></geometry></collision>
  </link>
  <link name="link_6.0">
    <visual><origin xyz="0.0 -5e-05 0.020955" rpy="0.0 0.0 0.0"/><geometry><box size="0.0196 0.027 0.05249"/></geometry></visual>
    <collision><origin xyz="0.0 -5e-05 0.020955" rpy="0.0 0.0 0.0"/><geometry><box size="0.0196 0.027 0.05249"/></geometry></collision>
  </link>
  <link name="link_10.0">
    <visual><origin xyz="0.0 -5e-05 0.020955" rpy="0.0 0.0 0.0"/><geometry><box size="0.0196 0.027 0.05249"/></geometry></visual>
    <collision><origin xyz="0.0 -5e-05 0.020955" rpy="0.0 0.0 0.0"/><geometry><box size="0.0196 0.027 0.05249"/></geometry></collision>
  </link>
  <link name="link_14.0">
    <visual><origin xyz="0.0 5e-05 0.024507" rpy="0.0 0.0 0.0"/><geometry><box size="0.0196 0.027 0.066387"/></geometry></visual>
    <collision><origin xyz="0.0 5e-05 0.024507" rpy="0.0 0.0 0.0"/><geometry><box size="0.0196 0.027 0.066387"/></geometry></collision>
  </link>
  <link name="link_3.0">
    <visual><origin xyz="0.0 0.0 0.004725" rpy="0.0 0.0 0.0"/><geometry><box size="0.0196 0.0269 0.021951"/></geometry></visual>
    <collision><origin xyz="0.0 0.0 0.004725" rpy="0.0 0.0 0.0"/><geometry><box size="0.0196 0.0269 0.021951"/></geometry></collision>
  </link>
  <link name="link_7.0">
    <visual><origin xyz="0.0 0.0 0.004725" rpy="0.0 0.0 0.0"/><geometry><box size="0.0196 0.0269 0.021951"/></geometry></visual>
    <collision><origin xyz="0.0 0.0 0.004725" rpy="0.0 0.0 0.0"/><geometry><box size="0.0196 0.0269 0.021951"/></geometry></collision>
  </link>
  <link name="link_11.0">
    <visual><origin xyz="0.0 0.0 0.004725" rpy="0.0 0.0 0.0"/><geometry><box size="0.0196 0.0269 0.021951"/></geometry></visual>
    <collision><origin xyz="0.0 0.0 0.004725" rpy="0.0 0.0 0.0"/><geometry><box size="0.0196 0.0269 0.021951"/></geometry></collision>
  </link>
  <link name="link_15.0">
    <visual><origin xyz="0.0 5e-05 0.01125" rpy="0.0 0.0 0.0"/><geometry><box size="0.0196 0.027 0.0401"/></geometry></visual>
    <collision><origin xyz="0.0 5e-05 0.01125" rpy="0.0 0.0 0.0"/><geometry><box size="0.0196 0.027 0.0401"/></geometry></collision>
  </link>
  <link name="link_3.0_tip">
    <visual><origin xyz="0.0 0.0 -0.011544" rpy="5e-06 1e-05 0.0"/><geometry><cylinder radius="0.011999" length="0.022912"/></geometry></visual>
    <collision><origin xyz="0.0 0.0 -0.011544" rpy="5e-06 1e-05 0.0"/><geometry><cylinder radius="0.011999" length="0.022912"/></geometry></collision>
  </link>
  <link name="link_7.0_tip">
    <visual><origin xyz="0.0 0.0 -0.011544" rpy="5e-06 1e-05 0.0"/><geometry><cylinder radius="0.011999" length="0.022912"/></geometry></visual>
    <collision><origin xyz="0.0 0.0 -0.011544" rpy="5e-06 1e-05 0.0"/><geometry><cylinder radius="0.011999" length="0.022912"/></geometry></collision>
  </link>
  <link name="link_11.0_tip">
    <visual><origin xyz="0.0 0.0 -0.011544" rpy="5e-06 1e-05 0.0"/><geometry><cylinder radius="0.011999" length="0.022912"/></geometry></visual>
    <collision><origin xyz="0.0 0.0 -0.011544" rpy="5e-06 1e-05 0.0"/><geometry><cylinder radius="0.011999" length="0.022912"/></geometry></collision>
  </link>
  <link name="link_15.0_tip">
    <visual><origin xyz="0.0 0.0 -0.011544" rpy="5e-06 1e-05 0.0"/><geometry><cylinder radius="0.011999" length="0.022912"/></geometry></visual>
    <collision><origin xyz="0.0 0.0 -0.011544" rpy="5e-06 1e-05 0.0"/><geometry><cylinder radius="0.011999" length="0.022912"/></geometry></collision>
  </link>
  <joint name="palm_joint" type="fixed">
    <parent link="base_link"/>
    <child link="palm"/>
    <origin xyz="0.0 0.0 -0.065" rpy="0.0 -0.0 0.0"/>
  </joint>
  <joint name="joint_0.0" type="revolute">
    <parent link="base_link"/>
    <child link="link_0.0"/>
    <origin xyz="0.0 0.0435 -0.001542" rpy="-0.08726646255 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-0.47" upper="0.47" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_4.0" type="revolute">
    <parent link="base_link"/>
    <child link="link_4.0"/>
    <origin xyz="0.0 0.0 0.0007" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-0.47" upper="0.47" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_8.0" type="revolute">
    <parent link="base_link"/>
    <child link="link_8.0"/>
    <origin xyz="0.0 -0.0435 -0.001542" rpy="0.08726646255 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-0.47" upper="0.47" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_12.0" type="revolute">
    <parent link="base_link"/>
    <child link="link_12.0"/>
    <origin xyz="-0.0182 0.019333 -0.045987" rpy="0.0 -1.65806278845 -1.5707963259"/>
    <axis xyz="-1.0 0.0 0.0"/>
    <limit lower="0.263" upper="1.396" effort="10" velocity="3.14"/>
  </joint>
  <joint name="wrist_joint" type="fixed">
    <parent link="palm"/>
    <child link="wrist"/>
    <origin xyz="0.0 0.0 -0.03" rpy="0.0 0.0 0.0"/>
  </joint>
  <joint name="joint_1.0" type="revolute">
    <parent link="link_0.0"/>
    <child link="link_1.0"/>
    <origin xyz="0.0 0.0 0.0164" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.196" upper="1.61" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_5.0" type="revolute">
    <parent link="link_4.0"/>
    <child link="link_5.0"/>
    <origin xyz="0.0 0.0 0.0164" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.196" upper="1.61" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_9.0" type="revolute">
    <parent link="link_8.0"/>
    <child link="link_9.0"/>
    <origin xyz="0.0 0.0 0.0164" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.196" upper="1.61" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_13.0" type="revolute">
    <parent link="link_12.0"/>
    <child link="link_13.0"/>
    <origin xyz="-0.027 0.005 0.0399" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-0.105" upper="1.163" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_2.0" type="revolute">
    <parent link="link_1.0"/>
    <child link="link_2.0"/>
    <origin xyz="0.0 0.0 0.054" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.174" upper="1.709" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_6.0" type="revolute">
    <parent link="link_5.0"/>
    <child link="link_6.0"/>
    <origin xyz="0.0 0.0 0.054" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.174" upper="1.709" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_10.0" type="revolute">
    <parent link="link_9.0"/>
    <child link="link_10.0"/>
    <origin xyz="0.0 0.0 0.054" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.174" upper="1.709" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_14.0" type="revolute">
    <parent link="link_13.0"/>
    <child link="link_14.0"/>
    <origin xyz="0.0 0.0 0.0177" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.189" upper="1.644" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_3.0" type="revolute">
    <parent link="link_2.0"/>
    <child link="link_3.0"/>
    <origin xyz="0.0 0.0 0.0384" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.227" upper="1.618" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_7.0" type="revolute">
    <parent link="link_6.0"/>
    <child link="link_7.0"/>
    <origin xyz="0.0 0.0 0.0384" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.227" upper="1.618" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_11.0" type="revolute">
    <parent link="link_10.0"/>
    <child link="link_11.0"/>
    <origin xyz="0.0 0.0 0.0384" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.227" upper="1.618" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_15.0" type="revolute">
    <parent link="link_14.0"/>
    <child link="link_15.0"/>
    <origin xyz="0.0 0.0 0.0514" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.162" upper="1.719" effort="10" velocity="3.14"/>
  </joint>
  <joint name="joint_3.0_tip" type="fixed">
    <parent link="link_3.0"/>
    <child link="link_3.0_tip"/>
    <origin xyz="0.0 0.0 0.0387" rpy="0.0 0.0 0.0"/>
  </joint>
  <joint name="joint_7.0_tip" type="fixed">
    <parent link="link_7.0"/>
    <child link="link_7.0_tip"/>
    <origin xyz="0.0 0.0 0.0387" rpy="0.0 0.0 0.0"/>
  </joint>
  <joint name="joint_11.0_tip" type="fixed">
    <parent link="link_11.0"/>
    <child link="link_11.0_tip"/>
    <origin xyz="0.0 0.0 0.0387" rpy="0.0 0.0 0.0"/>
  </joint>
  <joint name="joint_15.0_tip" type="fixed">
    <parent link="link_15.0"/>
    <child link="link_15.0_tip"/>
    <origin xyz="0.0 0.0 0.0543" rpy="0.0 0.0 0.0"/>
  </joint>
</robot>
