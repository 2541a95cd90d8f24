<?xml version="1.0"?>
<!-- landsim airframe "quad_x": quad X, F450 class, 1.5 kg, 10x4.5 props.
     Sources: mass and inertia from JSBSim's stock F450 (aircraft/F450/Mass.xml: Ixx = Iyy = 0.019, Izz = 0.0252 kg m^2),
     mass raised from 1.4 to 1.5 kg for the camera; arm 0.225 m (450 mm motor-to-motor diagonal);
     kT = 1.0e-5 N/(rad/s)^2 and w_max = 950 rad/s (9 N per rotor, T/W 2.4; APC 10x4.5 static-thrust data);
     kQ/kT = 0.016 m (typical of 10-inch props); motor time constant 35 ms (2212-class motor with 10-inch prop);
     body drag CD S = 1.0 x 0.06 m^2 (frontal area of frame, battery and props).
     Structural frame (JSBSim): x aft, y right, z up, metres. Body FRD = (-x, y, -z).
     Rotor i: normalised command fcs/rotor{i}-cmd in [0,1] -> first-order lag (motor time constant) -> w = w_max * u;
     thrust T = s kT w^2 along body -z at the arm; reaction torque Q = spin * s kQ w^2 about body z (spin +1 = CCW seen from above);
     s = landsim/rotor{i}/thrust-scale, 1 unless a [faults] rotor fault weakens the rotor. -->
<fdm_config name="quad_x" version="2.0" release="BETA">
  <fileheader><author>landsim</author><description>quad X, F450 class, 1.5 kg, 10x4.5 props</description></fileheader>
  <metrics>
    <wingarea unit="M2">0.06</wingarea> <!-- body drag reference area -->
    <wingspan unit="M">0.450</wingspan>
    <chord unit="M">0.1</chord>
    <location name="AERORP" unit="M"><x>0</x><y>0</y><z>0</z></location>
    <location name="EYEPOINT" unit="M"><x>0</x><y>0</y><z>0</z></location>
    <location name="VRP" unit="M"><x>0</x><y>0</y><z>0</z></location>
  </metrics>
  <mass_balance>
    <ixx unit="KG*M2">0.019</ixx>
    <iyy unit="KG*M2">0.019</iyy>
    <izz unit="KG*M2">0.0252</izz>
    <emptywt unit="KG">1.5</emptywt>
    <location name="CG" unit="M"><x>0</x><y>0</y><z>0</z></location>
  </mass_balance>
  <ground_reactions>
    <!-- Landing-gear feet: spring and damper contacts; touchdown-speed limit 3.0 m/s (property landsim/crash-speed-mps) -->
    <contact type="STRUCTURE" name="foot0">
      <location unit="M"><x>-0.12</x><y>0.12</y><z>-0.12</z></location>
      <static_friction>0.8</static_friction><dynamic_friction>0.5</dynamic_friction>
      <spring_coeff unit="N/M">3000</spring_coeff>
      <damping_coeff unit="N/M/SEC">120</damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="foot1">
      <location unit="M"><x>-0.12</x><y>-0.12</y><z>-0.12</z></location>
      <static_friction>0.8</static_friction><dynamic_friction>0.5</dynamic_friction>
      <spring_coeff unit="N/M">3000</spring_coeff>
      <damping_coeff unit="N/M/SEC">120</damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="foot2">
      <location unit="M"><x>0.12</x><y>0.12</y><z>-0.12</z></location>
      <static_friction>0.8</static_friction><dynamic_friction>0.5</dynamic_friction>
      <spring_coeff unit="N/M">3000</spring_coeff>
      <damping_coeff unit="N/M/SEC">120</damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="foot3">
      <location unit="M"><x>0.12</x><y>-0.12</y><z>-0.12</z></location>
      <static_friction>0.8</static_friction><dynamic_friction>0.5</dynamic_friction>
      <spring_coeff unit="N/M">3000</spring_coeff>
      <damping_coeff unit="N/M/SEC">120</damping_coeff>
    </contact>
  </ground_reactions>
  <system name="rotors">
    <property value="1e-05">landsim/kT-N_per_rad2s2</property>
    <property value="1.6e-07">landsim/kQ-Nm_per_rad2s2</property>
    <property value="950.0">landsim/omega-max-rad_sec</property>
    <property value="0.035">landsim/motor-tau-s</property>
    <property value="3.0">landsim/crash-speed-mps</property>
    <property value="1.0">landsim/body-cd</property>
    <property value="0.225">landsim/arm-m</property>
    <property value="4">landsim/rotor-count</property>
    <property value="0.159099">landsim/rotor0/x-m</property>
    <property value="0.159099">landsim/rotor0/y-m</property>
    <property value="1">landsim/rotor0/spin</property>
    <property value="1.0">landsim/rotor0/thrust-scale</property>
    <property value="-0.159099">landsim/rotor1/x-m</property>
    <property value="-0.159099">landsim/rotor1/y-m</property>
    <property value="1">landsim/rotor1/spin</property>
    <property value="1.0">landsim/rotor1/thrust-scale</property>
    <property value="0.159099">landsim/rotor2/x-m</property>
    <property value="-0.159099">landsim/rotor2/y-m</property>
    <property value="-1">landsim/rotor2/spin</property>
    <property value="1.0">landsim/rotor2/thrust-scale</property>
    <property value="-0.159099">landsim/rotor3/x-m</property>
    <property value="0.159099">landsim/rotor3/y-m</property>
    <property value="-1">landsim/rotor3/spin</property>
    <property value="1.0">landsim/rotor3/thrust-scale</property>
    <channel name="rotor0">
      <lag_filter name="rotor0-omega-norm">
        <input>fcs/rotor0-cmd</input>
        <c1>28.571429</c1>
        <clipto><min>0</min><max>1</max></clipto>
        <output>landsim/rotor0/omega-norm</output>
      </lag_filter>
      <fcs_function name="rotor0-thrust">
        <function><product><value>2.02890123</value><property>landsim/rotor0/omega-norm</property><property>landsim/rotor0/omega-norm</property><property>landsim/rotor0/thrust-scale</property></product></function>
        <output>landsim/rotor0/thrust-lbs</output>
      </fcs_function>
      <fcs_function name="rotor0-torque">
        <function><product><value>0.10650395</value><property>landsim/rotor0/omega-norm</property><property>landsim/rotor0/omega-norm</property><property>landsim/rotor0/thrust-scale</property></product></function>
        <output>landsim/rotor0/torque-lbsft</output>
      </fcs_function>
    </channel>
    <channel name="rotor1">
      <lag_filter name="rotor1-omega-norm">
        <input>fcs/rotor1-cmd</input>
        <c1>28.571429</c1>
        <clipto><min>0</min><max>1</max></clipto>
        <output>landsim/rotor1/omega-norm</output>
      </lag_filter>
      <fcs_function name="rotor1-thrust">
        <function><product><value>2.02890123</value><property>landsim/rotor1/omega-norm</property><property>landsim/rotor1/omega-norm</property><property>landsim/rotor1/thrust-scale</property></product></function>
        <output>landsim/rotor1/thrust-lbs</output>
      </fcs_function>
      <fcs_function name="rotor1-torque">
        <function><product><value>0.10650395</value><property>landsim/rotor1/omega-norm</property><property>landsim/rotor1/omega-norm</property><property>landsim/rotor1/thrust-scale</property></product></function>
        <output>landsim/rotor1/torque-lbsft</output>
      </fcs_function>
    </channel>
    <channel name="rotor2">
      <lag_filter name="rotor2-omega-norm">
        <input>fcs/rotor2-cmd</input>
        <c1>28.571429</c1>
        <clipto><min>0</min><max>1</max></clipto>
        <output>landsim/rotor2/omega-norm</output>
      </lag_filter>
      <fcs_function name="rotor2-thrust">
        <function><product><value>2.02890123</value><property>landsim/rotor2/omega-norm</property><property>landsim/rotor2/omega-norm</property><property>landsim/rotor2/thrust-scale</property></product></function>
        <output>landsim/rotor2/thrust-lbs</output>
      </fcs_function>
      <fcs_function name="rotor2-torque">
        <function><product><value>-0.10650395</value><property>landsim/rotor2/omega-norm</property><property>landsim/rotor2/omega-norm</property><property>landsim/rotor2/thrust-scale</property></product></function>
        <output>landsim/rotor2/torque-lbsft</output>
      </fcs_function>
    </channel>
    <channel name="rotor3">
      <lag_filter name="rotor3-omega-norm">
        <input>fcs/rotor3-cmd</input>
        <c1>28.571429</c1>
        <clipto><min>0</min><max>1</max></clipto>
        <output>landsim/rotor3/omega-norm</output>
      </lag_filter>
      <fcs_function name="rotor3-thrust">
        <function><product><value>2.02890123</value><property>landsim/rotor3/omega-norm</property><property>landsim/rotor3/omega-norm</property><property>landsim/rotor3/thrust-scale</property></product></function>
        <output>landsim/rotor3/thrust-lbs</output>
      </fcs_function>
      <fcs_function name="rotor3-torque">
        <function><product><value>-0.10650395</value><property>landsim/rotor3/omega-norm</property><property>landsim/rotor3/omega-norm</property><property>landsim/rotor3/thrust-scale</property></product></function>
        <output>landsim/rotor3/torque-lbsft</output>
      </fcs_function>
    </channel>
  </system>
  <external_reactions>
    <force name="rotor0-thrust" frame="BODY">
      <function><property>landsim/rotor0/thrust-lbs</property></function>
      <location unit="M"><x>-0.159099</x><y>0.159099</y><z>0.03</z></location>
      <direction><x>0</x><y>0</y><z>-1</z></direction>
    </force>
    <moment name="rotor0-torque" frame="BODY">
      <function><property>landsim/rotor0/torque-lbsft</property></function>
      <direction><x>0</x><y>0</y><z>1</z></direction>
    </moment>
    <force name="rotor1-thrust" frame="BODY">
      <function><property>landsim/rotor1/thrust-lbs</property></function>
      <location unit="M"><x>0.159099</x><y>-0.159099</y><z>0.03</z></location>
      <direction><x>0</x><y>0</y><z>-1</z></direction>
    </force>
    <moment name="rotor1-torque" frame="BODY">
      <function><property>landsim/rotor1/torque-lbsft</property></function>
      <direction><x>0</x><y>0</y><z>1</z></direction>
    </moment>
    <force name="rotor2-thrust" frame="BODY">
      <function><property>landsim/rotor2/thrust-lbs</property></function>
      <location unit="M"><x>-0.159099</x><y>-0.159099</y><z>0.03</z></location>
      <direction><x>0</x><y>0</y><z>-1</z></direction>
    </force>
    <moment name="rotor2-torque" frame="BODY">
      <function><property>landsim/rotor2/torque-lbsft</property></function>
      <direction><x>0</x><y>0</y><z>1</z></direction>
    </moment>
    <force name="rotor3-thrust" frame="BODY">
      <function><property>landsim/rotor3/thrust-lbs</property></function>
      <location unit="M"><x>0.159099</x><y>0.159099</y><z>0.03</z></location>
      <direction><x>0</x><y>0</y><z>-1</z></direction>
    </force>
    <moment name="rotor3-torque" frame="BODY">
      <function><property>landsim/rotor3/torque-lbsft</property></function>
      <direction><x>0</x><y>0</y><z>1</z></direction>
    </moment>
  </external_reactions>
  <aerodynamics>
    <!-- Isotropic body drag D = qbar S CD along the relative wind (wind and turbulence enter here). -->
    <axis name="DRAG">
      <function name="aero/force/body-drag">
        <product><property>aero/qbar-psf</property><property>metrics/Sw-sqft</property><value>1.0</value></product>
      </function>
    </axis>
  </aerodynamics>
</fdm_config>
