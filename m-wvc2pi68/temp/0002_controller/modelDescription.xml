<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="AdaptiveController" guid="06134546-fa18-11f1-a275-02fc00000001" generationTool="PythonFMU 0.7.0" generationDateAndTime="2026-12-17T12:47:31+00:00" variableNamingConvention="structured" description="Direct adaptive controller for uncertain MIMO systems with time-varying delay and dead-zone inputs (Li, Chen, Fu, Sun); adcosim" license="MIT">
	<CoSimulation needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUstate="true" canSerializeFMUstate="true" modelIdentifier="AdaptiveController" canNotUseMemoryManagementFunctions="true"/>
	<UnitDefinitions>
		<Unit name="1">
			<BaseUnit/>
		</Unit>
		<Unit name="1/s">
			<BaseUnit s="-1"/>
		</Unit>
		<Unit name="N.m">
			<BaseUnit kg="1" m="2" s="-2"/>
		</Unit>
		<Unit name="N.m.s/rad">
			<BaseUnit kg="1" m="2" s="-1" rad="-1"/>
		</Unit>
		<Unit name="rad">
			<BaseUnit rad="1"/>
		</Unit>
		<Unit name="rad/s">
			<BaseUnit s="-1" rad="1"/>
		</Unit>
		<Unit name="rad/s2">
			<BaseUnit s="-2" rad="1"/>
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
		<ScalarVariable name="q1" valueReference="0" description="joint 1 angle" causality="input" variability="continuous">
			<Real start="0.0" unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="q2" valueReference="1" description="joint 2 angle" causality="input" variability="continuous">
			<Real start="0.0" unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="qd1" valueReference="2" description="joint 1 rate" causality="input" variability="continuous">
			<Real start="0.0" unit="rad/s"/>
		</ScalarVariable>
		<ScalarVariable name="qd2" valueReference="3" description="joint 2 rate" causality="input" variability="continuous">
			<Real start="0.0" unit="rad/s"/>
		</ScalarVariable>
		<ScalarVariable name="yd1" valueReference="4" description="reference angle of joint 1" causality="input" variability="continuous">
			<Real start="0.0" unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="yd2" valueReference="5" description="reference angle of joint 2" causality="input" variability="continuous">
			<Real start="0.0" unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="yd1_dot" valueReference="6" description="reference rate of joint 1" causality="input" variability="continuous">
			<Real start="0.0" unit="rad/s"/>
		</ScalarVariable>
		<ScalarVariable name="yd2_dot" valueReference="7" description="reference rate of joint 2" causality="input" variability="continuous">
			<Real start="0.0" unit="rad/s"/>
		</ScalarVariable>
		<ScalarVariable name="yd1_ddot" valueReference="8" description="reference acceleration of joint 1" causality="input" variability="continuous">
			<Real start="0.0" unit="rad/s2"/>
		</ScalarVariable>
		<ScalarVariable name="yd2_ddot" valueReference="9" description="reference acceleration of joint 2" causality="input" variability="continuous">
			<Real start="0.0" unit="rad/s2"/>
		</ScalarVariable>
		<ScalarVariable name="v1" valueReference="10" description="commanded torque of joint 1 (before the dead-zone)" causality="output" variability="continuous">
			<Real unit="N.m"/>
		</ScalarVariable>
		<ScalarVariable name="v2" valueReference="11" description="commanded torque of joint 2 (before the dead-zone)" causality="output" variability="continuous">
			<Real unit="N.m"/>
		</ScalarVariable>
		<ScalarVariable name="e1" valueReference="12" description="tracking error q1 - yd1" causality="output" variability="continuous">
			<Real unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="e2" valueReference="13" description="tracking error q2 - yd2" causality="output" variability="continuous">
			<Real unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="s1" valueReference="14" description="sliding variable s1 = de1/dt + lambda1*e1" causality="output" variability="continuous">
			<Real unit="rad/s"/>
		</ScalarVariable>
		<ScalarVariable name="s2" valueReference="15" description="sliding variable s2 = de2/dt + lambda2*e2" causality="output" variability="continuous">
			<Real unit="rad/s"/>
		</ScalarVariable>
		<ScalarVariable name="W_hat1" valueReference="16" description="adaptive weight W_hat1 (state)" causality="output" variability="continuous">
			<Real/>
		</ScalarVariable>
		<ScalarVariable name="W_hat2" valueReference="17" description="adaptive weight W_hat2 (state)" causality="output" variability="continuous">
			<Real/>
		</ScalarVariable>
		<ScalarVariable name="lambda1" valueReference="18" description="sliding-surface slope of joint 1, &gt; 0" causality="parameter" variability="fixed">
			<Real start="10.0" unit="1/s"/>
		</ScalarVariable>
		<ScalarVariable name="lambda2" valueReference="19" description="sliding-surface slope of joint 2, &gt; 0" causality="parameter" variability="fixed">
			<Real start="5.0" unit="1/s"/>
		</ScalarVariable>
		<ScalarVariable name="gamma1" valueReference="20" description="gamma1 of the robust gain rho = (gamma1 + gamma2*|u1|)/(1 - gamma2*max(1/beta)), &gt;= 0" causality="parameter" variability="fixed">
			<Real start="7.2" unit="N.m"/>
		</ScalarVariable>
		<ScalarVariable name="gamma2" valueReference="21" description="gamma2 of the robust gain rho, &gt;= 0 with gamma2*max(1/beta_i) &lt; 1" causality="parameter" variability="fixed">
			<Real start="0.2" unit="1"/>
		</ScalarVariable>
		<ScalarVariable name="Omega1" valueReference="22" description="adaptation gain of W_hat1: dW_hat1/dt = Omega1*Psi1*alpha*s1, &gt;= 0" causality="parameter" variability="fixed">
			<Real start="0.02"/>
		</ScalarVariable>
		<ScalarVariable name="Omega2" valueReference="23" description="adaptation gain of W_hat2: dW_hat2/dt = Omega2*Psi2*alpha*s2, &gt;= 0" causality="parameter" variability="fixed">
			<Real start="0.1"/>
		</ScalarVariable>
		<ScalarVariable name="K1_1" valueReference="24" description="feedback gain K1 of joint 1, &gt;= 0" causality="parameter" variability="fixed">
			<Real start="10.0" unit="N.m.s/rad"/>
		</ScalarVariable>
		<ScalarVariable name="K1_2" valueReference="25" description="feedback gain K1 of joint 2, &gt;= 0" causality="parameter" variability="fixed">
			<Real start="5.0" unit="N.m.s/rad"/>
		</ScalarVariable>
		<ScalarVariable name="beta1" valueReference="26" description="lower bound beta0 of the input gain of joint 1, &gt; 0" causality="parameter" variability="fixed">
			<Real start="0.3" unit="1"/>
		</ScalarVariable>
		<ScalarVariable name="beta2" valueReference="27" description="lower bound beta0 of the input gain of joint 2, &gt; 0" causality="parameter" variability="fixed">
			<Real start="1.1" unit="1"/>
		</ScalarVariable>
		<ScalarVariable name="alpha" valueReference="28" description="alpha = alpha11 = alpha22, &gt; 0" causality="parameter" variability="fixed">
			<Real start="14.0" unit="N.m.s/rad"/>
		</ScalarVariable>
		<ScalarVariable name="eps_s" valueReference="29" description="boundary layer of the saturation sat(s, eps_s), &gt; 0" causality="parameter" variability="fixed">
			<Real start="0.2" unit="rad/s"/>
		</ScalarVariable>
		<ScalarVariable name="tau_bar" valueReference="30" description="bound of the delay rates dtau/dt &lt;= tau_bar, 0 &lt;= tau_bar &lt; 1" causality="parameter" variability="fixed">
			<Real start="0.6" unit="1"/>
		</ScalarVariable>
		<ScalarVariable name="W_hat1_0" valueReference="31" description="initial adaptive weight W_hat1(0)" causality="parameter" variability="fixed">
			<Real start="-0.1"/>
		</ScalarVariable>
		<ScalarVariable name="W_hat2_0" valueReference="32" description="initial adaptive weight W_hat2(0)" causality="parameter" variability="fixed">
			<Real start="1.0"/>
		</ScalarVariable>
		<ScalarVariable name="c_rho1" valueReference="33" description="coefficient of the delay bound of joint 1, &gt;= 0 (0 removes Upsilon) [gap: rho_i2 = c_rho_i*|qd|^2; the paper leaves rho open; default 2*m2*l1*l2]" causality="parameter" variability="fixed">
			<Real start="1.92"/>
		</ScalarVariable>
		<ScalarVariable name="c_rho2" valueReference="34" description="coefficient of the delay bound of joint 2, &gt;= 0 (0 removes Upsilon) [gap: rho_i2 = c_rho_i*|qd|^2; the paper leaves rho open; default 2*m2*l1*l2]" causality="parameter" variability="fixed">
			<Real start="1.92"/>
		</ScalarVariable>
		<ScalarVariable name="eps_Y" valueReference="35" description="regularization of 1/s_i in Upsilon_i = ... s_i/(s_i^2 + eps_Y^2), &gt; 0 [gap]" causality="parameter" variability="fixed">
			<Real start="0.05" unit="rad/s"/>
		</ScalarVariable>
	</ModelVariables>
	<ModelStructure>
		<Outputs>
			<Unknown index="11" dependencies="1 2 3 4 5 6 7 8 9 10"/>
			<Unknown index="12" dependencies="1 2 3 4 5 6 7 8 9 10"/>
			<Unknown index="13" dependencies="1 5"/>
			<Unknown index="14" dependencies="2 6"/>
			<Unknown index="15" dependencies="1 3 5 7"/>
			<Unknown index="16" dependencies="2 4 6 8"/>
			<Unknown index="17" dependencies=""/>
			<Unknown index="18" dependencies=""/>
		</Outputs>
		<InitialUnknowns>
			<Unknown index="11"/>
			<Unknown index="12"/>
			<Unknown index="13"/>
			<Unknown index="14"/>
			<Unknown index="15"/>
			<Unknown index="16"/>
			<Unknown index="17"/>
			<Unknown index="18"/>
		</InitialUnknowns>
	</ModelStructure>
</fmiModelDescription>
