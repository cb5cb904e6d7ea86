<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Manipulator" guid="0526f84e-fa18-11f1-a275-02fc00000001" generationTool="PythonFMU 0.7.0" generationDateAndTime="2026-12-17T12:47:29+00:00" variableNamingConvention="structured" description="2-DOF manipulator with time-varying state delay (Li, Chen, Fu, Sun), RK4 with delay history; adcosim" license="MIT">
	<CoSimulation needsExecutionTool="false" canHandleVariableCommunicationStepSize="false" canInterpolateInputs="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUstate="true" canSerializeFMUstate="true" modelIdentifier="Manipulator" canNotUseMemoryManagementFunctions="true"/>
	<UnitDefinitions>
		<Unit name="N.m">
			<BaseUnit kg="1" m="2" s="-2"/>
		</Unit>
		<Unit name="kg">
			<BaseUnit kg="1"/>
		</Unit>
		<Unit name="m">
			<BaseUnit m="1"/>
		</Unit>
		<Unit name="m/s2">
			<BaseUnit m="1" s="-2"/>
		</Unit>
		<Unit name="rad">
			<BaseUnit rad="1"/>
		</Unit>
		<Unit name="rad/s">
			<BaseUnit s="-1" rad="1"/>
		</Unit>
		<Unit name="s">
			<BaseUnit s="1"/>
		</Unit>
	</UnitDefinitions>
	<LogCategories>
		<Category name="logStatusWarning" description="Log messages with fmi2Warning status."/>
		<Category name="logStatusDiscard" description="Log messages with fmi2Discard status."/>
		<Category name="logStatusError" description="Log messages with fmi2Error status."/>
		<Category name="logStatusFatal" description="Log messages with fmi2Fatal status."/>
		<Category name="logAll" description="Log all messages."/>
	</LogCategories>
	<DefaultExperiment startTime="0.0" stopTime="20.0" stepSize="0.001"/>
	<ModelVariables>
		<ScalarVariable name="u1" valueReference="0" description="joint 1 torque after the dead-zone" causality="input" variability="continuous">
			<Real start="0.0" unit="N.m"/>
		</ScalarVariable>
		<ScalarVariable name="u2" valueReference="1" description="joint 2 torque after the dead-zone" causality="input" variability="continuous">
			<Real start="0.0" unit="N.m"/>
		</ScalarVariable>
		<ScalarVariable name="q1_del" valueReference="2" description="delayed angle q1(t - tau1(t)); read only if delay_source = external" causality="input" variability="continuous">
			<Real start="0.0" unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="q2_del" valueReference="3" description="delayed angle q2(t - tau1(t)); read only if delay_source = external" causality="input" variability="continuous">
			<Real start="0.0" unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="qd1_del" valueReference="4" description="delayed rate qd1(t - tau2(t)); read only if delay_source = external" causality="input" variability="continuous">
			<Real start="0.0" unit="rad/s"/>
		</ScalarVariable>
		<ScalarVariable name="qd2_del" valueReference="5" description="delayed rate qd2(t - tau2(t)); read only if delay_source = external" causality="input" variability="continuous">
			<Real start="0.0" unit="rad/s"/>
		</ScalarVariable>
		<ScalarVariable name="q1" valueReference="6" description="joint 1 angle" causality="output" variability="continuous">
			<Real unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="q2" valueReference="7" description="joint 2 angle" causality="output" variability="continuous">
			<Real unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="qd1" valueReference="8" description="joint 1 rate" causality="output" variability="continuous">
			<Real unit="rad/s"/>
		</ScalarVariable>
		<ScalarVariable name="qd2" valueReference="9" description="joint 2 rate" causality="output" variability="continuous">
			<Real unit="rad/s"/>
		</ScalarVariable>
		<ScalarVariable name="m1" valueReference="10" description="mass of link 1, &gt; 0" causality="parameter" variability="fixed">
			<Real start="6.0" unit="kg"/>
		</ScalarVariable>
		<ScalarVariable name="m2" valueReference="11" description="mass of link 2, &gt; 0" causality="parameter" variability="fixed">
			<Real start="3.0" unit="kg"/>
		</ScalarVariable>
		<ScalarVariable name="l1" valueReference="12" description="length of link 1, &gt; 0" causality="parameter" variability="fixed">
			<Real start="0.8" unit="m"/>
		</ScalarVariable>
		<ScalarVariable name="l2" valueReference="13" description="length of link 2, &gt; 0" causality="parameter" variability="fixed">
			<Real start="0.4" unit="m"/>
		</ScalarVariable>
		<ScalarVariable name="g" valueReference="14" description="gravitational acceleration, &gt;= 0" causality="parameter" variability="fixed">
			<Real start="9.81" unit="m/s2"/>
		</ScalarVariable>
		<ScalarVariable name="q1_0" valueReference="15" description="initial joint 1 angle; also the history before the start [gap]" causality="parameter" variability="fixed">
			<Real start="0.3" unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="q2_0" valueReference="16" description="initial joint 2 angle; also the history before the start [gap]" causality="parameter" variability="fixed">
			<Real start="0.5" unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="qd1_0" valueReference="17" description="initial joint 1 rate; also the history before the start [gap]" causality="parameter" variability="fixed">
			<Real start="0.0" unit="rad/s"/>
		</ScalarVariable>
		<ScalarVariable name="qd2_0" valueReference="18" description="initial joint 2 rate; also the history before the start [gap]" causality="parameter" variability="fixed">
			<Real start="0.0" unit="rad/s"/>
		</ScalarVariable>
		<ScalarVariable name="tau1_a" valueReference="19" description="mean of the position delay tau1(t) = tau1_a + tau1_b*sin(tau1_omega*t + tau1_phi) [gap: parametrization]" causality="parameter" variability="fixed">
			<Real start="0.22" unit="s"/>
		</ScalarVariable>
		<ScalarVariable name="tau1_b" valueReference="20" description="amplitude of the position delay tau1(t) = tau1_a + tau1_b*sin(tau1_omega*t + tau1_phi); |b| &lt;= a [gap]" causality="parameter" variability="fixed">
			<Real start="0.2" unit="s"/>
		</ScalarVariable>
		<ScalarVariable name="tau1_omega" valueReference="21" description="angular frequency of the position delay tau1(t) = tau1_a + tau1_b*sin(tau1_omega*t + tau1_phi); |b*omega| &lt; 1 [gap]" causality="parameter" variability="fixed">
			<Real start="1.0" unit="rad/s"/>
		</ScalarVariable>
		<ScalarVariable name="tau1_phi" valueReference="22" description="phase of the position delay tau1(t) = tau1_a + tau1_b*sin(tau1_omega*t + tau1_phi) [gap]" causality="parameter" variability="fixed">
			<Real start="0.0" unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="tau2_a" valueReference="23" description="mean of the rate delay tau2(t) = tau2_a + tau2_b*sin(tau2_omega*t + tau2_phi) [gap: parametrization]" causality="parameter" variability="fixed">
			<Real start="1.0" unit="s"/>
		</ScalarVariable>
		<ScalarVariable name="tau2_b" valueReference="24" description="amplitude of the rate delay tau2(t) = tau2_a + tau2_b*sin(tau2_omega*t + tau2_phi); |b| &lt;= a [gap]" causality="parameter" variability="fixed">
			<Real start="0.5" unit="s"/>
		</ScalarVariable>
		<ScalarVariable name="tau2_omega" valueReference="25" description="angular frequency of the rate delay tau2(t) = tau2_a + tau2_b*sin(tau2_omega*t + tau2_phi); |b*omega| &lt; 1 [gap]" causality="parameter" variability="fixed">
			<Real start="1.0" unit="rad/s"/>
		</ScalarVariable>
		<ScalarVariable name="tau2_phi" valueReference="26" description="phase of the rate delay tau2(t) = tau2_a + tau2_b*sin(tau2_omega*t + tau2_phi) [gap]" causality="parameter" variability="fixed">
			<Real start="-1.5707963267948966" unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="max_step" valueReference="27" description="upper bound of the internal RK4 step, &gt; 0 [gap: integration scheme]" causality="parameter" variability="fixed">
			<Real start="0.001" unit="s"/>
		</ScalarVariable>
		<ScalarVariable name="dynamics_form" valueReference="28" description="paper: qdd = B^-1 F + Bd^-1 (D + u); physical: qdd = B^-1 (F + D + u) [gap]" causality="parameter" variability="fixed">
			<String start="paper"/>
		</ScalarVariable>
		<ScalarVariable name="delay_source" valueReference="29" description="internal: delayed states from the plant's own history; external: from the inputs q1_del..qd2_del [gap]" causality="parameter" variability="fixed">
			<String start="internal"/>
		</ScalarVariable>
	</ModelVariables>
	<ModelStructure>
		<Outputs>
			<Unknown index="7" dependencies=""/>
			<Unknown index="8" dependencies=""/>
			<Unknown index="9" dependencies=""/>
			<Unknown index="10" dependencies=""/>
		</Outputs>
		<InitialUnknowns>
			<Unknown index="7"/>
			<Unknown index="8"/>
			<Unknown index="9"/>
			<Unknown index="10"/>
		</InitialUnknowns>
	</ModelStructure>
</fmiModelDescription>
