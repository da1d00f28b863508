<?xml version="1.0"?>
<robot name="barrett_bh8_282">
  <!-- Simplified model authored by goag from measured kinematic tables (GeorgeWuzy/CEDex-Grasp@c5acc16); primitive geometry fitted to the measured link extents. -->
  <link name="bh_base_link">
    <visual><origin xyz="1.7e-05 -9e-06 0.03" rpy="0.0 -1e-06 0.0"/><geometry><cylinder radius="0.044518" length="0.06"/></geometry></visual>
    <collision><origin xyz="1.7e-05 -9e-06 0.03" rpy="0.0 -1e-06 0.0"/><geometry><cylinder radius="0.044518" length="0.06"/></geometry></collision>
  </link>
  <link name="bh_finger_31_link">
    <visual><origin xyz="-0.048248 0.0 0.021446" rpy="0.0 0.0 0.0"/><geometry><box size="0.026 0.024 0.042892"/></geometry></visual>
    <collision><origin xyz="-0.048248 0.0 0.021446" rpy="0.0 0.0 0.0"/><geometry><box size="0.026 0.024 0.042892"/></geometry></collision>
  </link>
  <link name="bh_finger_11_link">
    <visual><origin xyz="-0.027078 0.0 0.021688" rpy="0.0 0.134373 0.0"/><geometry><box size="0.0781 0.0246 0.048022"/></geometry></visual>
    <collision><origin xyz="-0.027078 0.0 0.021688" rpy="0.0 0.134373 0.0"/><geometry><box size="0.0781 0.0246 0.048022"/></geometry></collision>
  </link>
  <link name="bh_finger_21_link">
    <visual><origin xyz="-0.027078 0.0 0.021688" rpy="0.0 0.134373 0.0"/><geometry><box size="0.0781 0.0246 0.048022"/></geometry></visual>
    <collision><origin xyz="-0.027078 0.0 0.021688" rpy="0.0 0.134373 0.0"/><geometry><box size="0.0781 0.0246 0.048022"/></geometry></collision>
  </link>
  <link name="bh_finger_32_link">
    <visual><origin xyz="-0.031787 0.002853 0.000776" rpy="7.4e-05 -0.000742 -0.085291"/><geometry><box size="0.088227 0.02527 0.021015"/></geometry></visual>
    <collision><origin xyz="-0.031787 0.002853 0.000776" rpy="7.4e-05 -0.000742 -0.085291"/><geometry><box size="0.088227 0.02527 0.021015"/></geometry></collision>
  </link>
  <link name="bh_finger_12_link">
    <visual><origin xyz="-0.031787 0.002853 0.000776" rpy="7.4e-05 -0.000742 -0.085291"/><geometry><box size="0.088227 0.02527 0.021015"/></geometry></visual>
    <collision><origin xyz="-0.031787 0.002853 0.000776" rpy="7.4e-05 -0.000742 -0.085291"/><geometry><box size="0.088227 0.02527 0.021015"/></geometry></collision>
  </link>
  <link name="bh_finger_22_link">
    <visual><origin xyz="-0.031787 0.002853 0.000776" rpy="7.4e-05 -0.000742 -0.085291"/><geometry><box size="0.088227 0.02527 0.021015"/></geometry></visual>
    <collision><origin xyz="-0.031787 0.002853 0.000776" rpy="7.4e-05 -0.000742 -0.085291"/><geometry><box size="0.088227 0.02527 0.021015"/></geometry></collision>
  </link>
  <link name="bh_finger_33_link">
    <visual><origin xyz="-0.017043 0.016719 0.0006" rpy="0.0 0.0 -0.783546"/><geometry><box size="0.066716 0.01863 0.023"/></geometry></visual>
    <collision><origin xyz="-0.017043 0.016719 0.0006" rpy="0.0 0.0 -0.783546"/><geometry><box size="0.066716 0.01863 0.023"/></geometry></collision>
  </link>
  <link name="bh_finger_13_link">
    <visual><origin xyz="-0.017043 0.016719 0.0006" rpy="0.0 0.0 -0.783546"/><geometry><box size="0.066716 0.01863 0.023"/></geometry></visual>
    <collision><origin xyz="-0.017043 0.016719 0.0006" rpy="0.0 0.0 -0.783546"/><geometry><box size="0.066716 0.01863 0.023"/></geometry></collision>
  </link>
  <link name="bh_finger_23_link">
    <visual><origin xyz="-0.017043 0.016719 0.0006" rpy="0.0 0.0 -0.783546"/><geometry><box size="0.066716 0.01863 0.023"/></geometry></visual>
    <collision><origin xyz="-0.017043 0.016719 0.0006" rpy="0.0 0.0 -0.783546"/><geometry><box size="0.066716 0.01863 0.023"/></geometry></collision>
  </link>
  <joint name="bh_j31_joint" type="fixed">
    <parent link="bh_base_link"/>
    <child link="bh_finger_31_link"/>
    <origin xyz="0.0 0.0 0.0252" rpy="0.0 0.0 -1.570796327"/>
  </joint>
  <joint name="bh_j11_joint" type="revolute">
    <parent link="bh_base_link"/>
    <child link="bh_finger_11_link"/>
    <origin xyz="-0.025 0.0 0.0252" rpy="0.0 0.0 1.5708"/>
    <axis xyz="0.0 0.0 -1.0"/>
    <limit lower="0.0" upper="3.1416" effort="10" velocity="3.14"/>
  </joint>
  <joint name="bh_j21_joint" type="revolute">
    <parent link="bh_base_link"/>
    <child link="bh_finger_21_link"/>
    <origin xyz="0.025 0.0 0.0252" rpy="0.0 0.0 1.5708"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="0.0" upper="3.1416" effort="10" velocity="3.14"/>
    <mimic joint="bh_j11_joint" multiplier="1.0" offset="0.0"/>
  </joint>
  <joint name="bh_j32_joint" type="revolute">
    <parent link="bh_finger_31_link"/>
    <child link="bh_finger_32_link"/>
    <origin xyz="-0.05 0.0 0.0339" rpy="1.5708 -8.8281e-17 0.0"/>
    <axis xyz="0.0 0.0 -1.0"/>
    <limit lower="0.0" upper="2.44" effort="10" velocity="3.14"/>
  </joint>
  <joint name="bh_j12_joint" type="revolute">
    <parent link="bh_finger_11_link"/>
    <child link="bh_finger_12_link"/>
    <origin xyz="-0.05 0.0 0.0339" rpy="1.5708 0.0 0.0"/>
    <axis xyz="0.0 0.0 -1.0"/>
    <limit lower="0.0" upper="2.44" effort="10" velocity="3.14"/>
  </joint>
  <joint name="bh_j22_joint" type="revolute">
    <parent link="bh_finger_21_link"/>
    <child link="bh_finger_22_link"/>
    <origin xyz="-0.05 0.0 0.0339" rpy="1.5708 -8.8281e-17 0.0"/>
    <axis xyz="0.0 0.0 -1.0"/>
    <limit lower="0.0" upper="2.44" effort="10" velocity="3.14"/>
  </joint>
  <joint name="bh_j33_joint" type="revolute">
    <parent link="bh_finger_32_link"/>
    <child link="bh_finger_33_link"/>
    <origin xyz="-0.069936 0.003 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 0.0 -1.0"/>
    <limit lower="0.0" upper="0.84" effort="10" velocity="3.14"/>
    <mimic joint="bh_j32_joint" multiplier="0.344262295082" offset="0.0"/>
  </joint>
  <joint name="bh_j13_joint" type="revolute">
    <parent link="bh_finger_12_link"/>
    <child link="bh_finger_13_link"/>
    <origin xyz="-0.069936 0.003 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 0.0 -1.0"/>
    <limit lower="0.0" upper="0.84" effort="10" velocity="3.14"/>
    <mimic joint="bh_j12_joint" multiplier="0.344262295082" offset="0.0"/>
  </joint>
  <joint name="bh_j23_joint" type="revolute">
    <parent link="bh_finger_22_link"/>
    <child link="bh_finger_23_link"/>
    <origin xyz="-0.069936 0.003 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 0.0 -1.0"/>
    <limit lower="0.0" upper="0.84" effort="10" velocity="3.14"/>
    <mimic joint="bh_j22_joint" multiplier="0.344262295082" offset="0.0"/>
  </joint>
</robot>
