<?xml version="1.0"?>
<robot name="shadow_right">
  <!-- Simplified model authored by goag from measured kinematic tables (dexsuite/dex-urdf@93505db); primitive geometry fitted to the measured link extents. -->
  <link name="world"/>
  <link name="forearm">
    <visual><origin xyz="0.0 0.0 0.091399" rpy="0.0 0.0 0.0"/><geometry><cylinder radius="0.074763" length="0.182798"/></geometry></visual>
    <collision><origin xyz="0.0 0.0 0.091399" rpy="0.0 0.0 0.0"/><geometry><cylinder radius="0.074763" length="0.182798"/></geometry></collision>
  </link>
  <link name="wrist">
    <visual><origin xyz="0.002598 0.0 0.015167" rpy="0.0 0.0 0.0"/><geometry><box size="0.066602 0.0308 0.057136"/></geometry></visual>
    <collision><origin xyz="0.002598 0.0 0.015167" rpy="0.0 0.0 0.0"/><geometry><box size="0.066602 0.0308 0.057136"/></geometry></collision>
  </link>
  <link name="palm">
    <visual><origin xyz="0.000948 -0.006306 0.046246" rpy="0.0 0.0 0.0"/><geometry><box size="0.082276 0.035607 0.118844"/></geometry></visual>
    <collision><origin xyz="0.000948 -0.006306 0.046246" rpy="0.0 0.0 0.0"/><geometry><box size="0.082276 0.035607 0.118844"/></geometry></collision>
  </link>
  <link name="ee_link"/>
  <link name="imu"/>
  <link name="ffknuckle">
    <visual><origin xyz="0.0 1e-06 -1e-06" rpy="0.0 1.570796 0.0"/><geometry><cylinder radius="0.008002" length="0.012"/></geometry></visual>
    <collision><origin xyz="0.0 1e-06 -1e-06" rpy="0.0 1.570796 0.0"/><geometry><cylinder radius="0.008002" length="0.012"/></geometry></collision>
  </link>
  <link name="mfknuckle">
    <visual><origin xyz="0.0 1e-06 -1e-06" rpy="0.0 1.570796 0.0"/><geometry><cylinder radius="0.008002" length="0.012"/></geometry></visual>
    <collision><origin xyz="0.0 1e-06 -1e-06" rpy="0.0 1.570796 0.0"/><geometry><cylinder radius="0.008002" length="0.012"/></geometry></collision>
  </link>
  <link name="rfknuckle">
    <visual><origin xyz="0.0 1e-06 -1e-06" rpy="0.0 1.570796 0.0"/><geometry><cylinder radius="0.008002" length="0.012"/></geometry></visual>
    <collision><origin xyz="0.0 1e-06 -1e-06" rpy="0.0 1.570796 0.0"/><geometry><cylinder radius="0.008002" length="0.012"/></geometry></collision>
  </link>
  <link name="lfmetacarpal">
    <visual><origin xyz="0.036616 5e-05 0.015717" rpy="-0.010237 -0.608569 0.011662"/><geometry><box size="0.067621 0.022444 0.034429"/></geometry></visual>
    <collision><origin xyz="0.036616 5e-05 0.015717" rpy="-0.010237 -0.608569 0.011662"/><geometry><box size="0.067621 0.022444 0.034429"/></geometry></collision>
  </link>
  <link name="thbase">
    <visual><origin xyz="0.0 0.0 0.0" rpy="-1.570508 -0.001201 0.001201"/><geometry><cylinder radius="0.011" length="0.0"/></geometry></visual>
    <visual><origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.011"/></geometry></visual>
    <visual><origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.011"/></geometry></visual>
    <collision><origin xyz="0.0 0.0 0.0" rpy="-1.570508 -0.001201 0.001201"/><geometry><cylinder radius="0.011" length="0.0"/></geometry></collision>
    <collision><origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.011"/></geometry></collision>
    <collision><origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.011"/></geometry></collision>
  </link>
  <link name="ffproximal">
    <visual><origin xyz="3e-06 -1e-05 0.02146" rpy="0.000128 5.6e-05 0.0"/><geometry><cylinder radius="0.010017" length="0.042884"/></geometry></visual>
    <visual><origin xyz="2e-06 -8e-06 1.8e-05" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.010017"/></geometry></visual>
    <visual><origin xyz="4e-06 -1.3e-05 0.042902" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.010017"/></geometry></visual>
    <collision><origin xyz="3e-06 -1e-05 0.02146" rpy="0.000128 5.6e-05 0.0"/><geometry><cylinder radius="0.010017" length="0.042884"/></geometry></collision>
    <collision><origin xyz="2e-06 -8e-06 1.8e-05" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.010017"/></geometry></collision>
    <collision><origin xyz="4e-06 -1.3e-05 0.042902" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.010017"/></geometry></collision>
  </link>
  <link name="mfproximal">
    <visual><origin xyz="3e-06 -1e-05 0.02146" rpy="0.000128 5.6e-05 0.0"/><geometry><cylinder radius="0.010017" length="0.042884"/></geometry></visual>
    <visual><origin xyz="2e-06 -8e-06 1.8e-05" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.010017"/></geometry></visual>
    <visual><origin xyz="4e-06 -1.3e-05 0.042902" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.010017"/></geometry></visual>
    <collision><origin xyz="3e-06 -1e-05 0.02146" rpy="0.000128 5.6e-05 0.0"/><geometry><cylinder radius="0.010017" length="0.042884"/></geometry></collision>
    <collision><origin xyz="2e-06 -8e-06 1.8e-05" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.010017"/></geometry></collision>
    <collision><origin xyz="4e-06 -1.3e-05 0.042902" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.010017"/></geometry></collision>
  </link>
  <link name="rfproximal">
    <visual><origin xyz="3e-06 -1e-05 0.02146" rpy="0.000128 5.6e-05 0.0"/><geometry><cylinder radius="0.010017" length="0.042884"/></geometry></visual>
    <visual><origin xyz="2e-06 -8e-06 1.8e-05" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.010017"/></geometry></visual>
    <visual><origin xyz="4e-06 -1.3e-05 0.042902" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.010017"/></geometry></visual>
    <collision><origin xyz="3e-06 -1e-05 0.02146" rpy="0.000128 5.6e-05 0.0"/><geometry><cylinder radius="0.010017" length="0.042884"/></geometry></collision>
    <collision><origin xyz="2e-06 -8e-06 1.8e-05" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.010017"/></geometry></collision>
    <collision><origin xyz="4e-06 -1.3e-05 0.042902" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.010017"/></geometry></collision>
  </link>
  <link name="lfknuckle">
    <visual><origin xyz="0.0 1e-06 -1e-06" rpy="0.0 1.570796 0.0"/><geometry><cylinder radius="0.008002" length="0.012"/></geometry></visual>
    <collision><origin xyz="0.0 1e-06 -1e-06" rpy="0.0 1.570796 0.0"/><geometry><cylinder radius="0.008002" length="0.012"/></geometry></collision>
  </link>
  <link name="thproximal">
    <visual><origin xyz="0.000116 0.000328 0.01013" rpy="-0.033418 0.010941 -0.000183"/><geometry><cylinder radius="0.013242" length="0.019528"/></geometry></visual>
    <visual><origin xyz="9e-06 2e-06 0.000372" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.013242"/></geometry></visual>
    <visual><origin xyz="0.000223 0.000654 0.019888" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.013242"/></geometry></visual>
    <collision><origin xyz="0.000116 0.000328 0.01013" rpy="-0.033418 0.010941 -0.000183"/><geometry><cylinder radius="0.013242" length="0.019528"/></geometry></collision>
    <collision><origin xyz="9e-06 2e-06 0.000372" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.013242"/></geometry></collision>
    <collision><origin xyz="0.000223 0.000654 0.019888" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.013242"/></geometry></collision>
  </link>
  <link name="ffmiddle">
    <visual><origin xyz="0.0 -0.00053 0.011928" rpy="0.03803 7e-06 -5e-06"/><geometry><box size="0.018 0.016193 0.039901"/></geometry></visual>
    <collision><origin xyz="0.0 -0.00053 0.011928" rpy="0.03803 7e-06 -5e-06"/><geometry><box size="0.018 0.016193 0.039901"/></geometry></collision>
  </link>
  <link name="mfmiddle">
    <visual><origin xyz="0.0 -0.00053 0.011928" rpy="0.03803 7e-06 -5e-06"/><geometry><box size="0.018 0.016193 0.039901"/></geometry></visual>
    <collision><origin xyz="0.0 -0.00053 0.011928" rpy="0.03803 7e-06 -5e-06"/><geometry><box size="0.018 0.016193 0.039901"/></geometry></collision>
  </link>
  <link name="rfmiddle">
    <visual><origin xyz="0.0 -0.00053 0.011928" rpy="0.03803 7e-06 -5e-06"/><geometry><box size="0.018 0.016193 0.039901"/></geometry></visual>
    <collision><origin xyz="0.0 -0.00053 0.011928" rpy="0.03803 7e-06 -5e-06"/><geometry><box size="0.018 0.016193 0.039901"/></geometry></collision>
  </link>
  <link name="lfproximal">
    <visual><origin xyz="3e-06 -1e-05 0.02146" rpy="0.000128 5.6e-05 0.0"/><geometry><cylinder radius="0.010017" length="0.042884"/></geometry></visual>
    <visual><origin xyz="2e-06 -8e-06 1.8e-05" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.010017"/></geometry></visual>
    <visual><origin xyz="4e-06 -1.3e-05 0.042902" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.010017"/></geometry></visual>
    <collision><origin xyz="3e-06 -1e-05 0.02146" rpy="0.000128 5.6e-05 0.0"/><geometry><cylinder radius="0.010017" length="0.042884"/></geometry></collision>
    <collision><origin xyz="2e-06 -8e-06 1.8e-05" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.010017"/></geometry></collision>
    <collision><origin xyz="4e-06 -1.3e-05 0.042902" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.010017"/></geometry></collision>
  </link>
  <link name="thhub">
    <visual><origin xyz="0.0 0.0 0.0" rpy="0.000685 -0.002283 -1e-06"/><geometry><cylinder radius="0.01" length="0.0"/></geometry></visual>
    <visual><origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.01"/></geometry></visual>
    <visual><origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.01"/></geometry></visual>
    <collision><origin xyz="0.0 0.0 0.0" rpy="0.000685 -0.002283 -1e-06"/><geometry><cylinder radius="0.01" length="0.0"/></geometry></collision>
    <collision><origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.01"/></geometry></collision>
    <collision><origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.01"/></geometry></collision>
  </link>
  <link name="ffdistal">
    <visual><origin xyz="0.000119 -0.000146 0.018886" rpy="-0.00221 0.015778 5.7e-05"/><geometry><box size="0.017137 0.014344 0.026079"/></geometry></visual>
    <collision><origin xyz="0.000119 -0.000146 0.018886" rpy="-0.00221 0.015778 5.7e-05"/><geometry><box size="0.017137 0.014344 0.026079"/></geometry></collision>
  </link>
  <link name="mfdistal">
    <visual><origin xyz="-2.9e-05 -0.000171 0.01869" rpy="0.0 0.0 0.0"/><geometry><box size="0.017136 0.014334 0.026626"/></geometry></visual>
    <collision><origin xyz="-2.9e-05 -0.000171 0.01869" rpy="0.0 0.0 0.0"/><geometry><box size="0.017136 0.014334 0.026626"/></geometry></collision>
  </link>
  <link name="rfdistal">
    <visual><origin xyz="-2.9e-05 -0.000171 0.01869" rpy="0.0 0.0 0.0"/><geometry><box size="0.017136 0.014334 0.026626"/></geometry></visual>
    <collision><origin xyz="-2.9e-05 -0.000171 0.01869" rpy="0.0 0.0 0.0"/><geometry><box size="0.017136 0.014334 0.026626"/></geometry></collision>
  </link>
  <link name="lfmiddle">
    <visual><origin xyz="0.0 -0.00053 0.011928" rpy="0.03803 7e-06 -5e-06"/><geometry><box size="0.018 0.016193 0.039901"/></geometry></visual>
    <collision><origin xyz="0.0 -0.00053 0.011928" rpy="0.03803 7e-06 -5e-06"/><geometry><box size="0.018 0.016193 0.039901"/></geometry></collision>
  </link>
  <link name="thmiddle">
    <visual><origin xyz="9.3e-05 -4.4e-05 0.025109" rpy="7e-06 0.004264 0.000468"/><geometry><box size="0.018735 0.022658 0.032297"/></geometry></visual>
    <collision><origin xyz="9.3e-05 -4.4e-05 0.025109" rpy="7e-06 0.004264 0.000468"/><geometry><box size="0.018735 0.022658 0.032297"/></geometry></collision>
  </link>
  <link name="fftip"/>
  <link name="mftip"/>
  <link name="rftip"/>
  <link name="lfdistal">
    <visual><origin xyz="-2.9e-05 -0.000171 0.01869" rpy="0.0 0.0 0.0"/><geometry><box size="0.017136 0.014334 0.026626"/></geometry></visual>
    <collision><origin xyz="-2.9e-05 -0.000171 0.01869" rpy="0.0 0.0 0.0"/><geometry><box size="0.017136 0.014334 0.026626"/></geometry></collision>
  </link>
  <link name="thdistal">
    <visual><origin xyz="-0.000254 0.001218 0.020901" rpy="-0.092158 -0.024761 0.001142"/><geometry><cylinder radius="0.010964" length="0.029161"/></geometry></visual>
    <collision><origin xyz="-0.000254 0.001218 0.020901" rpy="-0.092158 -0.024761 0.001142"/><geometry><cylinder radius="0.010964" length="0.029161"/></geometry></collision>
  </link>
  <link name="lftip"/>
  <link name="thtip"/>
  <joint name="world_joint" type="fixed">
    <parent link="world"/>
    <child link="forearm"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 1.57079"/>
  </joint>
  <joint name="WRJ2" type="revolute">
    <parent link="forearm"/>
    <child link="wrist"/>
    <origin xyz="0.0 -0.01 0.21301" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.523598775598" upper="0.174532925199" effort="10" velocity="3.14"/>
  </joint>
  <joint name="WRJ1" type="revolute">
    <parent link="wrist"/>
    <child link="palm"/>
    <origin xyz="0.0 0.0 0.034" rpy="0.0 0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-0.698131700798" upper="0.488692190558" effort="10" velocity="3.14"/>
  </joint>
  <joint name="ee_fixed_joint" type="fixed">
    <parent link="palm"/>
    <child link="ee_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 -1.57079"/>
  </joint>
  <joint name="palm_to_imu" type="fixed">
    <parent link="palm"/>
    <child link="imu"/>
    <origin xyz="0.01785 0.00765 0.049125" rpy="-1.5707963 3.141592 0.0"/>
  </joint>
  <joint name="FFJ4" type="revolute">
    <parent link="palm"/>
    <child link="ffknuckle"/>
    <origin xyz="0.033 0.0 0.095" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-0.349065850399" upper="0.349065850399" effort="10" velocity="3.14"/>
  </joint>
  <joint name="MFJ4" type="revolute">
    <parent link="palm"/>
    <child link="mfknuckle"/>
    <origin xyz="0.011 0.0 0.099" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-0.349065850399" upper="0.349065850399" effort="10" velocity="3.14"/>
  </joint>
  <joint name="RFJ4" type="revolute">
    <parent link="palm"/>
    <child link="rfknuckle"/>
    <origin xyz="-0.011 0.0 0.095" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.349065850399" upper="0.349065850399" effort="10" velocity="3.14"/>
  </joint>
  <joint name="LFJ5" type="revolute">
    <parent link="palm"/>
    <child link="lfmetacarpal"/>
    <origin xyz="-0.033 0.0 0.02071" rpy="0.0 -0.9599 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="0.0" upper="0.785398163397" effort="10" velocity="3.14"/>
  </joint>
  <joint name="THJ5" type="revolute">
    <parent link="palm"/>
    <child link="thbase"/>
    <origin xyz="0.034 -0.00858 0.029" rpy="-0.785398163397 0.0 -1.57079632679"/>
    <axis xyz="0.0 0.0 -1.0"/>
    <limit lower="-1.0471975512" upper="1.0471975512" effort="10" velocity="3.14"/>
  </joint>
  <joint name="FFJ3" type="revolute">
    <parent link="ffknuckle"/>
    <child link="ffproximal"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-0.261799387799" upper="1.57079632679" effort="10" velocity="3.14"/>
  </joint>
  <joint name="MFJ3" type="revolute">
    <parent link="mfknuckle"/>
    <child link="mfproximal"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-0.261799387799" upper="1.57079632679" effort="10" velocity="3.14"/>
  </joint>
  <joint name="RFJ3" type="revolute">
    <parent link="rfknuckle"/>
    <child link="rfproximal"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-0.261799387799" upper="1.57079632679" effort="10" velocity="3.14"/>
  </joint>
  <joint name="LFJ4" type="revolute">
    <parent link="lfmetacarpal"/>
    <child link="lfknuckle"/>
    <origin xyz="0.05397275 0.0 0.03779463" rpy="0.0 0.9599 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.349065850399" upper="0.349065850399" effort="10" velocity="3.14"/>
  </joint>
  <joint name="THJ4" type="revolute">
    <parent link="thbase"/>
    <child link="thproximal"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="0.0" upper="1.2217304764" effort="10" velocity="3.14"/>
  </joint>
  <joint name="FFJ2" type="revolute">
    <parent link="ffproximal"/>
    <child link="ffmiddle"/>
    <origin xyz="0.0 0.0 0.045" rpy="0.0 0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="0.0" upper="1.57079632679" effort="10" velocity="3.14"/>
  </joint>
  <joint name="MFJ2" type="revolute">
    <parent link="mfproximal"/>
    <child link="mfmiddle"/>
    <origin xyz="0.0 0.0 0.045" rpy="0.0 0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="0.0" upper="1.57079632679" effort="10" velocity="3.14"/>
  </joint>
  <joint name="RFJ2" type="revolute">
    <parent link="rfproximal"/>
    <child link="rfmiddle"/>
    <origin xyz="0.0 0.0 0.045" rpy="0.0 0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="0.0" upper="1.57079632679" effort="10" velocity="3.14"/>
  </joint>
  <joint name="LFJ3" type="revolute">
    <parent link="lfknuckle"/>
    <child link="lfproximal"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-0.261799387799" upper="1.57079632679" effort="10" velocity="3.14"/>
  </joint>
  <joint name="THJ3" type="revolute">
    <parent link="thproximal"/>
    <child link="thhub"/>
    <origin xyz="0.0 0.0 0.038" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.209439510239" upper="0.209439510239" effort="10" velocity="3.14"/>
  </joint>
  <joint name="FFJ1" type="revolute">
    <parent link="ffmiddle"/>
    <child link="ffdistal"/>
    <origin xyz="0.0 0.0 0.025" rpy="0.0 0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="0.0" upper="1.57079632679" effort="10" velocity="3.14"/>
  </joint>
  <joint name="MFJ1" type="revolute">
    <parent link="mfmiddle"/>
    <child link="mfdistal"/>
    <origin xyz="0.0 0.0 0.025" rpy="0.0 0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="0.0" upper="1.57079632679" effort="10" velocity="3.14"/>
  </joint>
  <joint name="RFJ1" type="revolute">
    <parent link="rfmiddle"/>
    <child link="rfdistal"/>
    <origin xyz="0.0 0.0 0.025" rpy="0.0 0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="0.0" upper="1.57079632679" effort="10" velocity="3.14"/>
  </joint>
  <joint name="LFJ2" type="revolute">
    <parent link="lfproximal"/>
    <child link="lfmiddle"/>
    <origin xyz="0.0 0.0 0.045" rpy="0.0 0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="0.0" upper="1.57079632679" effort="10" velocity="3.14"/>
  </joint>
  <joint name="THJ2" type="revolute">
    <parent link="thhub"/>
    <child link="thmiddle"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-0.698131700798" upper="0.698131700798" effort="10" velocity="3.14"/>
  </joint>
  <joint name="FFtip" type="fixed">
    <parent link="ffdistal"/>
    <child link="fftip"/>
    <origin xyz="0.0 0.0 0.026" rpy="0.0 0.0 0.0"/>
  </joint>
  <joint name="MFtip" type="fixed">
    <parent link="mfdistal"/>
    <child link="mftip"/>
    <origin xyz="0.0 0.0 0.026" rpy="0.0 0.0 0.0"/>
  </joint>
  <joint name="RFtip" type="fixed">
    <parent link="rfdistal"/>
    <child link="rftip"/>
    <origin xyz="0.0 0.0 0.026" rpy="0.0 0.0 0.0"/>
  </joint>
  <joint name="LFJ1" type="revolute">
    <parent link="lfmiddle"/>
    <child link="lfdistal"/>
    <origin xyz="0.0 0.0 0.025" rpy="0.0 0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="0.0" upper="1.57079632679" effort="10" velocity="3.14"/>
  </joint>
  <joint name="THJ1" type="revolute">
    <parent link="thmiddle"/>
    <child link="thdistal"/>
    <origin xyz="0.0 0.0 0.032" rpy="0.0 0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-0.261799387799" upper="1.57079632679" effort="10" velocity="3.14"/>
  </joint>
  <joint name="LFtip" type="fixed">
    <parent link="lfdistal"/>
    <child link="lftip"/>
    <origin xyz="0.0 0.0 0.026" rpy="0.0 0.0 0.0"/>
  </joint>
  <joint name="THtip" type="fixed">
    <parent link="thdistal"/>
    <child link="thtip"/>
    <origin xyz="0.0 0.0 0.0275" rpy="0.0 0.0 0.0"/>
  </joint>
</robot>
