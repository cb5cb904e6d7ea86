<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Reference" guid="07238f68-fa18-11f1-a275-02fc00000001" generationTool="PythonFMU 0.7.0" generationDateAndTime="2026-12-17T12:47:33+00:00" variableNamingConvention="structured" description="Reference trajectory yd_i = A_i sin(omega_i t + phi_i) + offset_i; adcosim" license="MIT">
	<CoSimulation needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUstate="true" canSerializeFMUstate="true" modelIdentifier="Reference" canNotUseMemoryManagementFunctions="true"/>
	<UnitDefinitions>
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
		<ScalarVariable name="yd1" valueReference="0" description="reference angle of joint 1" causality="output" variability="continuous">
			<Real unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="yd2" valueReference="1" description="reference angle of joint 2" causality="output" variability="continuous">
			<Real unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="yd1_dot" valueReference="2" description="reference rate of joint 1" causality="output" variability="continuous">
			<Real unit="rad/s"/>
		</ScalarVariable>
		<ScalarVariable name="yd2_dot" valueReference="3" description="reference rate of joint 2" causality="output" variability="continuous">
			<Real unit="rad/s"/>
		</ScalarVariable>
		<ScalarVariable name="yd1_ddot" valueReference="4" description="reference acceleration of joint 1" causality="output" variability="continuous">
			<Real unit="rad/s2"/>
		</ScalarVariable>
		<ScalarVariable name="yd2_ddot" valueReference="5" description="reference acceleration of joint 2" causality="output" variability="continuous">
			<Real unit="rad/s2"/>
		</ScalarVariable>
		<ScalarVariable name="A1" valueReference="6" description="amplitude of the joint 1 reference" causality="parameter" variability="fixed">
			<Real start="1.0" unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="omega1" valueReference="7" description="angular frequency of the joint 1 reference" causality="parameter" variability="fixed">
			<Real start="1.0" unit="rad/s"/>
		</ScalarVariable>
		<ScalarVariable name="phi1" valueReference="8" description="phase of the joint 1 reference" causality="parameter" variability="fixed">
			<Real start="0.0" unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="offset1" valueReference="9" description="constant offset of the joint 1 reference" causality="parameter" variability="fixed">
			<Real start="0.0" unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="A2" valueReference="10" description="amplitude of the joint 2 reference" causality="parameter" variability="fixed">
			<Real start="1.0" unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="omega2" valueReference="11" description="angular frequency of the joint 2 reference" causality="parameter" variability="fixed">
			<Real start="1.0" unit="rad/s"/>
		</ScalarVariable>
		<ScalarVariable name="phi2" valueReference="12" description="phase of the joint 2 reference (pi/2: yd2 = cos t)" causality="parameter" variability="fixed">
			<Real start="1.5707963267948966" unit="rad"/>
		</ScalarVariable>
		<ScalarVariable name="offset2" valueReference="13" description="constant offset of the joint 2 reference" causality="parameter" variability="fixed">
			<Real start="0.0" unit="rad"/>
		</ScalarVariable>
	</ModelVariables>
	<ModelStructure>
		<Outputs>
			<Unknown index="1" dependencies=""/>
			<Unknown index="2" dependencies=""/>
			<Unknown index="3" dependencies=""/>
			<Unknown index="4" dependencies=""/>
			<Unknown index="5" dependencies=""/>
			<Unknown index="6" dependencies=""/>
		</Outputs>
		<InitialUnknowns>
			<Unknown index="1"/>
			<Unknown index="2"/>
			<Unknown index="3"/>
			<Unknown index="4"/>
			<Unknown index="5"/>
			<Unknown index="6"/>
		</InitialUnknowns>
	</ModelStructure>
</fmiModelDescription>
