<?xml version="1.0"?>
<!-- landsim airframe "hexa_x": hexa X, F550 class, 2.4 kg, 10x4.5 props.
     Sources: DJI F550 frame (550 mm diagonal, arm 0.275 m), take-off mass 2.4 kg;
     inertia from a point-mass model: six 70 g motor+ESC+prop at 0.275 m (Izz 0.032) plus a 1.98 kg core as a
     0.20 x 0.20 x 0.10 m box (Ixx = Iyy = 0.0083, Izz = 0.0132), motors adding Izz/2 about x and y: Ixx = Iyy = 0.024, Izz = 0.045;
     rotors as the quad's (kT = 1.0e-5, w_max = 950 rad/s, 9 N each, T/W 2.3; kQ/kT = 0.016 m; tau 35 ms);
     body drag CD S = 1.0 x 0.09 m^2.
     Structural frame (JSBSim): x aft, y right, z up, metres. Body FRD = (-x, y, -z).
     Rotor i: normalised command fcs/rotor{i}-cmd in [0,1] -> first-order lag (motor time constant) -> w = w_max * u;
     thrust T = s kT w^2 along body -z at the arm; reaction torque Q = spin * s kQ w^2 about body z (spin +1 = CCW seen from above);
     s = landsim/rotor{i}/thrust-scale, 1 unless a [faults] rotor fault weakens the rotor. -->
<fdm_config name="hexa_x" version="2.0" release="BETA">
  <fileheader><author>landsim</author><description>hexa X, F550 class, 2.4 kg, 10x4.5 props</description></fileheader>
  <metrics>
    <wingarea unit="M2">0.09</wingarea> <!-- body drag reference area -->
    <wingspan unit="M">0.550</wingspan>
    <chord unit="M">0.1</chord>
    <location name="AERORP" unit="M"><x>0</x><y>0</y><z>0</z></location>
    <location name="EYEPOINT" unit="M"><x>0</x><y>0</y><z>0</z></location>
    <location name="VRP" unit="M"><x>0</x><y>0</y><z>0</z></location>
  </metrics>
  <mass_balance>
    <ixx unit="KG*M2">0.024</ixx>
    <iyy unit="KG*M2">0.024</iyy>
    <izz unit="KG*M2">0.045</izz>
    <emptywt unit="KG">2.4</emptywt>
    <location name="CG" unit="M"><x>0</x><y>0</y><z>0</z></location>
  </mass_balance>
  <ground_reactions>
    <!-- Landing-gear feet: spring and damper contacts; touchdown-speed limit 3.0 m/s (property landsim/crash-speed-mps) -->
    <contact type="STRUCTURE" name="foot0">
      <location unit="M"><x>-0.14</x><y>0.14</y><z>-0.15</z></location>
      <static_friction>0.8</static_friction><dynamic_friction>0.5</dynamic_friction>
      <spring_coeff unit="N/M">4500</spring_coeff>
      <damping_coeff unit="N/M/SEC">180</damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="foot1">
      <location unit="M"><x>-0.14</x><y>-0.14</y><z>-0.15</z></location>
      <static_friction>0.8</static_friction><dynamic_friction>0.5</dynamic_friction>
      <spring_coeff unit="N/M">4500</spring_coeff>
      <damping_coeff unit="N/M/SEC">180</damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="foot2">
      <location unit="M"><x>0.14</x><y>0.14</y><z>-0.15</z></location>
      <static_friction>0.8</static_friction><dynamic_friction>0.5</dynamic_friction>
      <spring_coeff unit="N/M">4500</spring_coeff>
      <damping_coeff unit="N/M/SEC">180</damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="foot3">
      <location unit="M"><x>0.14</x><y>-0.14</y><z>-0.15</z></location>
      <static_friction>0.8</static_friction><dynamic_friction>0.5</dynamic_friction>
      <spring_coeff unit="N/M">4500</spring_coeff>
      <damping_coeff unit="N/M/SEC">180</damping_coeff>
    </contact>
  </ground_reactions>
  <system name="rotors">
    <property value="1e-05">landsim/kT-N_per_rad2s2</property>
    <property value="1.6e-07">landsim/kQ-Nm_per_rad2s2</property>
    <property value="950.0">landsim/omega-max-rad_sec</property>
    <property value="0.035">landsim/motor-tau-s</property>
    <property value="3.0">landsim/crash-speed-mps</property>
    <property value="1.0">landsim/body-cd</property>
    <property value="0.275">landsim/arm-m</property>
    <property value="6">landsim/rotor-count</property>
    <property value="0.238157">landsim/rotor0/x-m</property>
    <property value="0.137500">landsim/rotor0/y-m</property>
    <property value="-1">landsim/rotor0/spin</property>
    <property value="1.0">landsim/rotor0/thrust-scale</property>
    <property value="0.000000">landsim/rotor1/x-m</property>
    <property value="0.275000">landsim/rotor1/y-m</property>
    <property value="1">landsim/rotor1/spin</property>
    <property value="1.0">landsim/rotor1/thrust-scale</property>
    <property value="-0.238157">landsim/rotor2/x-m</property>
    <property value="0.137500">landsim/rotor2/y-m</property>
    <property value="-1">landsim/rotor2/spin</property>
    <property value="1.0">landsim/rotor2/thrust-scale</property>
    <property value="-0.238157">landsim/rotor3/x-m</property>
    <property value="-0.137500">landsim/rotor3/y-m</property>
    <property value="1">landsim/rotor3/spin</property>
    <property value="1.0">landsim/rotor3/thrust-scale</property>
    <property value="-0.000000">landsim/rotor4/x-m</property>
    <property value="-0.275000">landsim/rotor4/y-m</property>
    <property value="-1">landsim/rotor4/spin</property>
    <property value="1.0">landsim/rotor4/thrust-scale</property>
    <property value="0.238157">landsim/rotor5/x-m</property>
    <property value="-0.137500">landsim/rotor5/y-m</property>
    <property value="1">landsim/rotor5/spin</property>
    <property value="1.0">landsim/rotor5/thrust-scale</property>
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
        <function><product><value>-0.10650395</value><property>landsim/rotor0/omega-norm</property><property>landsim/rotor0/omega-norm</property><property>landsim/rotor0/thrust-scale</property></product></function>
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
        <function><product><value>0.10650395</value><property>landsim/rotor3/omega-norm</property><property>landsim/rotor3/omega-norm</property><property>landsim/rotor3/thrust-scale</property></product></function>
        <output>landsim/rotor3/torque-lbsft</output>
      </fcs_function>
    </channel>
    <channel name="rotor4">
      <lag_filter name="rotor4-omega-norm">
        <input>fcs/rotor4-cmd</input>
        <c1>28.571429</c1>
        <clipto><min>0</min><max>1</max></clipto>
        <output>landsim/rotor4/omega-norm</output>
      </lag_filter>
      <fcs_function name="rotor4-thrust">
        <function><product><value>2.02890123</value><property>landsim/rotor4/omega-norm</property><property>landsim/rotor4/omega-norm</property><property>landsim/rotor4/thrust-scale</property></product></function>
        <output>landsim/rotor4/thrust-lbs</output>
      </fcs_function>
      <fcs_function name="rotor4-torque">
        <function><product><value>-0.10650395</value><property>landsim/rotor4/omega-norm</property><property>landsim/rotor4/omega-norm</property><property>landsim/rotor4/thrust-scale</property></product></function>
        <output>landsim/rotor4/torque-lbsft</output>
      </fcs_function>
    </channel>
    <channel name="rotor5">
      <lag_filter name="rotor5-omega-norm">
        <input>fcs/rotor5-cmd</input>
        <c1>28.571429</c1>
        <clipto><min>0</min><max>1</max></clipto>
        <output>landsim/rotor5/omega-norm</output>
      </lag_filter>
      <fcs_function name="rotor5-thrust">
        <function><product><value>2.02890123</value><property>landsim/rotor5/omega-norm</property><property>landsim/rotor5/omega-norm</property><property>landsim/rotor5/thrust-scale</property></product></function>
        <output>landsim/rotor5/thrust-lbs</output>
      </fcs_function>
      <fcs_function name="rotor5-torque">
        <function><product><value>0.10650395</value><property>landsim/rotor5/omega-norm</property><property>landsim/rotor5/omega-norm</property><property>landsim/rotor5/thrust-scale</property></product></function>
        <output>landsim/rotor5/torque-lbsft</output>
      </fcs_function>
    </channel>
  </system>
  <external_reactions>
    <force name="rotor0-thrust" frame="BODY">
      <function><property>landsim/rotor0/thrust-lbs</property></function>
      <location unit="M"><x>-0.238157</x><y>0.137500</y><z>0.04</z></location>
      <direction><x>0</x><y>0</y><z>-1</z></direction>
    </force>
    <moment name="rotor0-torque" frame="BODY">
      <function><property>landsim/rotor0/torque-lbsft</property></function>
      <direction><x>0</x><y>0</y><z>1</z></direction>
    </moment>
    <force name="rotor1-thrust" frame="BODY">
      <function><property>landsim/rotor1/thrust-lbs</property></function>
      <location unit="M"><x>-0.000000</x><y>0.275000</y><z>0.04</z></location>
      <direction><x>0</x><y>0</y><z>-1</z></direction>
    </force>
    <moment name="rotor1-torque" frame="BODY">
      <function><property>landsim/rotor1/torque-lbsft</property></function>
      <direction><x>0</x><y>0</y><z>1</z></direction>
    </moment>
    <force name="rotor2-thrust" frame="BODY">
      <function><property>landsim/rotor2/thrust-lbs</property></function>
      <location unit="M"><x>0.238157</x><y>0.137500</y><z>0.04</z></location>
      <direction><x>0</x><y>0</y><z>-1</z></direction>
    </force>
    <moment name="rotor2-torque" frame="BODY">
      <function><property>landsim/rotor2/torque-lbsft</property></function>
      <direction><x>0</x><y>0</y><z>1</z></direction>
    </moment>
    <force name="rotor3-thrust" frame="BODY">
      <function><property>landsim/rotor3/thrust-lbs</property></function>
      <location unit="M"><x>0.238157</x><y>-0.137500</y><z>0.04</z></location>
      <direction><x>0</x><y>0</y><z>-1</z></direction>
    </force>
    <moment name="rotor3-torque" frame="BODY">
      <function><property>landsim/rotor3/torque-lbsft</property></function>
      <direction><x>0</x><y>0</y><z>1</z></direction>
    </moment>
    <force name="rotor4-thrust" frame="BODY">
      <function><property>landsim/rotor4/thrust-lbs</property></function>
      <location unit="M"><x>0.000000</x><y>-0.275000</y><z>0.04</z></location>
      <direction><x>0</x><y>0</y><z>-1</z></direction>
    </force>
    <moment name="rotor4-torque" frame="BODY">
      <function><property>landsim/rotor4/torque-lbsft</property></function>
      <direction><x>0</x><y>0</y><z>1</z></direction>
    </moment>
    <force name="rotor5-thrust" frame="BODY">
      <function><property>landsim/rotor5/thrust-lbs</property></function>
      <location unit="M"><x>-0.238157</x><y>-0.137500</y><z>0.04</z></location>
      <direction><x>0</x><y>0</y><z>-1</z></direction>
    </force>
    <moment name="rotor5-torque" frame="BODY">
      <function><property>landsim/rotor5/torque-lbsft</property></function>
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
